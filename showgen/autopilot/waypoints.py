"""Waypoint legs as ArduCopter builds them: ``ModeAuto::wp_start``,
``AC_WPNav::set_wp_destination`` (one rest-to-rest leg) and fly-through runs
(``ModeAuto::set_next_wp``, ``SCurve::advance_target_along_track``)."""

from __future__ import annotations

import math

import numpy as np

from . import tracks, wpnav
from .flight_state import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_LOITER_TIME,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_WAYPOINT,
    Command,
    FlightState,
    LegRecord,
    NavRecord,
    Piece,
    later_dos_run,
    next_nav,
    target_of,
)
from .params import LOOP_DT_S

_FLY_ON = (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LOITER_UNLIM, MAV_CMD_NAV_LOITER_TIME)


def is_fast(nav: Command, cmds: list[Command], next_index: int) -> bool:
    """``ModeAuto::set_next_wp``: a waypoint without a hold whose next NAV is a waypoint
    (or a loiter) is flown through: the next leg is built at once."""
    nxt = next_nav(cmds, next_index)
    return nav.p1 <= 0 and nxt is not None and nxt.command in _FLY_ON


def fly_run(st: FlightState, cmds: list[Command], first: int, later: list[Command]) -> int:
    """A run of fly-through waypoints from ``cmds[first]`` to the first that stops, flown as
    ArduCopter blends them (``wpnav.fly_legs``: ``SCurve::advance_target_along_track``
    with the previous and next legs). Leg k+1 is built when leg k starts, with the speeds in
    force then (``set_wp_destination_next``); a DO_CHANGE_SPEED inside the run reaches a
    pre-built leg in flight, so it only counts from the next build (and is recorded as a
    problem: its effect on the leg in flight is set_speed_max's, not modelled here).
    Returns the index of the command after the run."""
    p = st.params
    sp = st.speeds
    wp_start(st)
    for cmd in later_dos_run(st, later, st.t, math.inf):
        if cmd.command == MAV_CMD_DO_CHANGE_SPEED and sp.change(cmd):
            st.problems.append(
                f"seq {cmd.seq}: DO_CHANGE_SPEED reaches a fly-through leg in flight"
            )
    points = [np.array(st.pos)]
    speeds = [(sp.xy, sp.up, sp.dn)]  # leg 0, built now
    navs: list[Command] = []
    i = first
    while True:
        nav = cmds[i]
        navs.append(nav)
        points.append(target_of(nav, points[-1]))
        i += 1
        if not is_fast(nav, cmds, i):
            break
        # the next leg is built now, at this waypoint's start, with the speeds in force
        speeds.append((sp.xy, sp.up, sp.dn))
        while i < len(cmds) and not cmds[i].is_nav:
            if cmds[i].command == MAV_CMD_DO_CHANGE_SPEED and sp.change(cmds[i]):
                st.problems.append(
                    f"seq {cmds[i].seq}: DO_CHANGE_SPEED inside a fly-through run reaches a "
                    "leg in flight (SCurve::set_speed_max); counted from the next leg built"
                )
            i += 1
    pts = np.array(points)
    moving = np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-6
    if moving.any() and len(pts) > 2:
        run = wpnav.fly_legs(
            pts, tracks.wpnav_params(p), leg_speeds_ms=np.array(speeds), dt_s=LOOP_DT_S
        )
        t0 = st.t
        st.pieces.append(
            Piece(
                "run",
                t0,
                t0 + float(run.t_s[-1]),
                tuple(pts[0]),
                tuple(pts[-1]),
                run_t_s=run.t_s,
                run_m=run.pos_m,
            )
        )
        starts = [t0, *(t0 + float(r) for r in run.reached_s[:-1])]
        for k, nav in enumerate(navs):
            end = t0 + float(run.reached_s[k])
            st.navs.append(NavRecord(nav.seq, nav.command, starts[k], end))
            st.legs.append(
                LegRecord(
                    nav.seq,
                    starts[k],
                    end - starts[k],
                    float(np.linalg.norm(pts[k + 1] - pts[k])),
                    *speeds[k],
                    0.0,
                    k < len(navs) - 1,
                    False,
                )
            )
        st.t = t0 + float(run.t_s[-1])
    else:  # one leg after all (or nothing to fly): a leg from rest
        jerk, snap = tracks.jerk_and_snap(p)
        for nav, target in zip(navs, points[1:], strict=True):
            t_nav = st.t
            fly_leg(st, nav.seq, target, jerk, snap, [], False)
            st.navs.append(NavRecord(nav.seq, nav.command, t_nav, st.t))
    st.pos = pts[-1].copy()
    last = navs[-1]
    st.hold_until(st.t + max(0, int(last.p1)))
    if st.navs:
        rec = st.navs[-1]
        st.navs[-1] = NavRecord(rec.seq, rec.command, rec.t_start_s, st.t)
    return i


def wp_start(st: FlightState) -> None:
    """``ModeAuto::wp_start``: wp_nav not active (after a takeoff, from the ground) is
    initialised with the override's horizontal speed, then the override's climb and
    descent speeds."""
    if st.wp_active:
        return
    sp = st.speeds
    sp.wp_and_spline_init(st.params, sp.override_xy)
    if sp.override_up > 0.0:
        sp.up = sp.override_up
    if sp.override_dn > 0.0:
        sp.dn = sp.override_dn
    st.wp_active = True


def fly_leg(
    st: FlightState,
    seq: int,
    target: np.ndarray,
    jerk: float,
    snap: float,
    later: list[Command],
    fast: bool,
) -> None:
    """``wp_start`` + ``set_wp_destination``: build the leg with the speeds in force, fly it."""
    p = st.params
    sp = st.speeds
    wp_start(st)
    spec = tracks.TrackSpec(
        origin_m=tuple(st.pos),
        destination_m=tuple(target),
        speed_xy_ms=sp.xy,
        speed_up_ms=sp.up,
        speed_dn_ms=sp.dn,
        accel_xy_mss=p.wpnav_accel_mss,
        accel_z_mss=p.wpnav_accel_z_mss,
        jerk_msss=jerk,
        snap_mssss=snap,
    )
    index = len(st.leg_specs)
    if st.known is None:
        duration = 0.0  # first pass: only the speeds matter
    else:
        durations, first, specs = st.known
        if specs[first + index] == spec:
            duration = float(durations[first + index])
        else:  # a DO dropped in this pass changed the speeds: build this leg alone
            duration = tracks.duration_s(spec)

    # later DOs of the group start after the leg has started: a speed change then reaches
    # the leg in flight (set_speed_max), which our missions never rely on
    late = False
    dos_until = math.inf if st.known is None else st.t + duration
    for cmd in later_dos_run(st, later, st.t, dos_until):
        if cmd.command == MAV_CMD_DO_CHANGE_SPEED and sp.change(cmd):
            late = True
            st.problems.append(
                f"seq {cmd.seq}: DO_CHANGE_SPEED reaches leg {seq} in flight; "
                "SCurve::set_speed_max, not the commanded speed, decides that leg"
            )
    st.leg_specs.append(spec)
    start = tuple(st.pos)
    st.legs.append(
        LegRecord(
            seq=seq,
            t_start_s=st.t,
            duration_s=duration,
            length_m=float(np.linalg.norm(target - st.pos)),
            speed_xy_ms=spec.speed_xy_ms,
            speed_up_ms=spec.speed_up_ms,
            speed_dn_ms=spec.speed_dn_ms,
            track_speed_ms=tracks.track_speed_ms(spec),
            fast=fast,
            late_speed_change=late,
        )
    )
    global_index = index + (st.known[1] if st.known is not None else 0)
    st.pieces.append(Piece("leg", st.t, st.t + duration, start, tuple(target), track=global_index))
    st.t += duration
    st.pos = np.array(target, dtype=np.float64)
