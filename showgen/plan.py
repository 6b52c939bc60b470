"""Paths for one transition: straight lines, or the improved artificial potential field.

The improved APF (the source model, section 4), per drone i at q with goal g,
d_i = |g - q|, and every other drone j at distance rho_ij < R:

- attraction ``F_att = k_a (g - q)`` for d_i <= d*_goal, else ``k_a d*_goal (g - q)/d_i``
  (the magnitude is capped at k_a d*_goal);
- repulsion, scaled by d_i^n so that it vanishes at the goal (no unreachable goals):
  ``F_rep1 = k_r (1/rho - 1/R) (1/rho^2) d_i^n`` along the unit vector from j to i, and
  ``F_rep2 = (n/2) k_r (1/rho - 1/R)^2 d_i^(n-1)`` along the unit vector from i to its goal;
- step ``q(t+1) = q(t) + l F/|F|``, never longer than the remaining distance d_i;
- a random kick of ``perturbation_m`` when a drone is stuck (|F| vanishes, or no progress).

Neighbours inside R come from a KD-tree (scipy.spatial.cKDTree.query_pairs): one step is
O(N log N + pairs), never O(N^2). ``apf_step_reference`` is the direct O(N^2) transcription
the tests hold the vectorised version against.

The paper's step schedule (l = 0.5 m, times 0.99 every iteration) bounds a whole path by
0.5 / (1 - 0.99) = 50 m, so goals farther away are never reached. ``plan_apf`` keeps the
forces and fixes the schedule (``apf.schedule = "fixed"``): a constant step l until the drone
is within d*_goal of its goal, then l·decay^k (k = iterations spent inside), never below
``min_step_m``; an iteration cap that follows from the longest distance and the step. The
paper's own schedule stays available (``apf.schedule = "paper"``) to show the difference.

The paper's step moves every drone a full l whatever its neighbours do, so in a dense
formation (slots 2.13 m apart, inside R = 3 m) it brings pairs well under the minimum
separation (measured on the default show: 0.88-1.03 m). ``plan_apf`` therefore limits each
step (``keep_apart``, distance ``apf.keep_apart_m``, default 1.2 x the minimum separation,
0 = the paper's step alone): a drone's approach toward a neighbour is held within its share
of the gap above that distance, first by sliding (removing only the approach), then by
shortening, so no pair closes below it at any iteration. A drone blocked for good (entering
a formation between parked slots) takes a detour: a sub-goal beside its goal off the
formation's plane, then in square to the plane. The forces are the paper's throughout;
``apf_step`` is the paper's step, unlimited.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .config import Apf
from .errors import ShowgenError

# A force this small relative to its parts has cancelled out: a local minimum.
_TINY_FORCE = 1e-9
# Iterations without getting closer to the goal before a drone counts as stuck.
_NO_PROGRESS_ITERATIONS = 10
# Coincident drones: distances are floored at this fraction of R (direction then fixed).
_RHO_FLOOR = 1e-6
# Rounding slack of the step limiter (metres): without it a drone held at exactly the
# limiter distance by two neighbours stops dead on a 1e-17 residual.
_APART_SLACK_M = 1e-9


@dataclass(frozen=True)
class ApfPaths:
    """The APF plan of one transition on a shared iteration clock.

    ``paths`` (N, iterations + 1, 3) show-frame metres: drone i is at ``paths[i, m]`` after
    iteration m, every iteration kept, so index m is a uniform clock all drones share
    (converged drones stay put; one timing curve m(t) times them all). Each step is at most
    ``step_m`` long (plus ``perturbation_m`` when kicked, plus <= ``converge_m`` on arrival).
    ``paths[:, 0]`` is the start; a converged drone's last point is exactly its goal, a
    non-converged drone's is where it stopped (never moved onto the goal).
    ``keep`` (M',) int, computed on first use: the iterations a thinned path needs
    (``thinned``): every drone, linear between kept iterations, stays within
    ``thinning_tolerance_m`` of its path at every iteration (same instant, so separation
    changes by at most twice that).
    ``converged`` (N,) bool; ``final_distance_m`` (N,) distance left to the goal;
    ``iterations`` the iterations that ran; ``schedule`` the step schedule in words;
    ``details`` JSON-ready facts for report.json.
    """

    paths: np.ndarray
    converged: np.ndarray
    final_distance_m: np.ndarray
    iterations: int
    schedule: str
    thinning_tolerance_m: float
    details: dict = field(default_factory=dict)

    @functools.cached_property
    def keep(self) -> np.ndarray:
        """(M',) int: the iterations the thinned path keeps (see the class docstring)."""
        return thin_shared(self.paths, self.thinning_tolerance_m)

    @property
    def ok(self) -> bool:
        return bool(self.converged.all())

    @property
    def thinned(self) -> np.ndarray:
        """(N, len(keep), 3): the path at the kept iterations (a non-uniform clock: ``keep``)."""
        return self.paths[:, self.keep]


# ---------------------------------------------------------------- forces


def _as_points(name: str, a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ShowgenError(f"{name} must be an (N, 3) array of metres, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ShowgenError(f"{name} holds NaN or infinite coordinates; fix the formation")
    return a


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


def _forces(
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
    rho_eff = np.maximum(rho, _RHO_FLOOR * apf.radius_m)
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
    return _forces(q, goals, apf, i, j, rho)[4]


def _advance(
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
    flat = fn <= _TINY_FORCE * scale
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
    """One improved-APF step for every drone: (N, 3) new positions.

    ``step_m`` is l, one for all or (N,) per drone; a step is never longer than the drone's
    remaining distance to its goal. Drones whose force cancels (a local minimum), or flagged
    in ``stuck`` (N,) bool (no progress, decided by the caller), get a random kick of
    ``apf.perturbation_m`` drawn from ``rng``. ``tree`` is a cKDTree over ``q`` if the caller
    has one.
    """
    q = np.asarray(q, dtype=np.float64)
    goals = np.asarray(goals, dtype=np.float64)
    i, j, rho = neighbour_pairs(q, apf.radius_m, tree)
    d, fa, f1, f2, f = _forces(q, goals, apf, i, j, rho)
    scale = np.linalg.norm(fa, axis=1) + np.linalg.norm(f1, axis=1) + np.linalg.norm(f2, axis=1)
    return _advance(q, d, f, scale, step_m, apf, rng, stuck)[0]


def keep_apart(
    q: np.ndarray,
    delta: np.ndarray,
    distance_m: float,
    i: np.ndarray,
    j: np.ndarray,
    rho: np.ndarray,
    frozen: np.ndarray | None = None,
    *,
    slide_passes: int = 8,
) -> np.ndarray:
    """Limit each drone's displacement ``delta`` (N, 3) so no pair ends closer than
    ``distance_m`` (or closer than it was, if it already was).

    For each pair (i, j, rho) from a neighbour search, a drone's approach toward the other
    (its displacement projected on the line between them) is held within its share of
    ``rho - distance_m``: half when both move, all of it when the other is ``frozen``. The
    pair's projection then stays >= distance_m, and so does its distance.
    First ``slide_passes`` rounds remove only the excess approach (the drone slides
    around the other instead of stopping: a blocked drone finds its way round, out of the
    display plane if need be); then every step still over its share is shortened, which
    makes the guarantee exact whatever the slide left.
    """
    n_drones = len(q)
    frozen = np.zeros(n_drones, dtype=bool) if frozen is None else frozen
    if len(i) == 0:
        return delta
    u = (q[j] - q[i]) / np.maximum(rho, 1e-12)[:, None]  # from i toward j
    budget = np.maximum(rho - distance_m, 0.0)
    both = ~frozen[i] & ~frozen[j]
    share = np.where(both, 0.5, 1.0) * budget
    length0 = np.linalg.norm(delta, axis=1)
    delta = delta.copy()
    for _ in range(slide_passes):
        fix = np.zeros((n_drones, 3))
        any_over = False
        for me, sign in ((i, 1.0), (j, -1.0)):
            approach = sign * np.einsum("pk,pk->p", delta[me], u)
            excess = np.where(approach > share + _APART_SLACK_M, approach - share, 0.0)
            if excess.any():
                any_over = True
                for axis in range(3):
                    fix[:, axis] -= np.bincount(me, sign * excess * u[:, axis], n_drones)
        if not any_over:
            return delta
        delta += np.where(frozen[:, None], 0.0, fix)
    if slide_passes:
        # Constraints at wide angles (a drone wedged between two neighbours) make the
        # rounds above converge slowly: for the drones still over, remove exactly the
        # span of their violated directions, keeping the motion free of all of them.
        sides = []
        for me, sign in ((i, 1.0), (j, -1.0)):
            approach = sign * np.einsum("pk,pk->p", delta[me], u)
            over = approach > share + _APART_SLACK_M
            sides.append((me[over], sign * u[over]))
        me_all = np.concatenate([m for m, _ in sides])
        dirs = np.concatenate([d for _, d in sides])
        for drone in np.unique(me_all):
            rows = dirs[me_all == drone]  # (m, 3)
            delta[drone] -= rows.T @ (np.linalg.pinv(rows @ rows.T) @ (rows @ delta[drone]))
    # Never longer than asked (summed corrections could lengthen a step); shortening
    # keeps every approach within its share.
    length = np.linalg.norm(delta, axis=1)
    scale = np.minimum(1.0, length0 / np.maximum(length, 1e-300))
    delta *= scale[:, None]
    scale = np.ones(n_drones)
    for me, sign in ((i, 1.0), (j, -1.0)):
        approach = sign * np.einsum("pk,pk->p", delta[me], u)
        over = approach > share + _APART_SLACK_M
        if over.any():
            np.minimum.at(scale, me[over], share[over] / approach[over])
    return delta * scale[:, None]


# ---------------------------------------------------------------- the O(N^2) reference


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
            rho_eff = max(rho, _RHO_FLOOR * apf.radius_m)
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
        flat = fn <= _TINY_FORCE * parts
        if not flat:
            out[a] = q[a] + min(float(steps[a]), d) * f / fn
        if (flat or (stuck is not None and stuck[a])) and d > apf.converge_m:
            kicked.append(a)
    if kicked and apf.perturbation_m > 0.0:
        kick = rng.standard_normal((len(kicked), 3))
        for row, a in zip(kick, kicked, strict=True):
            out[a] += apf.perturbation_m * row / max(float(np.linalg.norm(row)), 1e-12)
    return out


# ---------------------------------------------------------------- planning a transition


def straight_paths(start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Straight lines: (N, 2, 3), start and goal of each drone."""
    start = _as_points("start", start)
    goal = _as_points("goal", goal)
    return np.stack([start, goal], axis=1)


def _iteration_cap(apf: Apf, longest_m: float) -> tuple[int, str]:
    """The iteration cap and how it was derived."""
    if apf.max_iterations is not None:
        return int(apf.max_iterations), f"{apf.max_iterations} (apf.max_iterations)"
    travel = math.ceil(3.0 * longest_m / apf.step_m)  # 3x: room for detours around neighbours
    shrink = (
        math.ceil(math.log(apf.min_step_m / apf.step_m) / math.log(apf.decay))
        if apf.decay < 1.0 and apf.min_step_m < apf.step_m
        else 0
    )
    finish = math.ceil(apf.d_goal_star_m / min(apf.min_step_m, apf.step_m))
    cap = travel + shrink + finish + 100
    why = (
        f"{cap} = 3 x longest {longest_m:.1f} m / l {apf.step_m:g} m ({travel}) + shrinking "
        f"to min step ({shrink}) + d*_goal / min step ({finish}) + 100"
    )
    return cap, why


def _keep_apart_distance(
    apf: Apf, start: np.ndarray, goal: np.ndarray, min_separation_m: float
) -> tuple[float, str]:
    """The step limiter's distance and its rule in words (0: off, the paper's pure step)."""
    if apf.keep_apart_m == 0.0:
        return 0.0, "off (apf.keep_apart_m = 0): the paper's step, no limiter"
    want = apf.keep_apart_m if apf.keep_apart_m is not None else 1.2 * min_separation_m
    why = (
        f"apf.keep_apart_m = {want:g} m"
        if apf.keep_apart_m is not None
        else f"1.2 x min separation {min_separation_m:g} m = {want:g} m"
    )
    spacing = min(_nearest_spacing(start), _nearest_spacing(goal))
    if spacing < want:
        # Slots closer than the limiter distance must stay reachable.
        return 0.999 * spacing, f"{why}, lowered to the closest slot spacing {spacing:.3f} m"
    return want, why


def _detour_side(
    tree: cKDTree,
    q: np.ndarray,
    goal: np.ndarray,
    idx: np.ndarray,
    normal: np.ndarray,
    detour_m: float,
    pairs: tuple[np.ndarray, np.ndarray, np.ndarray],
    apart: float,
    frozen: np.ndarray,
    step_m: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """+1 or -1 per drone in ``idx``: the side of the plane the drone can move to now (the
    larger share of a step along it the limiter allows), then the side with more room at
    the sub-goal, then the side it leans to, then a coin."""
    i, j, rho = pairs
    free = []
    room = []
    for sign in (1.0, -1.0):
        delta = np.zeros_like(q)
        delta[idx] = sign * step_m * normal
        moved = keep_apart(q, delta, apart, i, j, rho, frozen, slide_passes=0)
        free.append(np.linalg.norm(moved[idx], axis=1))
        cand = goal[idx] + sign * detour_m * normal
        dist, who = tree.query(cand, k=2)
        room.append(np.where(who[:, 0] == idx, dist[:, 1], dist[:, 0]))
    lean = (q[idx] - goal[idx]) @ normal
    coin = np.where(rng.random(len(idx)) < 0.5, -1.0, 1.0)
    side = np.where(np.abs(lean) > 0.05, np.sign(lean), coin)
    tie_room = np.abs(room[0] - room[1]) <= 1e-9
    side = np.where(tie_room, side, np.where(room[0] > room[1], 1.0, -1.0))
    tie_free = np.abs(free[0] - free[1]) <= 1e-3 * step_m
    return np.where(tie_free, side, np.where(free[0] > free[1], 1.0, -1.0))


def _formation_normal(points: np.ndarray) -> np.ndarray:
    """Unit normal of the plane the points lie closest to (least-variance direction)."""
    if len(points) < 3:
        return np.array([0.0, 0.0, 1.0])
    centred = points - points.mean(axis=0)
    _, vecs = np.linalg.eigh(centred.T @ centred)
    n = vecs[:, 0]
    k = int(np.abs(n).argmax())
    return n if n[k] > 0 else -n  # a stable sign: the dominant component positive


def _nearest_spacing(points: np.ndarray) -> float:
    if len(points) < 2:
        return math.inf
    d, _ = cKDTree(points).query(points, k=2)
    return float(d[:, 1].min())


def _schedule_text(apf: Apf, cap_why: str) -> str:
    if apf.schedule == "paper":
        return (
            f"paper: l = {apf.step_m:g} m x {apf.decay:g}^k at iteration k for every drone "
            f"(whole path <= {apf.step_m / max(1.0 - apf.decay, 1e-12):.1f} m), step <= "
            f"remaining distance; cap {cap_why}"
        )
    return (
        f"fixed: constant l = {apf.step_m:g} m until within d*_goal = {apf.d_goal_star_m:g} m "
        f"of the goal, then l x {apf.decay:g}^k (k = iterations inside) down to "
        f"{apf.min_step_m:g} m; step <= remaining distance; converged within "
        f"{apf.converge_m:g} m; cap {cap_why}"
    )


def thin_shared(paths: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Iteration indices to keep so that every drone's path, linear between kept indices,
    stays within ``tolerance_m`` of its iteration positions (synchronous distance).

    Douglas-Peucker on the shared index: a split is chosen by the worst drone, so all
    drones keep the same indices and one timing curve still fits all of them.
    """
    n_drones, m = paths.shape[:2]
    keep = np.zeros(m, dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, m - 1)]
    chunk = max(1, 2_000_000 // max(n_drones, 1))
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        seg = paths[:, a : b + 1]
        # Only drones that move within [a, b] can deviate.
        moving = np.any(seg != seg[:, :1], axis=(1, 2))
        if not moving.any():
            continue
        sub = seg[moving]
        pa, pb = sub[:, 0], sub[:, -1]
        worst, worst_k = -1.0, -1
        for k0 in range(1, b - a, chunk):
            k1 = min(k0 + chunk, b - a)
            w = np.arange(k0, k1) / (b - a)
            interp = pa[:, None] + w[None, :, None] * (pb - pa)[:, None]
            dev = np.linalg.norm(sub[:, k0:k1] - interp, axis=2).max(axis=0)
            kk = int(dev.argmax())
            if dev[kk] > worst:
                worst, worst_k = float(dev[kk]), a + k0 + kk
        if worst > tolerance_m:
            keep[worst_k] = True
            stack.append((a, worst_k))
            stack.append((worst_k, b))
    return np.flatnonzero(keep)


def plan_apf(start: np.ndarray, goal: np.ndarray, apf: Apf, *, min_separation_m: float) -> ApfPaths:
    """Plan one transition with the improved APF; drone i flies from start[i] to goal[i].

    Returns the thinned paths on a shared iteration index (see ApfPaths). A drone that does
    not reach its goal within the iteration cap is reported (``converged`` False, listed in
    ``details``), never moved onto its goal. ``min_separation_m`` sets the default thinning
    tolerance (5 %) and the separation the details count breaches of (at iterations; the
    validator checks continuous time).
    """
    t0 = time.perf_counter()
    start = _as_points("start", start)
    goal = _as_points("goal", goal)
    if start.shape != goal.shape:
        raise ShowgenError(
            f"start has {len(start)} drones but goal has {len(goal)}; a transition moves "
            "every drone to one slot"
        )
    if apf.schedule not in ("fixed", "paper"):
        raise ShowgenError(f"apf.schedule must be 'fixed' or 'paper', got {apf.schedule!r}")
    n_drones = len(start)
    rng = np.random.default_rng(apf.seed)
    dist0 = np.linalg.norm(goal - start, axis=1)
    longest = float(dist0.max(initial=0.0))
    cap, cap_why = _iteration_cap(apf, longest)
    schedule = _schedule_text(apf, cap_why)
    apart, apart_why = _keep_apart_distance(apf, start, goal, min_separation_m)
    reach = 2.0 * (apf.step_m + apf.perturbation_m) + 1e-9  # a pair closes at most this much
    query_radius = max(apf.radius_m, min_separation_m, apart + reach if apart > 0 else 0.0)

    q = start.copy()
    converged = dist0 <= apf.converge_m
    q[converged] = goal[converged]
    history = [q.copy()]
    # Where each drone is headed: its goal, or a detour sub-goal off the formation's plane.
    target = goal.copy()
    detour = np.zeros(n_drones, dtype=bool)
    detour_count = np.zeros(n_drones, dtype=np.int64)
    normal = _formation_normal(goal)
    detour_m = 1.5 * max(apart, min_separation_m)
    best = dist0.copy()  # closest approach to the current target
    since_best = np.zeros(n_drones, dtype=np.int64)
    inside_count = np.zeros(n_drones, dtype=np.int64)
    progress_eps = 0.25 * min(apf.min_step_m, apf.step_m)
    min_sep, min_sep_at = math.inf, (-1, -1, -1)
    below_iterations = 0
    kicks = 0
    held = 0
    detours = 0
    snap_max = 0.0
    iterations = 0

    for it in range(cap):
        if converged.all():
            break
        iterations = it + 1
        tree = cKDTree(q)
        i, j, rho = neighbour_pairs(q, query_radius, tree)
        if len(rho):
            k = int(rho.argmin())
            if rho[k] < min_sep:
                min_sep, min_sep_at = float(rho[k]), (int(i[k]), int(j[k]), it)
            below_iterations += int(rho[k] < min_separation_m)
        d, fa, f1, f2, f = _forces(q, target, apf, i, j, rho)
        if apf.schedule == "paper":
            step: float | np.ndarray = apf.step_m * apf.decay**it
        else:
            inside = d <= apf.d_goal_star_m
            inside_count[inside] += 1
            step = np.where(
                inside,
                np.maximum(apf.min_step_m, apf.step_m * apf.decay**inside_count),
                apf.step_m,
            )
        # Stuck: no progress for a while and hardly any net motion (oscillating in a
        # local minimum), not merely pushed aside by a neighbour.
        stuck = (since_best >= _NO_PROGRESS_ITERATIONS) & ~converged
        if stuck.any() and len(history) > _NO_PROGRESS_ITERATIONS:
            net = np.linalg.norm(q - history[-1 - _NO_PROGRESS_ITERATIONS], axis=1)
            stuck &= net < 0.2 * _NO_PROGRESS_ITERATIONS * np.asarray(step)
        if apart > 0.0:
            # With the limiter a block is hard: a stuck drone heads first for a point
            # off the formation's plane beside its goal, on the side it leans to, then
            # comes in square to the plane, where parked neighbours are a slot apart.
            start_detour = stuck & ~detour
            if start_detour.any():
                idx = np.flatnonzero(start_detour)
                near = rho < apart + reach
                side = _detour_side(
                    tree,
                    q,
                    goal,
                    idx,
                    normal,
                    detour_m,
                    (i[near], j[near], rho[near]),
                    apart,
                    converged,
                    apf.step_m,
                    rng,
                )
                target[idx] = goal[idx] + (side * detour_m)[:, None] * normal
                detour |= start_detour
                detour_count[idx] += 1
                detours += len(idx)
                best[start_detour] = np.linalg.norm(target[start_detour] - q[start_detour], axis=1)
                since_best[start_detour] = 0
                stuck &= ~start_detour
        scale = np.linalg.norm(fa, axis=1) + np.linalg.norm(f1, axis=1) + np.linalg.norm(f2, axis=1)
        q_new, kicked = _advance(q, d, f, scale, step, apf, rng, stuck)
        active = ~converged
        kicks += int((kicked & active).sum())
        delta = np.where(active[:, None], q_new - q, 0.0)
        if apart > 0.0:
            near = rho < apart + reach
            limited = keep_apart(q, delta, apart, i[near], j[near], rho[near], converged)
            held += int((np.abs(limited - delta).sum(axis=1) > 0.0).sum())
            delta = limited
        q += delta
        since_best[kicked] = 0
        d_new = np.linalg.norm(target - q, axis=1)
        improved = d_new < best - progress_eps
        best = np.minimum(best, d_new)
        since_best[improved] = 0
        since_best[~improved & active & ~kicked] += 1
        # A detour ends at its sub-goal (or when stuck again there): back to the goal.
        done = detour & (
            (d_new <= max(apf.step_m, apf.converge_m)) | (since_best >= 3 * _NO_PROGRESS_ITERATIONS)
        )
        if done.any():
            target[done] = goal[done]
            detour &= ~done
            best[done] = np.linalg.norm(goal[done] - q[done], axis=1)
            since_best[done] = 0
        d_goal = np.linalg.norm(goal - q, axis=1)
        arrived = active & (d_goal <= apf.converge_m)
        if arrived.any():
            snap_max = max(snap_max, float(d_goal[arrived].max()))
            q[arrived] = goal[arrived]  # within converge_m: the drone holds its slot
            converged |= arrived
            target[arrived] = goal[arrived]
            detour &= ~arrived
        history.append(q.copy())

    paths_full = np.stack(history, axis=1)  # (N, iterations + 1, 3)
    final = np.linalg.norm(goal - q, axis=1)
    tol = apf.path_tolerance_m if apf.path_tolerance_m is not None else 0.05 * min_separation_m
    seg = np.linalg.norm(np.diff(paths_full, axis=1), axis=2)
    length = seg.sum(axis=1)
    failed = np.flatnonzero(~converged)
    details = {
        "planner": "apf",
        "schedule": apf.schedule,
        "schedule_text": schedule,
        "iterations": iterations,
        "iteration_cap": cap,
        "drones": n_drones,
        "converged": int(converged.sum()),
        "not_converged": int(len(failed)),
        "not_converged_drone_ids": [int(x) + 1 for x in failed[:50]],
        "max_remaining_m": float(final.max(initial=0.0)),
        "mean_remaining_m": float(final.mean()) if n_drones else 0.0,
        "arrival_snap_max_m": snap_max,
        "min_separation_at_iterations_m": None if math.isinf(min_sep) else min_sep,
        "min_separation_pair": None
        if min_sep_at[0] < 0
        else {
            "drone_ids": [min_sep_at[0] + 1, min_sep_at[1] + 1],
            "iteration": min_sep_at[2],
        },
        "iterations_below_min_separation": below_iterations,
        "min_separation_m": min_separation_m,
        "perturbations": kicks,
        "keep_apart_m": apart,
        "keep_apart_rule": apart_why,
        "steps_held_back": held,
        "detours": detours,
        "detours_max_per_drone": int(detour_count.max(initial=0)),
        "detour_normal": [float(x) for x in normal],
        "thinning_tolerance_m": tol,
        "path_length_max_m": float(length.max(initial=0.0)),
        "detour_max_m": float((length - dist0).max(initial=0.0)),
        "forces": {
            "k_attract": apf.k_attract,
            "d_goal_star_m": apf.d_goal_star_m,
            "k_repulse": apf.k_repulse,
            "n": apf.n,
            "radius_m": apf.radius_m,
            "step_m": apf.step_m,
            "decay": apf.decay,
            "min_step_m": apf.min_step_m,
            "perturbation_m": apf.perturbation_m,
            "converge_m": apf.converge_m,
            "seed": apf.seed,
        },
        "plan_s": time.perf_counter() - t0,
    }
    return ApfPaths(
        paths=paths_full,
        thinning_tolerance_m=tol,
        converged=converged.copy(),
        final_distance_m=final,
        iterations=iterations,
        schedule=schedule,
        details=details,
    )
