"""The show's sequence: ground -> takeoff -> display 1 (hold) -> ... -> landing, timed.

Each move between two formations is one transition: an assignment (who goes where, with
``choreography.objective``), paths (``straight``: synchronized straight lines on one shared
timing curve, so the CAPT bound holds; ``apf``: the improved artificial potential field;
``auto``: straight where the validator passes it, APF as a repair where it does not), and a
timing under the speed and acceleration limits. Every move starts at a whole second; the
hold after it absorbs the rounding.

- takeoff: vertical, from the launch grid to takeoff_altitude_m + layer · takeoff_layer_m,
  layer = (row + col) mod takeoff_layers, so grid neighbours hover at different heights;
- landing: a transition to above the landing slots (the same layering), a hold to the whole
  second, then a vertical descent. ``launch.landing`` own_slot lands each drone on its launch
  slot (a fixed assignment, validated like any other); nearest_free solves the assignment.

Lights: a drone shows its slot's colour during a hold, blends linearly (in the move's
progress) from the previous colour to the next during a move, and is black on the ground,
during takeoff and descent, and whenever its slot is a spare (``Formation.lit`` False).

Pure functions: numpy, scipy; no I/O.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from . import moves
from .assign import assign
from .config import Launch, Limits, Show
from .errors import ShowgenError
from .model import (
    Choreography,
    DisplayFormation,
    Segment,
    Trajectories,
    Transition,
    ValidationResult,
)
from .validate import describe, validate

BLACK = np.zeros(3, dtype=np.uint8)


# ---------------------------------------------------------------- launch grid


def launch_grid(launch: Launch, n: int) -> np.ndarray:
    """Launch slots (n, 3) on the ground, drone order.

    The grid is ``launch.rows`` × ``launch.cols`` at ``launch.spacing_m``, centred on the
    origin, x east along a row, y north from row to row (row 0 southmost), z = 0. Drone i
    stands on slot i in row-major order; when the grid holds more than n slots the first n
    (row-major: full rows from the south, the last row partly filled from the west) are used.
    """
    rows, cols, s = launch.rows, launch.cols, launch.spacing_m
    if n < 1:
        raise ShowgenError(f"a show needs at least one drone, got {n}")
    if n > rows * cols:
        raise ShowgenError(
            f"{n} drones do not fit the {rows} x {cols} launch grid; "
            "raise launch.rows / launch.cols or fly fewer drones (fleet.count)"
        )
    r, c = np.divmod(np.arange(n), cols)
    out = np.zeros((n, 3))
    out[:, 0] = (c - (cols - 1) / 2.0) * s
    out[:, 1] = (r - (rows - 1) / 2.0) * s
    return out


def takeoff_layers(launch: Launch, n: int) -> np.ndarray:
    """(n,) layer index per drone: (row + col) mod takeoff_layers (a checkerboard for 2)."""
    r, c = np.divmod(np.arange(n), launch.cols)
    return (r + c) % max(launch.takeoff_layers, 1)


def layered_heights(launch: Launch, n: int) -> np.ndarray:
    """(n,) hover height above each launch slot after takeoff (and before landing)."""
    return launch.takeoff_altitude_m + takeoff_layers(launch, n) * launch.takeoff_layer_m


# ---------------------------------------------------------------- moves


@dataclass
class _Move:
    """One timed move of all drones, starting and ending together (local time 0..duration)."""

    name: str
    kind: str  # segment kind: "takeoff" | "transition" | "landing"
    duration_s: float
    worst_duration_s: float  # the slowest autopilot of the spread
    keyframe_t: np.ndarray  # local keyframe times (k,)
    keyframes: Callable[[], np.ndarray]  # -> positions (N, k, 3) at keyframe_t
    progress: np.ndarray  # (k,) 0..1 at keyframe_t, for the colour blend
    start: np.ndarray
    goal: np.ndarray
    planner: str
    legs: moves.MoveLegs | moves.VerticalMove
    details: dict = field(default_factory=dict)


def _on_wire(show: Show, homes: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (N, P, 3) where the mission items will put them (whole 1e-7 degrees, whole
    centimetres above each drone's home): the plan is timed on what the autopilot flies."""
    from .files.geodesy import quantize_to_wire

    return quantize_to_wire(show.site, homes, points)


def _frame_scale(show: Show, homes: np.ndarray) -> np.ndarray:
    from .files.geodesy import ardupilot_frame_scale

    return ardupilot_frame_scale(show.site, homes)


def _straight_move(
    name: str,
    kind: str,
    start: np.ndarray,
    goal: np.ndarray,
    show: Show,
    homes: np.ndarray,
    speed_scale: float = 1.0,
) -> _Move:
    """One straight leg per drone, flown as ArduCopter flies it (``moves.plan_legs``)."""
    legs = moves.plan_legs(
        np.stack([start, goal], axis=1),
        show,
        frame_scale=_frame_scale(show, homes),
        speed_scale=speed_scale,
    )
    return _legs_move(name, kind, start, goal, legs, show, "straight", {})


def _legs_move(
    name: str,
    kind: str,
    start: np.ndarray,
    goal: np.ndarray,
    legs: moves.MoveLegs,
    show: Show,
    planner: str,
    facts: dict,
) -> _Move:
    sample_s = show.choreography.sample_s
    kt = moves.keyframe_times(legs.duration_s, sample_s)
    length = np.sqrt(((np.diff(legs.waypoints_m, axis=1)) ** 2).sum(axis=2)).sum(axis=1)
    longest = float(length.max(initial=0.0))
    return _Move(
        name=name,
        kind=kind,
        duration_s=legs.duration_s,
        worst_duration_s=legs.worst_duration_s,
        keyframe_t=kt,
        keyframes=lambda: legs.positions(kt),
        progress=kt / legs.duration_s if legs.duration_s > 0 else np.ones_like(kt),
        start=start,
        goal=goal,
        planner=planner,
        legs=legs,
        details={
            **facts,
            "timing": "ArduCopter S-curve legs from rest, one track speed per drone, all "
            "arriving with the slowest",
            "legs_per_drone_max": int(legs.moving().sum(axis=1).max(initial=0)),
            "track_speed_max_ms": float(legs.track_speed_ms.max(initial=0.0)),
            "worst_duration_s": legs.worst_duration_s,
            "worst_corner": legs.worst_corner,
            "longest_m": longest,
            # the paper's l_n / v, for comparison with the flown duration
            "paper_l_over_v_s": longest / show.limits.max_speed_h_ms,
        },
    )


def _vertical_move(
    name: str, kind: str, vm: moves.VerticalMove, goal: np.ndarray, show: Show
) -> _Move:
    kt = moves.keyframe_times(vm.duration_s, show.choreography.sample_s)
    return _Move(
        name=name,
        kind=kind,
        duration_s=vm.duration_s,
        worst_duration_s=vm.worst_duration_s,
        keyframe_t=kt,
        keyframes=lambda: vm.positions(kt),
        progress=kt / vm.duration_s if vm.duration_s > 0 else np.ones_like(kt),
        start=vm.start_m,
        goal=goal,
        planner="straight",
        legs=vm,
        details={
            "timing": (
                "ArduCopter auto takeoff: spool-up, liftoff, shaped climb"
                if kind == "takeoff"
                else "ArduCopter landing descent (LAND_SPEED below LAND_ALT_LOW)"
            ),
            "worst_duration_s": vm.worst_duration_s,
        },
    )


def _apf_plan(start: np.ndarray, goal: np.ndarray, show: Show) -> tuple[np.ndarray, dict]:
    """APF paths start -> goal (N, M, 3), closed exactly on the goals, and the planner facts."""
    from .plan import plan_apf  # the planner stage; imported when an APF move is needed

    t0 = time.perf_counter()
    res = plan_apf(
        start, goal, show.choreography.apf, min_separation_m=show.limits.min_separation_m
    )
    plan_s = time.perf_counter() - t0
    paths = np.asarray(res.paths, dtype=np.float64)
    converged = np.asarray(res.converged, dtype=bool)
    # Converged drones end on their goal (within converge_m); a drone that did not converge
    # is reported and flies the rest as a visible, timed, validated leg - never a jump.
    gap = np.sqrt(((goal - paths[:, -1]) ** 2).sum(axis=1))
    if gap.max(initial=0.0) > 0.0:
        extra = max(1, math.ceil(float(gap.max()) / show.choreography.apf.step_m))
        u = np.linspace(0.0, 1.0, extra + 1)[1:]
        closing = paths[:, -1:, :] + u[None, :, None] * (goal - paths[:, -1])[:, None, :]
        paths = np.concatenate([paths, closing], axis=1)
    details = {
        "schedule": getattr(res, "schedule", None),
        "iterations": int(getattr(res, "iterations", paths.shape[1] - 1)),
        "converged": int(converged.sum()),
        "not_converged": (np.nonzero(~converged)[0] + 1).tolist(),
        "closing_leg_max_m": float(gap.max(initial=0.0)),
        "plan_s": plan_s,
        "planner_details": dict(getattr(res, "details", {}) or {}),
    }
    return paths, details


#: An APF path is flown as legs of at most about this many minimum separations (the
#: drones stop at every waypoint; their legs are synchronized slot by slot), and at most
#: APF_LEGS_MAX legs (each leg is about five mission items).
APF_LEG_SEPARATIONS = 2.0
APF_LEGS_MAX = 60


def _apf_move(
    name: str,
    start: np.ndarray,
    goal: np.ndarray,
    paths: np.ndarray,
    facts: dict,
    show: Show,
    homes: np.ndarray,
) -> _Move:
    """APF paths flown as ArduCopter waypoint legs: every drone's path cut at the same
    planner iterations (so drones stand where the planner had them relative to each other
    at each waypoint, which is what its repulsion acted on), the legs between them flown
    rest to rest, leg j of all drones in one time slot (``moves.plan_legs``)."""
    longest = _longest_path_m(paths)
    legs_n = int(
        min(
            APF_LEGS_MAX,
            max(1, math.ceil(longest / (APF_LEG_SEPARATIONS * show.limits.min_separation_m))),
        )
    )
    idx = np.unique(np.round(np.linspace(0, paths.shape[1] - 1, legs_n + 1)).astype(int))
    wp = _on_wire(show, homes, paths[:, idx])
    wp[:, 0], wp[:, -1] = start, goal
    legs = moves.plan_legs(wp, show, frame_scale=_frame_scale(show, homes))
    return _legs_move(
        name, "transition", start, goal, legs, show, "apf", {**facts, "apf_legs": len(idx) - 1}
    )


def _longest_path_m(paths: np.ndarray) -> float:
    seg = np.diff(paths, axis=1)
    return float(np.sqrt(np.einsum("ijk,ijk->ij", seg, seg)).sum(axis=1).max(initial=0.0))


def _best_apf(
    name: str, start: np.ndarray, goal: np.ndarray, show: Show, homes: np.ndarray
) -> tuple[_Move, ValidationResult]:
    """The APF move of one transition (iteration clock) and its validation alone."""
    paths, facts = _apf_plan(start, goal, show)
    move = _apf_move(name, start, goal, paths, facts, show, homes)
    check, _ = _move_check(move, show.limits)
    return move, check


def _move_check(move: _Move, limits: Limits) -> tuple[ValidationResult, np.ndarray]:
    """Validate one move alone (it starts and ends at rest between holds)."""
    t = move.keyframe_t
    pos = move.keyframes()
    traj = Trajectories(
        t=t,
        positions=pos,
        colors=np.broadcast_to(BLACK, (*pos.shape[:2], 3)),
        segments=(Segment(move.name, "transition", 0.0, float(t[-1]), 0, len(t) - 1),),
    )
    return validate(traj, limits), pos


def capt_facts(
    start: np.ndarray, goal: np.ndarray, objective: str, min_separation_m: float
) -> dict:
    """The CAPT bound Δs·Δg/√(Δs²+Δg²) for synchronized straight lines of a min-Σd² assignment."""
    ds = _min_spacing(start)
    dg = _min_spacing(goal)
    bound = ds * dg / math.sqrt(ds * ds + dg * dg) if ds > 0 and dg > 0 else 0.0
    return {
        "start_spacing_m": ds,
        "goal_spacing_m": dg,
        "capt_bound_m": bound,
        "capt_holds": bool(objective == "squared" and bound >= min_separation_m),
    }


def _min_spacing(points: np.ndarray) -> float:
    if len(points) < 2:
        return math.inf
    d, _ = cKDTree(points).query(points, k=2)
    return float(d[:, 1].min())


#: Speed limits a straight move is re-timed at when its drones, each on its own S-curve,
#: come closer than the limit (the CAPT bound holds on one shared timing curve only; the
#: slower the move, the nearer its per-drone curves come to one).
STRAIGHT_RETIME_SCALES = (1.0, 0.7, 0.5, 0.35)


def _straight_retimed(
    name: str, start: np.ndarray, goal: np.ndarray, show: Show, homes: np.ndarray
) -> tuple[_Move, ValidationResult]:
    """The straight move at the show's speeds, re-timed slower while its flown profiles
    break the separation (and the end points leave room for it); the safest kept."""
    best: tuple[_Move, ValidationResult] | None = None
    room = min(_min_spacing(start), _min_spacing(goal)) >= show.limits.min_separation_m
    floor = math.inf
    for scale in STRAIGHT_RETIME_SCALES:
        if scale >= floor:  # the spread's deviation already slowed the move further
            continue
        move = _straight_move(name, "transition", start, goal, show, homes, scale)
        assert isinstance(move.legs, moves.MoveLegs)
        floor = move.legs.speed_scale
        move.details["retimed_speed_scale"] = floor
        check, _ = _move_check(move, show.limits)
        if best is None or check.min_separation_m > best[1].min_separation_m:
            best = (move, check)
        separation = any(v.kind == "separation" for v in check.violations)
        if check.ok or not separation or not room:
            break
    assert best is not None
    return best


def _plan_move(
    name: str, start: np.ndarray, goal: np.ndarray, show: Show, objective: str, homes: np.ndarray
) -> _Move:
    """Paths and timing for one transition, with the configured planner."""
    limits, planner = show.limits, show.choreography.planner
    capt = capt_facts(start, goal, objective, limits.min_separation_m)
    if planner in ("straight", "auto"):
        move, check = _straight_retimed(name, start, goal, show, homes)
        move.details.update(capt)
        if planner == "straight":
            return move
        move.details["straight_min_separation_m"] = check.min_separation_m
        if check.ok:
            move.details["auto"] = "straight lines validated"
            return move
        if not any(v.kind == "separation" for v in check.violations):
            # Paths around each other cannot fix a formation outside the fence or ceiling.
            move.details["auto"] = (
                f"straight lines fail without a separation breach ({describe(check)}); "
                "no APF repair tried"
            )
            return move
        straight, straight_check = move, check
    apf, apf_check = _best_apf(name, start, goal, show, homes)
    apf.details.update(capt)
    apf.details["apf_min_separation_m"] = apf_check.min_separation_m
    if planner == "apf":
        return apf
    apf.details["straight_min_separation_m"] = straight_check.min_separation_m
    if apf_check.ok:
        apf.details["auto"] = (
            f"straight lines failed ({describe(straight_check)}); APF repair validated"
        )
        return apf
    # Neither validates: keep the safer of the two; the show's validation reports it.
    best = apf if apf_check.min_separation_m > straight_check.min_separation_m else straight
    best.details["auto"] = (
        f"straight lines failed ({describe(straight_check)}); APF repair failed too "
        f"({describe(apf_check)}); kept {best.planner}"
    )
    best.details["apf_min_separation_m"] = apf_check.min_separation_m
    return best


# ---------------------------------------------------------------- the show


def _slot_colors(form_colors: np.ndarray, lit: np.ndarray, assignment: np.ndarray) -> np.ndarray:
    c = np.asarray(form_colors, dtype=np.uint8)[assignment].copy()
    c[~np.asarray(lit, dtype=bool)[assignment]] = 0
    return c


def _hold_s(show: Show, index: int, name: str) -> float:
    """The display's hold_s from show.yaml: by name, else by position in the list."""
    for d in show.displays:
        if d.name == name:
            return d.hold_s
    if index < len(show.displays):
        return show.displays[index].hold_s
    raise ShowgenError(f"display {name!r} is not in show.yaml's displays; rebuild the formations")


def _check_displays(show: Show, displays: tuple[DisplayFormation, ...]) -> int:
    if not displays:
        raise ShowgenError("the show has no displays; add at least one under displays:")
    sizes = {d.formation.name: len(d.formation.positions) for d in displays}
    n = next(iter(sizes.values()))
    if len(set(sizes.values())) != 1:
        raise ShowgenError(
            f"every display must have one slot per drone, got {sizes}; one fleet flies every "
            "display (set fleet.count, or let the formation stage pick it)"
        )
    if show.fleet.count is not None and n != show.fleet.count:
        raise ShowgenError(
            f"the displays have {n} slots but fleet.count is {show.fleet.count}; "
            "rebuild the formations for the fleet"
        )
    return n


def choreograph(show: Show, displays: tuple[DisplayFormation, ...]) -> Choreography:
    """The whole show from ground to ground: transitions, keyframes, colours, segments."""
    n = _check_displays(show, displays)
    ch, lau = show.choreography, show.launch
    launch = launch_grid(lau, n)
    lifted = launch.copy()
    lifted[:, 2] = layered_heights(lau, n)
    # Assign on the design points, fly the wire's: the quantised sets are millimetres off
    # every plane and coinciding group the exact solvers use (16,000 drones: 3 s -> 350 s)
    lifted_design = lifted
    lifted = _on_wire(show, launch, lifted[:, None])[:, 0]

    # (move, hold after it, colours before, colours after, Transition fields)
    plan: list[tuple[_Move, float, np.ndarray, np.ndarray, dict]] = []
    black = np.zeros((n, 3), dtype=np.uint8)
    ident = np.arange(n)

    def fixed(name: str, from_name: str, to_name: str, move: _Move) -> dict:
        return {
            "name": name,
            "from_name": from_name,
            "to_name": to_name,
            "assignment": ident.copy(),
            "objective": "fixed",
            "assignment_cost": float(((move.goal - move.start) ** 2).sum()),
            "longest_flight_m": float(
                np.sqrt(((move.goal - move.start) ** 2).sum(axis=1)).max(initial=0.0)
            ),
            "solve_s": 0.0,
        }

    takeoff = _vertical_move(
        "takeoff", "takeoff", moves.takeoff_move(launch, lifted, show), lifted, show
    )
    takeoff.details["layers"] = lau.takeoff_layers
    plan.append((takeoff, 0.0, black, black, fixed("takeoff", "ground", "takeoff", takeoff)))

    here, here_name, here_colors = lifted, "takeoff", black
    here_design = lifted_design
    for disp_index, disp in enumerate(displays):
        form = disp.formation
        slots = np.asarray(form.positions, dtype=np.float64)
        a = assign(here_design, slots, ch.objective)
        goal = _on_wire(show, launch, slots[a.assignment][:, None])[:, 0]
        name = f"{here_name}->{form.name}"
        move = _plan_move(name, here, goal, show, ch.objective, launch)
        move.details["assignment_method"] = a.method
        if a.certificate:
            move.details["assignment_certificate"] = a.certificate_summary()
        colors = _slot_colors(form.colors, form.lit, a.assignment)
        hold = _hold_s(show, disp_index, form.name)
        plan.append(
            (
                move,
                hold,
                here_colors,
                colors,
                {
                    "name": name,
                    "from_name": here_name,
                    "to_name": form.name,
                    "assignment": np.asarray(a.assignment, dtype=np.int64),
                    "objective": a.objective,
                    "assignment_cost": float(a.cost),
                    "longest_flight_m": float(a.longest_m),
                    "solve_s": float(a.solve_s),
                },
            )
        )
        here, here_name, here_colors = goal, form.name, colors
        here_design = slots[a.assignment]

    # landing: above the landing slots (layered), then straight down
    if lau.landing == "own_slot":
        land_assign = ident.copy()
        a_cost = a_long = a_solve = None
        objective = "fixed"
        method = "own launch slot"
        certificate: dict = {}
    else:
        la = assign(here_design, lifted_design, ch.objective)
        certificate = la.certificate_summary()
        land_assign = np.asarray(la.assignment, dtype=np.int64)
        a_cost, a_long, a_solve, objective, method = (
            float(la.cost),
            float(la.longest_m),
            float(la.solve_s),
            la.objective,
            la.method,
        )
    landing_positions = launch[land_assign]
    approach = _on_wire(show, launch, lifted[land_assign][:, None])[:, 0]
    name = f"{here_name}->approach"
    move = _plan_move(name, here, approach, show, objective, launch)
    move.details["assignment_method"] = method
    if certificate:
        move.details["assignment_certificate"] = certificate
    rec = fixed(name, here_name, "approach", move)
    rec["assignment"] = land_assign
    rec["objective"] = objective
    if a_cost is not None:
        rec.update(assignment_cost=a_cost, longest_flight_m=a_long, solve_s=a_solve)
    plan.append((move, 0.0, here_colors, black, rec))
    # the final descent: ArduCopter's NAV_LAND straight down from the approach point
    descent = _vertical_move(
        "landing",
        "landing",
        moves.landing_move(approach, landing_positions, show),
        landing_positions,
        show,
    )
    plan.append((descent, 0.0, black, black, fixed("landing", "approach", "ground", descent)))
    plan[-1][4]["assignment"] = land_assign.copy()

    return _assemble(show, launch, landing_positions, plan)


def _assemble(
    show: Show,
    launch: np.ndarray,
    landing_positions: np.ndarray,
    plan: list[tuple[_Move, float, np.ndarray, np.ndarray, dict]],
) -> Choreography:
    """Lay the moves and holds on one time line (moves on whole seconds) and sample them."""
    sample_s = show.choreography.sample_s
    n = len(launch)
    pieces: list[tuple[str, str, float, np.ndarray, int]] = []  # name, kind, t0, local t, plan idx
    t_cursor = 0.0
    starts: list[float] = []
    holds: list[float] = []
    for idx, (move, hold, _, _, _) in enumerate(plan):
        starts.append(t_cursor)
        pieces.append((move.name, move.kind, t_cursor, move.keyframe_t, idx))
        t_end = t_cursor + move.duration_s
        if idx == len(plan) - 1:
            holds.append(0.0)
            break
        # The next move's absolute NAV_DELAY lies after the display's hold and after the
        # slowest autopilot of the spread has arrived, with the stated reserve: one missed by
        # a millisecond waits a day on ArduPilot (AP_RTC::get_time_utc).
        ready = t_cursor + move.worst_duration_s + moves.DELAY_RESERVE_S
        nxt = float(math.ceil(max(t_end + hold, ready) - 1e-9))
        holds.append(nxt - t_end)
        if nxt - t_end > 1e-9:
            to_name = plan[idx][4]["to_name"]
            pieces.append(
                (
                    f"hold {to_name}",
                    "hold",
                    t_end,
                    moves.keyframe_times(nxt - t_end, sample_s),
                    -1 - idx,
                )
            )
        t_cursor = nxt

    k_total = 1 + sum(len(p[3]) - 1 for p in pieces)
    t_all = np.empty(k_total)
    pos = np.empty((n, k_total, 3))
    col = np.empty((n, k_total, 3), dtype=np.uint8)
    segments: list[Segment] = []
    k0 = 0
    for name, kind, t0, tl, idx in pieces:
        k1 = k0 + len(tl) - 1
        t_all[k0 : k1 + 1] = t0 + tl
        if idx >= 0:
            move, _, c_from, c_to, _ = plan[idx]
            pos[:, k0 : k1 + 1] = move.keyframes()
            f = np.clip(move.progress, 0.0, 1.0)[None, :, None]
            blend = (1.0 - f) * c_from[:, None, :].astype(np.float64) + f * c_to[:, None, :]
            col[:, k0 : k1 + 1] = np.rint(blend).astype(np.uint8)
        else:
            move, _, _, c_to, _ = plan[-1 - idx]
            pos[:, k0 : k1 + 1] = move.goal[:, None, :]
            col[:, k0 : k1 + 1] = c_to[:, None, :]
        segments.append(Segment(name, kind, float(t0), float(t0 + tl[-1]), k0, k1))
        k0 = k1
    # Moves end exactly on their goals; holds repeat them. Pin the show's two ends exactly.
    pos[:, 0] = launch
    pos[:, -1] = landing_positions

    transitions = []
    for idx, (move, _, _, _, rec) in enumerate(plan):
        details = dict(move.details)
        details["hold_after_s"] = holds[idx]
        transitions.append(
            Transition(
                planner=move.planner,
                t_start_s=starts[idx],
                duration_s=move.duration_s,
                details=details,
                **rec,
            )
        )
    traj = Trajectories(t=t_all, positions=pos, colors=col, segments=tuple(segments))
    scheduled = tuple(
        moves.ScheduledMove(
            move.name,
            move.kind,
            starts[idx],
            move.legs,
            c_to,
            rec["to_name"] if move.kind == "transition" and rec["to_name"] != "approach" else None,
        )
        for idx, (move, _, _, c_to, rec) in enumerate(plan)
    )
    return Choreography(
        launch_positions=launch,
        landing_positions=landing_positions,
        transitions=tuple(transitions),
        trajectories=traj,
        moves=scheduled,
    )
