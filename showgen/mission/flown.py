"""What the drones fly from their missions: each mission stored as ArduPilot stores it and
flown by the one model of ArduCopter (``showgen.flight``), at the nominal autopilot and at
every corner of the parameter spread.

``fly_fleet`` gives the flown trajectories (the validator checks those, not the plan);
``spread_check`` flies the corners and says, per corner, the least separation, the absolute
NAV_DELAYs reached late (each waits a day), how late each display is reached, and how far
the flight strays from the plan.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .. import moves
from ..autopilot import auto
from ..autopilot.params import NOMINAL_LIFTOFF_S, Corner
from ..config import Show
from ..errors import ShowgenError
from ..flight import MISSION_START_S, commands_of, epoch_ms, positions
from ..model import Choreography, DroneMission, Trajectories
from ..parallel import Job, fork_map, run_jobs, shared_array, split, workers

#: An absolute NAV_DELAY that waits longer than this was reached after its time of day.
MISSED_WAIT_S = 12 * 3600.0


def fly_fleet(
    show: Show,
    choreo: Choreography,
    commands: Sequence[Sequence[auto.Command]],
    corner: Corner,
    like: Sequence[auto.Flight] | None = None,
) -> list[auto.Flight]:
    """Every drone's flight from its stored commands, starting AUTO at ``MISSION_START_S``;
    ``like``: flights of the same missions by an autopilot differing in jerk and snap only,
    whose legs' speeds are reused."""
    ep = epoch_ms(show.timing.start_utc)
    origin = np.zeros((len(commands), 3))  # each drone's frame is around its home
    first = [s for f in like for s in f.specs] if like is not None else None
    return auto.fly_missions(commands, origin, corner, MISSION_START_S, ep, first_pass=first)


def reconstruct_trajectories(
    show: Show, missions: Sequence[DroneMission], choreo: Choreography
) -> Trajectories:
    """The trajectories the nominal autopilot flies from the missions alone, on the plan's
    keyframes and with its colours. Refuses missions whose legs the autopilot would not
    fly at the planned speeds (``check_legs``)."""
    return fly_nominal(show, missions, choreo)[0]


def fly_nominal(
    show: Show, missions: Sequence[DroneMission], choreo: Choreography
) -> tuple[Trajectories, list[auto.Flight]]:
    """``reconstruct_trajectories`` and the flights it samples (for ``spread_check``; none
    above ``SPREAD_FLIGHT_MAX_DRONES``, whose spread is flown from the plan: that fleet is
    flown in parts on every core, each part writing its drones' rows)."""
    traj = choreo.trajectories
    if show.mission.dialect == "px4":
        return traj, []  # not modelled: PX4 timing is unverified (the build says so)
    n = len(missions)
    if n > SPREAD_FLIGHT_MAX_DRONES:
        pos = shared_array((n, len(traj.t), 3))
        parts = split(n, max(workers(), math.ceil(n / FLY_PART_DRONES)))
        fork_map(_fly_rows, (show, missions, choreo, pos), parts)
        flights: list[auto.Flight] = []
    else:
        pos, flights = _fly_part(show, missions, choreo, 0)
    flown = Trajectories(t=traj.t, positions=pos, colors=traj.colors, segments=traj.segments)
    return flown, flights


#: Drones a worker flies at once (their flights are dropped before the next part: memory).
FLY_PART_DRONES = 1000


def _fly_part(
    show: Show, missions: Sequence[DroneMission], choreo: Choreography, first: int
) -> tuple[np.ndarray, list[auto.Flight]]:
    """Drones ``first .. first + len(missions) - 1`` flown by the nominal autopilot and
    checked (``check_legs``): their (n, K, 3) positions on the plan's keyframes, flights."""
    commands = commands_of([m.items for m in missions], first_drone=first + 1)
    flights = fly_fleet(show, choreo, commands, moves.corners(show)[0])
    check_legs(choreo, flights, first)
    homes = choreo.launch_positions[first : first + len(missions)]
    return positions(show.site, homes, flights, choreo.trajectories.t), flights


def _fly_rows(payload: tuple, rows: tuple[int, int]) -> None:
    """One worker's share of ``fly_nominal``: its drones' rows of the shared positions."""
    show, missions, choreo, out = payload
    lo, hi = rows
    out[lo:hi] = _fly_part(show, missions[lo:hi], choreo, lo)[0]


#: A leg's built track speed may differ from the plan's by this fraction (the stored
#: waypoints are quantised: e7 degrees and whole centimetres).
SPEED_MATCH_FRACTION = 0.005


def check_legs(choreo: Choreography, flights: Sequence[auto.Flight], first: int = 0) -> None:
    """Every leg flown with the speeds the plan commands for it, in force when ArduCopter
    builds it; no speed change reaching a leg in flight; nothing the model flags. Raises a
    ShowgenError naming the first drone and leg that breaks this. ``flights`` are drones
    ``first``, ``first + 1``, ... of the fleet."""
    planned: list[list[float]] = [[] for _ in flights]
    for mv in choreo.moves:
        if not isinstance(mv.legs, moves.MoveLegs):
            continue
        moving = mv.legs.moving()
        for i in range(len(flights)):
            k = first + i
            planned[i].extend(float(v) for v in mv.legs.track_speed_ms[k][moving[k]])
    for i0, f in enumerate(flights):
        i = first + i0
        if f.problems:
            raise ShowgenError(
                f"drone {i + 1}: {f.problems[0]}; the mission is not flown as planned"
            )
        rtl = {n.seq for n in f.navs if n.command == auto.MAV_CMD_NAV_RETURN_TO_LAUNCH}
        legs = [leg for leg in f.legs if leg.seq not in rtl]
        if len(legs) != len(planned[i0]):
            raise ShowgenError(
                f"drone {i + 1}: the autopilot flies {len(legs)} legs, the plan has "
                f"{len(planned[i0])}; rebuild the missions"
            )
        for leg, want in zip(legs, planned[i0], strict=True):
            if leg.late_speed_change or abs(leg.track_speed_ms - want) > SPEED_MATCH_FRACTION * max(
                want, 0.1
            ):
                raise ShowgenError(
                    f"drone {i + 1}, item {leg.seq}: ArduCopter builds this leg at "
                    f"{leg.track_speed_ms:.3f} m/s where the plan commands {want:.3f} m/s "
                    "(the speed would not take); the missions are not flown as planned"
                )


@dataclass(frozen=True)
class CornerResult:
    """One autopilot of the spread flying the whole show."""

    corner: str
    min_separation_m: float
    min_separation_at: tuple[int, int, float]
    violations: int  # limits broken at this corner (separation, speed, ...)
    delays_missed: int  # absolute NAV_DELAYs reached after their second (each waits a day)
    least_delay_spare_s: float  # the shortest wait of an absolute NAV_DELAY after liftoff
    display_late_s: float  # the latest arrival at a display after its planned time
    max_deviation_m: float  # largest distance from the plan at any keyframe
    problems: tuple[str, ...]


def spread_check(
    show: Show,
    choreo: Choreography,
    missions: Sequence[DroneMission],
    nominal: Sequence[auto.Flight] | None = None,
) -> tuple[CornerResult, ...]:
    """Fly the missions at the nominal autopilot and every corner of the spread (the
    corners in the machine's worker processes, ``showgen.parallel``); ``nominal``: the
    nominal flights if already flown (``fly_nominal``)."""
    return run_jobs([spread_job(show, choreo, missions, nominal)])[0]


def spread_job(
    show: Show,
    choreo: Choreography,
    missions: Sequence[DroneMission],
    nominal: Sequence[auto.Flight] | None = None,
) -> Job:
    """``spread_check`` as a job for the workers (one piece a corner), to share them with
    another stage's work (``parallel.run_jobs``)."""
    corners = list(moves.corners(show)) if show.mission.dialect != "px4" else []
    if len(missions) > SPREAD_FLIGHT_MAX_DRONES:
        # a large fleet: the corners from the plan's moves rebuilt with each corner's jerk,
        # snap and liftoff (the same legs, speeds and delays the nominal flight of the
        # missions has just been checked to fly: check_legs), vectorised over the fleet
        return Job(_plan_corner_result, (show, choreo), corners, tuple)
    commands = commands_of([m.items for m in missions]) if corners else []
    if corners and not nominal:
        nominal = fly_fleet(show, choreo, commands, corners[0])
    return Job(_corner_result, (show, choreo, commands, nominal), corners, tuple)


#: Up to this many drones every corner of the spread flies the missions themselves
#: (about 1 ms of Python per drone and corner); a larger fleet's corners are flown from
#: the plan's moves, vectorised.
SPREAD_FLIGHT_MAX_DRONES = 2000


def corner_positions(choreo: Choreography, corner: Corner, t_s: np.ndarray) -> np.ndarray:
    """(N, K, 3) the show at times ``t_s`` as autopilot ``corner`` flies the plan's moves:
    each move from its absolute NAV_DELAY's second with the corner's S-curve jerk and snap
    (the commanded speeds and relative delays the same), the takeoff after the corner's
    liftoff delay."""
    t = np.asarray(t_s, dtype=np.float64)
    n = choreo.launch_positions.shape[0]
    out = np.broadcast_to(choreo.launch_positions[:, None, :], (n, len(t), 3)).copy()
    ms = choreo.moves
    for k, mv in enumerate(ms):
        t1 = ms[k + 1].t_start_s if k + 1 < len(ms) else math.inf
        sel = (t >= mv.t_start_s) & (t < t1)
        if not sel.any():
            continue
        local = t[sel] - mv.t_start_s
        legs = mv.legs
        if isinstance(legs, moves.MoveLegs):
            out[:, sel] = moves.corner_positions(legs, corner.params, local)
        else:
            shift = corner.liftoff_s - NOMINAL_LIFTOFF_S if legs.kind == "takeoff" else 0.0
            out[:, sel] = legs.positions(local - shift)
    return out


def _plan_corner_result(payload: tuple, corner: Corner) -> CornerResult:
    """One corner of the spread flying the plan's moves (``corner_positions``), judged."""
    import os

    from ..validate import validate

    os.environ["SHOWGEN_WORKERS"] = "1"
    show, choreo = payload
    traj = choreo.trajectories
    pos = corner_positions(choreo, corner, traj.t)
    check = validate(
        Trajectories(t=traj.t, positions=pos, colors=traj.colors, segments=traj.segments),
        show.limits,
    )
    ms = choreo.moves
    spare, late = math.inf, 0.0
    for k, mv in enumerate(ms[:-1]):
        legs = mv.legs
        if isinstance(legs, moves.MoveLegs):
            built, dur = moves.corner_durations(legs, corner.params)
            arrive = built
        else:
            shift = corner.liftoff_s - NOMINAL_LIFTOFF_S if legs.kind == "takeoff" else 0.0
            arrive = legs.duration_s + shift
        spare = min(spare, ms[k + 1].t_start_s - (mv.t_start_s + arrive))
        if mv.display is not None:
            late = max(late, mv.t_start_s + arrive - mv.display_at_s)
    return CornerResult(
        corner=corner.name,
        min_separation_m=check.min_separation_m,
        min_separation_at=check.min_separation_at,
        violations=len(check.violations),
        delays_missed=0 if spare > 0 else 1,
        least_delay_spare_s=spare,
        display_late_s=max(late, 0.0),
        max_deviation_m=float(np.linalg.norm(pos - traj.positions, axis=2).max(initial=0.0)),
        problems=(),
    )


def _corner_result(payload: tuple, corner: Corner) -> CornerResult:
    """One corner of the spread flying the whole show, judged."""
    import os

    from ..validate import validate

    os.environ["SHOWGEN_WORKERS"] = "1"  # a worker does not fork workers of its own
    show, choreo, commands, nominal = payload
    traj = choreo.trajectories
    # the nominal autopilot has flown already (fly_nominal): its flights are reused
    same = corner.params == moves.corners(show)[0].params and corner.liftoff_s == NOMINAL_LIFTOFF_S
    flights = nominal if same else fly_fleet(show, choreo, commands, corner, like=nominal)
    pos = positions(show.site, choreo.launch_positions, flights, traj.t)
    check = validate(
        Trajectories(t=traj.t, positions=pos, colors=traj.colors, segments=traj.segments),
        show.limits,
    )
    missed, spare, late = 0, math.inf, -math.inf
    problems: list[str] = []
    display_at = _display_times(choreo)
    for d, f in enumerate(flights):
        for rec in f.delays:
            if rec.absolute and rec.t_start_s > MISSION_START_S + 1e-6:
                if rec.wait_s > MISSED_WAIT_S:
                    missed += 1
                else:
                    spare = min(spare, rec.wait_s)
        for t0, t1, planned in display_at:
            ends = [
                n.t_end_s
                for n in f.navs
                if n.command == auto.MAV_CMD_NAV_WAYPOINT and t0 - 1e-6 <= n.t_start_s < t1
            ]
            if ends:
                late = max(late, max(ends) - planned)
        if f.problems and len(problems) < 5:
            problems.extend(f"drone {d + 1}: {p}" for p in f.problems[:2])
    return CornerResult(
        corner=corner.name,
        min_separation_m=check.min_separation_m,
        min_separation_at=check.min_separation_at,
        violations=len(check.violations),
        delays_missed=missed,
        least_delay_spare_s=spare,
        display_late_s=max(late, 0.0) if late > -math.inf else 0.0,
        max_deviation_m=float(np.linalg.norm(pos - traj.positions, axis=2).max(initial=0.0)),
        problems=tuple(problems),
    )


def _display_times(choreo: Choreography) -> list[tuple[float, float, float]]:
    """(start, next move's start, when it is formed) of every display move, seconds."""
    out = []
    ms = choreo.moves
    for k, mv in enumerate(ms):
        if mv.display is not None:
            t1 = ms[k + 1].t_start_s if k + 1 < len(ms) else math.inf
            out.append((mv.t_start_s, t1, mv.display_at_s))
    return out
