"""What ArduCopter 4.5 in AUTO does with a mission: the sequence of commands, in time.

Input: one drone's mission as AP_Mission stores it (``Command``: the canonical fields, the
location already in the show frame), a ``Corner`` (parameters and liftoff delay), the
mission's start time and the UTC epoch of t = 0. Output: a ``Flight``, a time line of
pieces (hold, S-curve leg, takeoff climb, landing descent) with a record of every NAV
command, every NAV_DELAY and every leg's speeds as built (``fly_missions``, ``fly_mission``).
``positions_at`` turns flights into positions at given times.

Rules, each from the firmware:
- ``AP_Mission::update`` / ``advance_current_nav_cmd``: when a NAV command completes, the
  commands after it are walked: the first DO found starts right away, *before* the next NAV
  command starts (same loop); the NAV starts; later DOs start one at a time,
  ``advance_current_do_cmd`` at every other loop tick (a DO is started in one tick and
  verified complete in the next), so DO k (k >= 2) starts 2k-3 ticks after the NAV. When the
  NAV completes first, DOs not yet started are dropped (the walk resets ``_do_cmd``).
- ``ModeAuto::init``: ``wp_and_spline_init`` (speeds back to WPNAV_SPEED, _UP, _DN) and
  ``desired_speed_override`` cleared.
- ``ModeAuto::do_change_speed``: speed > 0 only; type 2 climb, 3 descent, else horizontal
  (``AC_WPNav::set_speed_xy`` ignores < WPNAV_WP_SPEED_MIN, 20 cm/s); each also recorded
  as an override. It reaches the leg in flight through ``update_track_with_speed_accel_
  limits`` -> ``SCurve::set_speed_max``, which changes nothing on a leg already past its
  constant-speed phase (a finished leg) and rebuilds a leg whose time is still 0.
- ``ModeAuto::wp_start``: when wp_nav is not active (no wp_run in the last 200 ms: after
  a takeoff or from the ground), ``wp_and_spline_init`` with the override's horizontal speed
  (clamped to 20 cm/s) and the override's climb/descent speeds; else the speeds in force.
- ``AC_WPNav::set_wp_destination``: a fast waypoint's pre-built next leg is used as it was
  built (with the speeds in force when the previous leg started); otherwise
  ``SCurve::calculate_track`` now, with the position controller's speeds, WPNAV_ACCEL,
  WPNAV_ACCEL_Z and the S-curve jerk and snap (``calc_scurve_jerk_and_snap``).
- ``ModeAuto::set_next_wp``: a waypoint with hold 0 whose next NAV is a waypoint is a fast
  waypoint (the next leg is built now); any other next command (NAV_DELAY, NAV_LAND,
  takeoff, RTL) makes the vehicle stop.
- ``ModeAuto::verify_nav_wp``: reached (S-curve finished, within WPNAV_RADIUS), then the
  hold: complete when whole seconds elapsed >= p1.
- ``ModeAuto::do_takeoff`` / ``takeoff_start``: the horizontal target is where the vehicle
  is; the altitude at least 1 m above it on the ground; ``_AutoTakeoff::run`` spools up
  (MOT_SPOOL_TIME), waits for liftoff (the corner's delay), climbs (``vertical``).
- ``ModeAuto::do_land``: with a location, first fly there at the current altitude (a leg),
  then ``land_start`` and the descent (``vertical.land_descent``); complete on touchdown.
- NAV_DELAY: ``clock``. NAV_RETURN_TO_LAUNCH: ``ModeRTL`` (``_fly_rtl``).
Perfect tracking: the vehicle is on its position target (the S-curve's time runs at real
time: ``_track_scalar_dt`` and the speed offset scaler stay 1).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from . import clock, tracks, vertical
from .flight_state import (
    LAND_DETECT_S,
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_DELAY,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LAST,
    MAV_CMD_NAV_LOITER_TIME,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    Command,
    DelayRecord,
    Flight,
    FlightState,
    LegRecord,
    NavRecord,
    Piece,
    Speeds,
    Start,
    later_dos_run,
    run_do,
    target_of,
)
from .params import LOOP_DT_S, Corner
from .rtl import (
    fly_rtl,
    land,
)
from .waypoints import (
    fly_leg,
    fly_run,
    is_fast,
)

__all__ = [
    "LAND_DETECT_S",
    "MAV_CMD_DO_CHANGE_SPEED",
    "MAV_CMD_NAV_DELAY",
    "MAV_CMD_NAV_LAND",
    "MAV_CMD_NAV_LAST",
    "MAV_CMD_NAV_LOITER_TIME",
    "MAV_CMD_NAV_LOITER_UNLIM",
    "MAV_CMD_NAV_RETURN_TO_LAUNCH",
    "MAV_CMD_NAV_TAKEOFF",
    "MAV_CMD_NAV_WAYPOINT",
    "Command",
    "DelayRecord",
    "Flight",
    "LegRecord",
    "NavRecord",
    "Piece",
    "Start",
    "fly_mission",
    "fly_missions",
    "positions_at",
]


def fly_missions(
    missions: Sequence[Sequence[Command]],
    homes_m: np.ndarray,
    corner: Corner,
    mission_start_s: float,
    epoch_ms: int,
    start: Start | None = None,
    first_pass: Sequence[tracks.TrackSpec] | None = None,
) -> list[Flight]:
    """Fly many drones' stored missions (seq 0 = home is skipped) from ``mission_start_s``
    (AUTO entered, armed, on the ground at the home) with one autopilot ``corner``; t = 0
    is ``epoch_ms`` UTC.

    Parameters
    ----------
    missions : sequence of (sequence of Command), n_drones long
        Per drone, the stored commands in seq order, seq 0 (home) first; ``position_m``
        in show-frame ENU metres.
    homes_m : (n_drones, 3) float array, show-frame ENU metres
        The launch slots, where each drone stands when AUTO starts.
    corner : Corner
        The autopilot's parameters (``CopterParams``) and its liftoff delay (s).
    mission_start_s : float
        When AUTO starts, seconds on the show's time line (t = 0 at ``epoch_ms``).
    epoch_ms : int
        The UTC of t = 0, milliseconds since the Unix epoch (what absolute NAV_DELAYs are
        measured against).
    start : Start or None
        Resume at another item, position or in the air, the same for every mission given
        (None: seq 1, on the ground at home).
    first_pass : sequence of TrackSpec or None
        The legs' specs of an earlier call on the same missions and start with an
        autopilot that differs only in jerk and snap (``Flight.specs``); they are given this
        corner's jerk and snap and the first pass is skipped.

    Returns
    -------
    list of Flight, n_drones long
        Per drone the time line (``pieces``, seconds on the show's time line; ``end_s``
        when its mission ended), the NAV, NAV_DELAY and leg records and any problems; all
        flights share one ``TrackSet`` of every leg.

    Two passes: the legs' speeds do not depend on the clock, so every leg of every drone is
    built first and its S-curve computed in one vectorised call; then each time line is
    laid with those durations (a DO whose turn comes after its NAV ended is checked then).
    """
    homes = np.asarray(homes_m, dtype=np.float64).reshape(-1, 3)
    jerk, snap = tracks.jerk_and_snap(corner.params)
    if first_pass is not None:
        specs = [replace(s, jerk_msss=jerk, snap_mssss=snap) for s in first_pass]
    else:
        specs = []
        for cmds, home in zip(missions, homes, strict=True):
            specs.extend(
                _fly(cmds, home, corner, mission_start_s, epoch_ms, None, start).legs_specs
            )
    track_set = tracks.TrackSet.build(specs)
    durations = track_set.durations_s()
    out = []
    at = 0
    for cmds, home in zip(missions, homes, strict=True):
        st = _fly(cmds, home, corner, mission_start_s, epoch_ms, (durations, at, specs), start)
        at += len(st.leg_specs)
        out.append(
            Flight(
                pieces=tuple(st.pieces),
                tracks=track_set,
                navs=tuple(st.navs),
                delays=tuple(st.delays),
                legs=tuple(st.legs),
                end_s=st.t,
                problems=tuple(st.problems),
                specs=tuple(st.leg_specs),
            )
        )
    return out


def fly_mission(
    commands: Sequence[Command],
    home_m: np.ndarray,
    corner: Corner,
    mission_start_s: float,
    epoch_ms: int,
) -> Flight:
    """One drone's flight (``fly_missions`` of one).

    Parameters
    ----------
    commands : sequence of Command
        The stored commands in seq order, seq 0 (home) first.
    home_m : (3,) float array, show-frame ENU metres
        The launch slot.
    corner : Corner
        The autopilot's parameters and its liftoff delay (s).
    mission_start_s : float
        When AUTO starts, seconds on the show's time line.
    epoch_ms : int
        The UTC of t = 0, milliseconds since the Unix epoch.

    Returns
    -------
    Flight
        The time line, the NAV, NAV_DELAY and leg records and any problems.
    """
    return fly_missions([commands], np.asarray(home_m)[None, :], corner, mission_start_s, epoch_ms)[
        0
    ]


def _fly(
    commands: Sequence[Command],
    home_m: np.ndarray,
    corner: Corner,
    mission_start_s: float,
    epoch_ms: int,
    known: tuple[np.ndarray, int, list[tracks.TrackSpec]] | None,
    start: Start | None = None,
) -> FlightState:
    """Sequence one mission. ``known`` = (durations of all legs, this drone's first leg
    index, their specs) in the second pass; None in the first (legs' durations unknown)."""
    p = corner.params
    st = FlightState(
        p,
        corner,
        int(epoch_ms),
        float(mission_start_s),
        np.array(home_m, float),
        Speeds.initial(p),
    )
    st.known = known
    st.home = np.array(home_m, dtype=float)
    start = start or Start()
    if start.position_m is not None:
        st.pos = np.array(start.position_m, dtype=np.float64)
    st.landed = not start.airborne
    jerk, snap = tracks.jerk_and_snap(p)
    cmds = [c for c in commands if c.seq >= max(1, start.seq)]
    i = 0
    while True:
        # advance_current_nav_cmd: the DOs before the next NAV; the first runs before it starts
        group: list[Command] = []
        while i < len(cmds) and not cmds[i].is_nav:
            group.append(cmds[i])
            i += 1
        if group:
            run_do(st, group[0])
        if i >= len(cmds):
            break
        nav = cmds[i]
        i += 1
        if nav.command == MAV_CMD_NAV_WAYPOINT and is_fast(nav, cmds, i):
            i = fly_run(st, cmds, i - 1, group[1:])
            continue
        t_nav = st.t
        st_end = _run_nav(st, nav, cmds, i, jerk, snap, group[1:])
        st.navs.append(NavRecord(nav.seq, nav.command, t_nav, st_end))
        if nav.command in (MAV_CMD_NAV_LAND, MAV_CMD_NAV_RETURN_TO_LAUNCH) and st.landed:
            break
    return st


def _run_nav(
    st: FlightState,
    nav: Command,
    cmds: list[Command],
    next_index: int,
    jerk: float,
    snap: float,
    later: list[Command],
) -> float:
    """Start one NAV command and fly it to completion; returns its completion time."""
    p = st.params
    t_nav = st.t
    if nav.command == MAV_CMD_NAV_DELAY:
        now_ms = st.epoch_ms + int(math.floor(st.t * 1000.0))
        wait_ms = clock.nav_delay_ms(nav.p1, nav.p2, nav.p3, nav.p4, now_ms)
        t_end = clock.nav_delay_end_s(st.t, wait_ms, LOOP_DT_S)
        st.delays.append(
            DelayRecord(
                nav.seq,
                st.t,
                wait_ms / 1000.0,
                t_end,
                clock.nav_delay_is_absolute(nav.p1),
                f"Delaying {wait_ms // 1000} sec",
            )
        )
        for cmd in later_dos_run(st, later, t_nav, t_end):
            run_do(st, cmd)
        st.hold_until(t_end)
        return t_end

    if nav.command == MAV_CMD_NAV_TAKEOFF:
        target = target_of(nav, st.pos)
        z_goal = max(target[2], st.pos[2] + (1.0 if st.landed else 0.0))
        # later DOs run at once (the climb lasts longer than a few ticks)
        for cmd in later_dos_run(st, later, t_nav, math.inf):
            run_do(st, cmd)
        if st.landed:
            st.hold_until(st.t + p.mot_spool_time_s + st.corner.liftoff_s)
            st.landed = False
        climb = z_goal - st.pos[2]
        if climb > 0.0:
            prof = vertical.takeoff_climb(climb, st.speeds.up, p)
            start = tuple(st.pos)
            st.pos = st.pos + np.array([0.0, 0.0, prof.dz_m[-1]])
            st.pieces.append(
                Piece("climb", st.t, st.t + prof.duration_s, start, tuple(st.pos), profile=prof)
            )
            st.t += prof.duration_s
        st.wp_active = False
        return st.t

    if nav.command == MAV_CMD_NAV_WAYPOINT:
        target = target_of(nav, st.pos)
        fast = False  # a fly-through waypoint is flown by fly_run
        fly_leg(st, nav.seq, target, jerk, snap, later, fast)
        st.hold_until(st.t + max(0, int(nav.p1)))
        return st.t

    if nav.command == MAV_CMD_NAV_LAND:
        x, y = nav.position_m[0], nav.position_m[1]
        if not (math.isnan(x) or math.isnan(y)):
            # FlyToLocation at the current altitude (shift_alt_to_current_alt)
            fly_leg(st, nav.seq, np.array([x, y, st.pos[2]]), jerk, snap, later, False)
            later = []
        for cmd in later_dos_run(st, later, t_nav, math.inf):
            run_do(st, cmd)
        land(st)
        return st.t

    if nav.command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
        fly_rtl(st, nav.seq)
        return st.t

    st.problems.append(f"seq {nav.seq}: command {nav.command} is not modelled")
    return st.t


def positions_at(flights: Sequence[Flight], t_s: np.ndarray) -> np.ndarray:
    """Where each flight is at the times ``t_s``: before its first piece at that piece's
    start, after its last at its end.

    Every piece's keyframe range is found in one vectorised search and the legs of all
    flights are sampled in one call per shared ``TrackSet``.

    Parameters
    ----------
    flights : sequence of Flight, n_drones long
        ``fly_missions``' result (or any flights).
    t_s : (n_samples,) float array, seconds on the show's time line, increasing

    Returns
    -------
    positions : (n_drones, n_samples, 3) float array, show-frame ENU metres
        NaN for a flight without pieces.
    """
    t_s = np.asarray(t_s, dtype=np.float64)
    out = np.full((len(flights), len(t_s), 3), np.nan)
    rows = [(d, p) for d, f in enumerate(flights) for p in f.pieces]
    if not rows:
        return out
    t0 = np.array([p.t0_s for _, p in rows])
    t1 = np.array([p.t1_s for _, p in rows])
    los = np.searchsorted(t_s, t0, side="left")
    his = np.searchsorted(t_s, t1, side="right")
    for d, f in enumerate(flights):
        if f.pieces:
            out[d] = f.pieces[0].start_m
            out[d, t_s > f.pieces[-1].t1_s] = f.pieces[-1].end_m
    legs: dict[int, list[tuple[int, int, int, float, int]]] = {}
    sets: dict[int, tracks.TrackSet] = {}
    for (d, piece), lo, hi in zip(rows, los.tolist(), his.tolist(), strict=True):
        if hi <= lo:
            continue
        if piece.kind == "hold":
            out[d, lo:hi] = piece.start_m
        elif piece.kind == "run":
            assert piece.run_t_s is not None and piece.run_m is not None
            tau = t_s[lo:hi] - piece.t0_s
            for axis in range(3):
                out[d, lo:hi, axis] = np.interp(tau, piece.run_t_s, piece.run_m[:, axis])
        elif piece.kind == "leg":
            key = id(flights[d].tracks)
            sets[key] = flights[d].tracks
            legs.setdefault(key, []).append((d, lo, hi, piece.t0_s, piece.track))
        else:
            assert piece.profile is not None
            out[d, lo:hi] = piece.start_m
            out[d, lo:hi, 2] = piece.start_m[2] + piece.profile.at(t_s[lo:hi] - piece.t0_s)
    for key, found in legs.items():
        width = max(hi - lo for _, lo, hi, _, _ in found)
        index = np.array([r[4] for r in found])
        tau = np.zeros((len(found), width))
        for m, (_, lo, hi, t0_leg, _) in enumerate(found):
            tau[m, : hi - lo] = t_s[lo:hi] - t0_leg
        pts = sets[key].points(index, tau)
        for m, (d, lo, hi, _, _) in enumerate(found):
            out[d, lo:hi] = pts[m, : hi - lo]
    return out
