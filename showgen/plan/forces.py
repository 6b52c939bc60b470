"""The improved APF's forces on every drone and one step of it (the package docstring has
the equations): neighbours inside R from a KD-tree, so a step is O(N log N + pairs)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..config import Apf

# A force this small relative to its parts has cancelled out: a local minimum.
TINY_FORCE = 1e-9
# Coincident drones: distances are floored at this fraction of R (direction then fixed).
RHO_FLOOR = 1e-6


def neighbour_pairs(
    q: np.ndarray, radius_m: float, tree: cKDTree | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs (i < j) of drones closer than ``radius_m``, and their distances, from a KD-tree."""
    if tree is None:
        tree = cKDTree(q)
    pairs = tree.query_pairs(radius_m, output_type="ndarray")
    if len(pairs) == 0:
        empty = np.empty(0, dtype=np.intp)
        return empty, empty, np.empty(0)
    i, j = pairs[:, 0], pairs[:, 1]
    rho = np.linalg.norm(q[i] - q[j], axis=1)
    return i, j, rho


def _goal_terms(q: np.ndarray, goals: np.ndarray, apf: Apf) -> tuple[np.ndarray, ...]:
    """Distance to goal d (N,), unit vector to goal (N,3) (0 at the goal), attraction (N,3)."""
    to_goal = goals - q
    d = np.linalg.norm(to_goal, axis=1)
    unit = np.zeros_like(to_goal)
    moving = d > 0.0
    unit[moving] = to_goal[moving] / d[moving, None]
    # Attraction: linear inside d*_goal, capped magnitude k_a d*_goal beyond.
    scale = np.where(d > apf.d_goal_star_m, apf.d_goal_star_m / np.where(moving, d, 1.0), 1.0)
    f_att = apf.k_attract * scale[:, None] * to_goal
    return d, unit, f_att


def _pow(d: np.ndarray, e: float) -> np.ndarray:
    """d**e with 0**e = 0 for every e (the term then has no direction anyway)."""
    out = np.zeros_like(d)
    pos = d > 0.0
    out[pos] = d[pos] ** e
    return out


def force_terms(
    q: np.ndarray,
    goals: np.ndarray,
    apf: Apf,
    i: np.ndarray,
    j: np.ndarray,
    rho: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(d, F_att, F_rep1, F_rep2, F) for all drones, from the pairs (i, j, rho)."""
    n_drones = len(q)
    d, unit, f_att = _goal_terms(q, goals, apf)
    inside = rho < apf.radius_m
    i, j, rho = i[inside], j[inside], rho[inside]
    diff = q[i] - q[j]
    rho_eff = np.maximum(rho, RHO_FLOOR * apf.radius_m)
    away = diff / rho_eff[:, None]
    same = rho <= 0.0
    if same.any():  # coincident drones: push the lower index east, the higher west
        away[same] = (1.0, 0.0, 0.0)
    c = 1.0 / rho_eff - 1.0 / apf.radius_m
    w1 = c / rho_eff**2  # per pair, times d_i^n on each side
    acc = np.zeros((n_drones, 3))
    for axis in range(3):
        acc[:, axis] = np.bincount(i, w1 * away[:, axis], n_drones) - np.bincount(
            j, w1 * away[:, axis], n_drones
        )
    c2 = np.bincount(i, c * c, n_drones) + np.bincount(j, c * c, n_drones)
    f_rep1 = apf.k_repulse * _pow(d, apf.n)[:, None] * acc
    f_rep2 = (0.5 * apf.n * apf.k_repulse * _pow(d, apf.n - 1.0) * c2)[:, None] * unit
    return d, f_att, f_rep1, f_rep2, f_att + f_rep1 + f_rep2


def apf_forces(
    q: np.ndarray, goals: np.ndarray, apf: Apf, tree: cKDTree | None = None
) -> np.ndarray:
    """The improved APF's total force on each drone (N, 3), neighbours from a KD-tree."""
    q = np.asarray(q, dtype=np.float64)
    goals = np.asarray(goals, dtype=np.float64)
    i, j, rho = neighbour_pairs(q, apf.radius_m, tree)
    return force_terms(q, goals, apf, i, j, rho)[4]


def advance(
    q: np.ndarray,
    d: np.ndarray,
    f: np.ndarray,
    scale: np.ndarray,
    step_m: float | np.ndarray,
    apf: Apf,
    rng: np.random.Generator,
    stuck: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """q + min(l, d)·F/|F|, plus a random kick for stuck drones; returns (q_new, kicked)."""
    fn = np.linalg.norm(f, axis=1)
    flat = fn <= TINY_FORCE * scale
    direction = np.zeros_like(f)
    ok = ~flat
    direction[ok] = f[ok] / fn[ok, None]
    step = np.minimum(np.broadcast_to(np.asarray(step_m, dtype=np.float64), d.shape), d)
    q_new = q + step[:, None] * direction
    kicked = (
        (flat & (d > apf.converge_m)) if stuck is None else ((flat | stuck) & (d > apf.converge_m))
    )
    k = int(kicked.sum())
    if k and apf.perturbation_m > 0.0:
        kick = rng.standard_normal((k, 3))
        kick /= np.maximum(np.linalg.norm(kick, axis=1), 1e-12)[:, None]
        q_new[kicked] += apf.perturbation_m * kick
    return q_new, kicked


def apf_step(
    q: np.ndarray,
    goals: np.ndarray,
    step_m: float | np.ndarray,
    apf: Apf,
    rng: np.random.Generator,
    tree: cKDTree | None = None,
    *,
    stuck: np.ndarray | None = None,
) -> np.ndarray:
    """One improved-APF step for every drone (the paper's step, no limiter).

    A step is never longer than the drone's remaining distance to its goal. Drones whose
    force cancels (a local minimum), or flagged in ``stuck``, get a random kick of
    ``apf.perturbation_m`` drawn from ``rng``.

    Parameters
    ----------
    q, goals : (n_drones, 3) float array, show-frame ENU metres
        Where the drones are and where each is headed.
    step_m : float or (n_drones,) float array, metres
        l, one for all or one per drone.
    apf : Apf
        The forces' constants (the package docstring).
    rng : numpy Generator
        Draws the kicks.
    tree : cKDTree over ``q``, optional
        If the caller has one.
    stuck : (n_drones,) bool array, optional
        Drones the caller found making no progress.

    Returns
    -------
    (n_drones, 3) float array, show-frame ENU metres
        The new positions.
    """
    q = np.asarray(q, dtype=np.float64)
    goals = np.asarray(goals, dtype=np.float64)
    i, j, rho = neighbour_pairs(q, apf.radius_m, tree)
    d, fa, f1, f2, f = force_terms(q, goals, apf, i, j, rho)
    scale = np.linalg.norm(fa, axis=1) + np.linalg.norm(f1, axis=1) + np.linalg.norm(f2, axis=1)
    return advance(q, d, f, scale, step_m, apf, rng, stuck)[0]
