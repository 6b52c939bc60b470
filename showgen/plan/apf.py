"""plan_apf: one transition planned with the improved APF, with the fixed step schedule,
the step limiter and detours (the package docstring), thinned on a shared clock."""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from ..config import Apf
from ..errors import ShowgenError
from .forces import advance, force_terms, neighbour_pairs
from .limiter import keep_apart
from .straight import as_points

# Iterations without getting closer to the goal before a drone counts as stuck.
_NO_PROGRESS_ITERATIONS = 10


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

    A drone that does not reach its goal within the iteration cap is reported
    (``converged`` False, listed in ``details``), never moved onto its goal.

    Parameters
    ----------
    start, goal : (n_drones, 3) float array, show-frame ENU metres
        Where each drone is and the slot it goes to (finite, the same shape).
    apf : Apf
        The forces, the step schedule (metres), the seed of the random kicks, the limiter
        distance and the thinning tolerance (None: the defaults below).
    min_separation_m : float, metres
        Sets the default thinning tolerance (5 % of it) and the limiter distance (1.2 x),
        and the separation whose breaches ``details`` counts (at iterations; the validator
        checks continuous time).

    Returns
    -------
    ApfPaths
        ``paths`` (n_drones, iterations + 1, 3) float array, show-frame ENU metres, one row
        per iteration of the shared clock; ``keep`` / ``thinned`` the iterations a path
        linear between them needs; ``converged`` (n_drones,) bool; ``final_distance_m``
        (n_drones,) metres left to the goal; ``details`` the JSON-ready facts.

    Raises
    ------
    ShowgenError
        Start and goal of different shapes, non-finite coordinates, an unknown schedule.
    """
    t0 = time.perf_counter()
    start = as_points("start", start)
    goal = as_points("goal", goal)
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
        d, fa, f1, f2, f = force_terms(q, target, apf, i, j, rho)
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
        q_new, kicked = advance(q, d, f, scale, step, apf, rng, stuck)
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
