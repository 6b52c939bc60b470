"""Bottleneck assignment: minimise the longest flight, then sum d^2 among those that reach it.

The longest flight t* is the smallest threshold t at which the pairs no longer than t hold
a perfect matching (scipy's Hopcroft–Karp, ``maximum_bipartite_matching``). The proof that
no shorter threshold works is a Hall set: starts S whose goals within the next shorter
length t' number fewer than |S|.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching


def perfect_matching(n: int, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Maximum matching of the bipartite graph (row -> column, -1 when unmatched)."""
    g = csr_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(n, n))
    g.sum_duplicates()
    return np.asarray(maximum_bipartite_matching(g, perm_type="column"), dtype=np.int64)


def hall_set(
    n: int, indptr: np.ndarray, indices: np.ndarray, match: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Rows reachable by alternating paths from the unmatched rows, and their neighbours.

    For a maximum matching these rows S have exactly |S| - (unmatched rows) neighbours:
    the proof (Hall) that no perfect matching exists in this graph.
    """
    owner = np.full(n, -1, dtype=np.int64)
    hit = match >= 0
    owner[match[hit]] = np.nonzero(hit)[0]
    in_s = match < 0
    in_t = np.zeros(n, dtype=bool)
    frontier = np.nonzero(in_s)[0]
    while frontier.size:
        starts, ends = indptr[frontier], indptr[frontier + 1]
        lens = ends - starts
        idx = np.repeat(ends - np.cumsum(lens), lens) + np.arange(lens.sum())
        cols = np.unique(indices[idx])
        cols = cols[~in_t[cols]]
        in_t[cols] = True
        nxt = owner[cols]
        nxt = nxt[(nxt >= 0) & ~in_s[nxt]]
        in_s[nxt] = True
        frontier = nxt
    return np.nonzero(in_s)[0], np.nonzero(in_t)[0]


def dense_bottleneck(dist: np.ndarray) -> tuple[float, np.ndarray, dict]:
    """Exact bottleneck threshold of the dense distance matrix (m).

    Returns (t_star_m, a perfect matching within t_star, proof dict with the Hall set at
    the next shorter length).
    """
    n = dist.shape[0]
    lo_bound = max(dist.min(axis=1).max(), dist.min(axis=0).max())
    values = np.unique(dist[dist >= lo_bound])
    lo, hi = -1, len(values) - 1  # values[lo] infeasible (or none), values[hi] feasible
    best = None
    while hi - lo > 1:
        mid = (lo + hi) // 2
        r, c = np.nonzero(dist <= values[mid])
        m = perfect_matching(n, r, c)
        if (m >= 0).all():
            hi, best = mid, m
        else:
            lo = mid
    if best is None:
        r, c = np.nonzero(dist <= values[hi])
        best = perfect_matching(n, r, c)
    proof: dict = {"longest_m": float(values[hi])}
    below = float(values[lo]) if lo >= 0 else float(np.nextafter(lo_bound, -np.inf))
    g = csr_matrix(dist <= below)
    m = np.asarray(maximum_bipartite_matching(g, perm_type="column"), dtype=np.int64)
    s, t = hall_set(n, g.indptr, g.indices, m)
    proof.update(
        {
            "shorter_threshold_m": below,
            "hall_starts": int(len(s)),
            "hall_goals_within": int(len(t)),
            "proven": bool(len(t) < len(s)),
        }
    )
    return float(values[hi]), best, proof
