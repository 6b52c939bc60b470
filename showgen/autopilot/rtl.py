"""NAV_RETURN_TO_LAUNCH as ``ModeRTL`` flies it, and the landing (``ModeAuto::land_start``,
``Mode::land_run_vertical_control``)."""

from __future__ import annotations

import numpy as np

from . import tracks, vertical, wpnav
from .flight_state import (
    LAND_DETECT_S,
    FlightState,
    Piece,
    ground_z,
)
from .params import LOOP_DT_S
from .waypoints import (
    fly_leg,
)

#: ModeRTL: RTL_ALT_MIN 200 cm, RTL_MIN_CONE_SLOPE 0.5.
RTL_ALT_MIN_M = 2.0
RTL_MIN_CONE_SLOPE = 0.5


def fly_rtl(st: FlightState, seq: int) -> None:
    """NAV_RETURN_TO_LAUNCH as ``ModeRTL`` flies it: ``compute_return_target`` (at least
    RTL_ALT, never under RTL_ALT_MIN or the current altitude plus RTL_CLIMB_MIN, capped by
    the cone RTL_CONE_SLOPE x the return distance), the climb above the stopping point with
    the return leg blended in (``climb_start``: set_wp_destination + _next, speeds of
    ``wp_and_spline_init(RTL_SPEED)``), RTL_LOIT_TIME over home, then the landing descent
    (RTL_ALT_FINAL 0)."""
    p = st.params
    home = st.home
    dist = float(np.hypot(*(home[:2] - st.pos[:2])))
    z_home = float(home[2])
    curr = float(st.pos[2]) - z_home
    min_alt = max(RTL_ALT_MIN_M, curr + max(0.0, p.rtl_climb_min_m))
    target = max(p.rtl_alt_m, min_alt)
    if p.rtl_cone_slope >= RTL_MIN_CONE_SLOPE:
        target = min(target, max(dist * p.rtl_cone_slope, min_alt))
    sp = st.speeds
    sp.wp_and_spline_init(p, p.rtl_speed_ms)
    st.wp_active = True
    climb = np.array([st.pos[0], st.pos[1], z_home + target])
    ret = np.array([home[0], home[1], z_home + target])
    points = [np.array(st.pos)]
    for q in (climb, ret):
        if np.linalg.norm(q - points[-1]) > 1e-6:
            points.append(q)
    if len(points) == 3:
        run = wpnav.fly_legs(
            np.array(points),
            tracks.wpnav_params(p),
            leg_speeds_ms=np.array([(sp.xy, sp.up, sp.dn)] * 2),
            dt_s=LOOP_DT_S,
        )
        st.pieces.append(
            Piece(
                "run",
                st.t,
                st.t + float(run.t_s[-1]),
                tuple(points[0]),
                tuple(points[-1]),
                run_t_s=run.t_s,
                run_m=run.pos_m,
            )
        )
        st.t += float(run.t_s[-1])
        st.pos = points[-1].copy()
    elif len(points) == 2:
        jerk, snap = tracks.jerk_and_snap(p)
        fly_leg(st, seq, points[1], jerk, snap, [], False)
    st.hold_until(st.t + p.rtl_loit_time_s)
    land(st)


def land(st: FlightState) -> None:
    """``land_start`` and the descent to the ground (``vertical.land_descent``), then the
    land detector's trigger time; the vehicle is landed."""
    height = st.pos[2] - ground_z(st)
    if height > 0.0:
        prof = vertical.land_descent(height, st.params)
        start = tuple(st.pos)
        st.pos = st.pos + np.array([0.0, 0.0, prof.dz_m[-1]])
        st.pieces.append(
            Piece("descent", st.t, st.t + prof.duration_s, start, tuple(st.pos), profile=prof)
        )
        st.t += prof.duration_s
    st.hold_until(st.t + LAND_DETECT_S)
    st.landed = True
    st.wp_active = False
