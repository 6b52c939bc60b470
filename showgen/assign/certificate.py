"""The optimality certificate, checked over every pair without the dense cost matrix.

Dual potentials u (starts), v (goals) prove an assignment x optimal when
u_i + v_j <= c_ij for all N^2 pairs and u_i + v_{x[i]} = c_{i,x[i]}: for any other
assignment y, sum c_{i,y[i]} >= sum u + sum v = cost(x). With float rounding the check
yields a proven lower bound sum u + sum v - N * max_violation, and so a proven gap.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from scipy.spatial.distance import cdist

CHUNK_ENTRIES = 131_072  # per chunk (1 MB: stays in cache; 5,000 drones 0.09 -> 0.04 s)
REL_TOL = 1e-9  # per-pair tolerance, relative to the cost scale of the instance
WORKERS = 2  # threads for the chunks (the machine has 2 cores)


def pair_costs(start: np.ndarray, goal: np.ndarray, objective: str) -> np.ndarray:
    """Cost of each matched pair start[i] -> goal[i] (m^2 for squared, m otherwise)."""
    d2 = np.einsum("ij,ij->i", start - goal, start - goal)
    return d2 if objective == "squared" else np.sqrt(d2)


def _row_minima(
    start: np.ndarray,
    goal: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    objective: str,
    max_pair_m: float | None,
) -> tuple[np.ndarray, float]:
    """min_j (c_ij - u_i - v_j) for every row, in chunks; and the cost scale of the instance."""
    n = len(start)
    centre = np.vstack([start, goal]).mean(axis=0)  # a common shift leaves c unchanged
    p, q = start - centre, goal - centre
    rows = max(1, CHUNK_ENTRIES // max(n, 1))
    out = np.empty(n)
    metric = "sqeuclidean" if objective == "squared" else "euclidean"

    def chunk(s: int) -> None:
        c = cdist(p[s : s + rows], q, metric)  # direct differences: no cancellation
        if max_pair_m is not None:
            d = np.sqrt(c) if objective == "squared" else c
            c[d > max_pair_m] = np.inf
        c -= v[None, :]
        out[s : s + rows] = c.min(axis=1) - u[s : s + rows]

    with ThreadPoolExecutor(WORKERS) as pool:  # cdist releases the GIL
        list(pool.map(chunk, range(0, n, rows)))
    reach = float(max(np.einsum("ij,ij->i", p, p).max(), np.einsum("ij,ij->i", q, q).max()))
    scale = 4.0 * reach if objective == "squared" else 2.0 * math.sqrt(reach)
    scale = max(scale, float(np.abs(u).max()), float(np.abs(v).max()), 1e-300)
    return out, scale


def check_certificate(
    start: np.ndarray,
    goal: np.ndarray,
    assignment: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    objective: str,
    max_pair_m: float | None = None,
) -> dict:
    """Check duals (u, v) against every pair; return the certificate's figures.

    ``objective`` is "squared" (c in m^2) or "distance" (m). ``max_pair_m`` restricts the
    pairs to those at most that far apart (the others are forbidden, cost +inf).
    The returned dict: checked, pairs_checked, max_violation, max_slack (on chosen pairs),
    lower_bound, cost, gap_bound (cost - lower_bound, proven), tolerance, optimal.
    """
    return certify(start, goal, assignment, u, v, objective, max_pair_m)[0]


def certify(
    start: np.ndarray,
    goal: np.ndarray,
    assignment: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    objective: str,
    max_pair_m: float | None = None,
) -> tuple[dict, np.ndarray]:
    """``check_certificate``'s dict, and the starts i with some u_i + v_j > c_ij + tolerance."""
    n = len(start)
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    chosen = pair_costs(start, goal[assignment], objective)
    cost = math.fsum(chosen)
    if n == 0:
        return {
            "checked": True,
            "pairs_checked": 0,
            "max_violation": 0.0,
            "max_slack": 0.0,
            "lower_bound": 0.0,
            "cost": 0.0,
            "gap_bound": 0.0,
            "tolerance": 0.0,
            "optimal": True,
        }, np.zeros(0, dtype=np.int64)
    minima, scale = _row_minima(start, goal, u, v, objective, max_pair_m)
    tol = REL_TOL * scale
    max_violation = max(0.0, -float(minima.min()))
    max_slack = float(np.abs(u + v[assignment] - chosen).max())
    lower_bound = math.fsum(u) + math.fsum(v) - n * max_violation
    gap = cost - lower_bound
    cert = {
        "checked": True,
        "pairs_checked": n * n,
        "max_violation": max_violation,
        "max_slack": max_slack,
        "lower_bound": lower_bound,
        "cost": cost,
        "gap_bound": max(gap, 0.0),
        "tolerance": tol,
        "optimal": bool(max_violation <= tol and gap <= n * tol),
    }
    return cert, np.nonzero(minima < -tol)[0]
