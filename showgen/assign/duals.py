"""Dual potentials of an optimal matching, recovered by shortest paths (Bellman–Ford).

Given a perfect matching x (row i -> column x[i]) on a bipartite graph with costs c, the
potentials u, v with u_i + v_j <= c_ij on every edge and equality on the matched ones are
the column potentials v of the exchange graph — an arc x[i] -> j of weight
c_ij - c_{i,x[i]} for every edge (i, j) — followed by u_i = c_{i,x[i]} - v_{x[i]}. They
exist exactly when the matching is optimal on the graph (no negative cycle).
"""

from __future__ import annotations

import numpy as np


class NegativeCycleError(RuntimeError):
    """The matching is not optimal on its graph: no dual potentials exist."""


def matching_duals(
    rows: np.ndarray,
    cols: np.ndarray,
    cost: np.ndarray,
    match: np.ndarray,
    v0: np.ndarray | None = None,
    eps: float = 0.0,
    max_passes: int | None = None,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Potentials (u, v) for the perfect matching ``match`` on the edge list (rows, cols, cost).

    Label-correcting Bellman–Ford over the exchange graph, vectorised, relaxing only the
    arcs whose source label fell in the last pass. ``v0`` warm-starts the labels (any
    values work; good ones need few passes); improvements of at most ``eps`` are ignored,
    so constraints hold to within ``eps``. Returns (u, v, passes).
    """
    n = len(match)
    c_match = np.full(n, np.nan)
    on_match = cols == match[rows]
    c_match[rows[on_match]] = cost[on_match]
    if np.isnan(c_match).any():
        raise ValueError("every matched pair must be an edge of the graph")
    keep = ~on_match
    # the exchange arcs grouped by source: a pass gathers only the arcs out of the labels
    # that fell (the passes' tails hold a few dozen: 5,000 drones, 0.048 -> 0.028 s)
    src = match[rows[keep]]
    order = np.argsort(src, kind="stable")
    src = src[order]
    dst = cols[keep][order]
    w = (cost[keep] - c_match[rows[keep]])[order]
    first = np.searchsorted(src, np.arange(n + 1))
    v = np.zeros(n) if v0 is None else np.array(v0, dtype=float)
    active = np.arange(n)  # the labels that fell in the last pass
    passes = 0
    while True:
        counts = first[active + 1] - first[active]
        total = int(counts.sum())
        if total == 0:
            break
        if max_passes is not None and passes >= max_passes:
            break  # approximate potentials: good enough to seed a finer level
        passes += 1
        if passes > n + 1:
            raise NegativeCycleError("the matching is not optimal on its graph")
        if total == len(src):
            s, d, arc_w = src, dst, w
        else:
            arcs = np.repeat(first[active] - np.cumsum(counts) + counts, counts) + np.arange(total)
            s, d, arc_w = src[arcs], dst[arcs], w[arcs]
        best = v.copy()
        np.minimum.at(best, d, v[s] + arc_w)
        fell = best < v - eps
        v = np.where(fell, best, v)
        active = np.nonzero(fell)[0]
    u = c_match - v[match]
    return u, v, passes
