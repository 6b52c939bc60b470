"""The paper's equations drone by drone and pair by pair (O(N^2)): what the tests hold the
vectorised forces and step against."""

from __future__ import annotations

import math

import numpy as np

from ..config import Apf
from .forces import RHO_FLOOR, TINY_FORCE


def apf_force_parts_reference(
    q: np.ndarray, goals: np.ndarray, apf: Apf
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F_att, F_rep1, F_rep2), each (N, 3): the paper's equations, drone by drone and pair
    by pair (O(N^2)); for tests only."""
    q = np.asarray(q, dtype=np.float64)
    goals = np.asarray(goals, dtype=np.float64)
    n_drones = len(q)
    f_att = np.zeros((n_drones, 3))
    f_rep1 = np.zeros((n_drones, 3))
    f_rep2 = np.zeros((n_drones, 3))
    for a in range(n_drones):
        to_goal = goals[a] - q[a]
        d = math.sqrt(float(to_goal @ to_goal))
        if d <= apf.d_goal_star_m:
            f_att[a] = apf.k_attract * to_goal
        else:
            f_att[a] = apf.d_goal_star_m * apf.k_attract * to_goal / d
        n_rg = to_goal / d if d > 0.0 else np.zeros(3)
        dn = d**apf.n if d > 0.0 else 0.0
        dn1 = d ** (apf.n - 1.0) if d > 0.0 else 0.0
        for b in range(n_drones):
            if b == a:
                continue
            diff = q[a] - q[b]
            rho = math.sqrt(float(diff @ diff))
            if rho >= apf.radius_m:
                continue
            rho_eff = max(rho, RHO_FLOOR * apf.radius_m)
            if rho > 0.0:
                n_or = diff / rho_eff
            else:
                n_or = np.array([1.0, 0.0, 0.0]) if a < b else np.array([-1.0, 0.0, 0.0])
            c = 1.0 / rho_eff - 1.0 / apf.radius_m
            f_rep1[a] += apf.k_repulse * c * (1.0 / rho_eff**2) * dn * n_or
            f_rep2[a] += 0.5 * apf.n * apf.k_repulse * c**2 * dn1 * n_rg
    return f_att, f_rep1, f_rep2


def apf_forces_reference(q: np.ndarray, goals: np.ndarray, apf: Apf) -> np.ndarray:
    """The total force (N, 3) from ``apf_force_parts_reference``."""
    f_att, f_rep1, f_rep2 = apf_force_parts_reference(q, goals, apf)
    return f_att + f_rep1 + f_rep2


def apf_step_reference(
    q: np.ndarray,
    goals: np.ndarray,
    step_m: float | np.ndarray,
    apf: Apf,
    rng: np.random.Generator,
    *,
    stuck: np.ndarray | None = None,
) -> np.ndarray:
    """``apf_step`` drone by drone from the O(N^2) forces, the same kicks from ``rng``."""
    q = np.asarray(q, dtype=np.float64)
    goals = np.asarray(goals, dtype=np.float64)
    n_drones = len(q)
    f_att, f_rep1, f_rep2 = apf_force_parts_reference(q, goals, apf)
    steps = np.broadcast_to(np.asarray(step_m, dtype=np.float64), (n_drones,))
    out = q.copy()
    kicked = []
    for a in range(n_drones):
        d = float(np.linalg.norm(goals[a] - q[a]))
        f = f_att[a] + f_rep1[a] + f_rep2[a]
        fn = float(np.linalg.norm(f))
        parts = sum(float(np.linalg.norm(x[a])) for x in (f_att, f_rep1, f_rep2))
        flat = fn <= TINY_FORCE * parts
        if not flat:
            out[a] = q[a] + min(float(steps[a]), d) * f / fn
        if (flat or (stuck is not None and stuck[a])) and d > apf.converge_m:
            kicked.append(a)
    if kicked and apf.perturbation_m > 0.0:
        kick = rng.standard_normal((len(kicked), 3))
        for row, a in zip(kick, kicked, strict=True):
            out[a] += apf.perturbation_m * row / max(float(np.linalg.norm(row)), 1e-12)
    return out
