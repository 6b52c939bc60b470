"""What every move shares: the NAV_DELAY constants, the autopilot's parameters from the
show, the spread's corners and the keyframe grid."""

from __future__ import annotations

import math

import numpy as np

from ..autopilot import clock
from ..autopilot.params import (
    LOOP_DT_S,
    CopterParams,
    Corner,
    spread_corners,
)
from ..config import Show

#: The relative NAV_DELAY between the legs of a multi-leg move (s): positive, so it is a
#: relative delay (a zero would wait for the next whole UTC second, AP_RTC::get_time_utc).
PAUSE_DELAY_S = 0.1
#: What ArduCopter waits for that NAV_DELAY (verify_nav_delay: the first tick after more).
PAUSE_MS = int(PAUSE_DELAY_S * 1000)
PAUSE_S = clock.nav_delay_end_s(0.0, PAUSE_MS, LOOP_DT_S)
#: Every absolute NAV_DELAY is reached at least this long before its second by the slowest
#: autopilot of the spread: a stated reserve for what the model does not see (position
#: lag behind the target, GPS time jitter). A NAV_DELAY reached late waits a day.
DELAY_RESERVE_S = 1.0
#: The main axis of a leg binds its speed; the others get this much more than they need.
NONBINDING_FACTOR, NONBINDING_PLUS_MS = 2.0, 0.5
#: A leg whose vertical fraction is under this is flat: only its horizontal speed binds
#: (the stored altitudes are whole centimetres: 1 cm over 10 m is 0.001).
FLAT_FRACTION = 0.01

#: The flight of every autopilot of the parameter spread stays this close to the plan (m):
#: a faster autopilot (WPNAV_JERK 20 against the default 1) leads a slower one by about
#: v x (its shorter speed-up) / 2, so a move is slowed until the spread fits (``plan_legs``).
SPREAD_DEVIATION_M = 1.0
#: What the retiming aims at, under that bound: the plan is held to a tenth less, for what
#: the model cannot see (a vehicle's lag behind its target differs from autopilot to autopilot).
SPREAD_DEVIATION_TARGET_M = 0.9


def keyframe_times(duration_s: float, sample_s: float) -> np.ndarray:
    """Local keyframe times 0..duration_s inclusive, evenly spaced at most ``sample_s`` apart."""
    if duration_s <= 0.0:
        return np.zeros(1)
    n = max(1, math.ceil(duration_s / sample_s - 1e-9))
    return np.linspace(0.0, duration_s, n + 1)


def copter_params(show: Show) -> CopterParams:
    """The parameters every drone of the show flies with (written to params.parm)."""
    lim, m = show.limits, show.mission
    return CopterParams(
        wpnav_speed_ms=lim.max_speed_h_ms,
        wpnav_speed_up_ms=lim.max_speed_v_ms,
        wpnav_speed_dn_ms=lim.max_speed_v_ms,
        wpnav_accel_mss=m.wp_accel_ms2,
        wpnav_accel_z_mss=m.wp_accel_z_ms2,
        land_speed_ms=m.land_speed_ms,
        wpnav_radius_m=m.acceptance_radius_m,
        auto_options=3,
        wp_yaw_behavior=0,
    )


def corners(show: Show) -> tuple[Corner, ...]:
    return spread_corners(copter_params(show))
