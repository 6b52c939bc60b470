"""Exact sparse assignment by shortest-path phases from every free row at once.

The Hungarian method's dual ascent, with many augmentations a step. Given reduced costs
r_ij = c_ij - u_i - v_j >= 0 on a bipartite graph's edges (feasible duals):

1. a maximum matching of the tight edges (r_ij <= ``TIGHT``), by Hopcroft–Karp
   (``scipy.sparse.csgraph.maximum_bipartite_matching``);
2. while some row is free: one multi-source Dijkstra from the free rows
   (``scipy.sparse.csgraph.dijkstra``) over the residual graph — row i -> column j on every
   edge, weight r_ij; column j -> its matched row, weight 0 — gives each node its distance
   d from the nearest free row and a shortest-path forest, one tree per free row;
3. the duals move by the distances (u_i -= d_i, v_j += d_j; unreached nodes by the largest
   d): shortest-path distances are a feasible potential of the residual graph, so every
   r_ij stays >= 0, matched edges stay tight and every forest arc turns tight; the dual
   objective rises by the sum of d over the free columns;
4. each tree that reached a free column augments along its path to the nearest one (the
   trees are disjoint, so are the paths); back to 2.

With every row matched, the matching is optimal on the graph and the duals prove it:
tight on it, feasible on every edge (to rounding, ~1e-17 of the reduced costs; negative
rounding is clipped, since Dijkstra needs weights >= 0). On the lattice-to-lattice
instances, whose many nearly equal alternatives make ``lap.lapmod``'s one-row-at-a-time
searches wide, the free rows about halve in each phase: 5,000 drones, square launch grid
to hex disk, 999 free rows after step 1, 16 phases, 0.06 s, where ``lap.lapmod`` and the
Bellman–Ford duals took 0.14 s.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra, maximum_bipartite_matching

TIGHT = 1e-15  # reduced costs this small count as tight for the first matching (costs ~1)
# a phase matches a third to a half of the free rows where free rows and free columns
# mingle, as the multiscale duals leave them (16,000 drones, 4 instances x 3 input orders:
# at least 15% a phase while more than 32 rows were free, 8% below); where the free rows
# crowd together and the free columns lie apart, one tree takes them all, one row a phase
# (240 lattice points from row-minimum duals: 4%, 119 phases). The caller then finishes.
MIN_SHARE = 0.1
FEW = 32


def shortest_path_phases(
    indptr: np.ndarray,
    cols: np.ndarray,
    reduced: np.ndarray,
    max_phases: int,
    min_share: float = MIN_SHARE,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """The phases on the graph (CSR ``indptr``, ``cols``) with reduced costs ``reduced``
    (>= 0): at most ``max_phases`` of them, and none after one that matched less than
    ``min_share`` of more than ``FEW`` free rows.

    Returns (x, du, dv, reduced', phases): x[i] the column of row i (-1: still free when
    the phases stopped; with none, x is optimal on the graph), u + du and v + dv feasible
    and tight on x's pairs, the reduced costs after the moves (>= 0), the phases run.
    """
    n = len(indptr) - 1
    rows = np.repeat(np.arange(n), np.diff(indptr))
    r = np.maximum(reduced, 0.0)
    du = np.zeros(n)
    dv = np.zeros(n)
    cols32 = cols.astype(np.int32)
    ptr32 = indptr.astype(np.int32)
    tight = r <= TIGHT
    tight_ptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(np.bincount(rows[tight], minlength=n), out=tight_ptr[1:])
    ones = np.ones(int(tight_ptr[-1]), dtype=np.int8)
    x = maximum_bipartite_matching(
        csr_matrix((ones, cols32[tight], tight_ptr), shape=(n, n)), perm_type="column"
    ).astype(np.int64)
    to_cols = cols32 + np.int32(n)
    phases = 0
    while phases < max_phases:
        free = np.nonzero(x < 0)[0]
        if len(free) == 0:
            break
        phases += 1
        owner = np.full(n, -1, dtype=np.int32)
        matched = x >= 0
        owner[x[matched]] = np.nonzero(matched)[0]
        has = owner >= 0
        graph = csr_matrix(
            (
                np.concatenate([r, np.zeros(int(has.sum()))]),
                np.concatenate([to_cols, owner[has]]),
                np.concatenate([ptr32, ptr32[-1] + np.cumsum(has, dtype=np.int32)]),
            ),
            shape=(2 * n, 2 * n),
        )
        d, pred, source = dijkstra(graph, indices=free, min_only=True, return_predecessors=True)
        reached = np.isfinite(d)
        moved = np.where(reached, d, d[reached].max())
        r += moved[:n][rows] - moved[n:][cols]
        np.maximum(r, 0.0, out=r)
        du -= moved[:n]
        dv += moved[n:]
        # each tree's nearest free column, and its path back to the tree's free row
        ends = np.nonzero(~has & reached[n:])[0]
        ends = ends[np.lexsort((d[n + ends], source[n + ends]))]
        tree = source[n + ends]
        col = ends[np.concatenate([[True], tree[1:] != tree[:-1]])[: len(ends)]]
        if len(free) > FEW and len(col) < min_share * len(free):
            max_phases = phases  # too little progress: stop after this augmentation
        while len(col):
            row = pred[n + col]  # the row node before the column on its path
            before = x[row]
            x[row] = col
            col = before[before >= 0]  # the row's old column, reached from its own row
    return x, du, dv, r, phases
