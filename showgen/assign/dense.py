"""Dense exact assignment (scipy's linear_sum_assignment) with its dual potentials."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from showgen.assign.duals import NegativeCycleError


def dense_duals(cost: np.ndarray, match: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Potentials for an optimal ``match`` of the dense matrix ``cost`` (+inf = forbidden).

    Bellman–Ford on the exchange graph (see ``showgen.assign.duals``) with whole-row
    relaxations: v_j <- min_i v_{x[i]} + c_ij - c_{i,x[i]}, only for rows whose label fell.
    """
    n = cost.shape[0]
    c_match = cost[np.arange(n), match]
    w = cost - c_match[:, None]
    finite = np.isfinite(w)
    scale = float(np.abs(w[finite]).max()) if finite.any() else 1.0
    eps = 1e-14 * max(scale, 1e-300)
    v = np.zeros(n)
    active = np.ones(n, dtype=bool)  # rows whose source label v[x[i]] fell
    for _ in range(n + 2):
        idx = np.nonzero(active)[0]
        if idx.size == 0:
            u = c_match - v[match]
            return u, v
        best = (v[match[idx]][:, None] + w[idx]).min(axis=0)
        fell = best < v - eps
        v = np.where(fell, best, v)
        active = np.zeros(n, dtype=bool)
        owner = np.empty(n, dtype=np.int64)
        owner[match] = np.arange(n)
        active[owner[fell]] = True
    raise NegativeCycleError("the assignment is not optimal: no dual potentials exist")


def solve_dense(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Optimal assignment of the square matrix ``cost`` (+inf = forbidden) and duals (u, v).

    Returns (assignment, u, v): row i -> column assignment[i]; u_i + v_j <= cost_ij for
    every allowed pair, with equality on the chosen ones.
    """
    n = cost.shape[0]
    rows, cols = linear_sum_assignment(cost)
    match = np.empty(n, dtype=np.int64)
    match[rows] = cols
    u, v = dense_duals(cost, match)
    return match, u, v
