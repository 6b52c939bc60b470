"""The show's moves as stock ArduCopter flies them, so that the plan is the flight.

Every move starts from a stop at an absolute NAV_DELAY (a whole second of UTC). A move is a
chain of waypoint legs flown rest to rest (a straight transition is one leg; an APF path
is its simplified waypoints with a short relative NAV_DELAY between legs, so no leg is a
fast waypoint whose next leg ArduCopter would pre-build with the speeds of the previous).
Each leg is an ArduCopter S-curve (``autopilot.scurve``) with the speeds the mission
commands for it, set by DO_CHANGE_SPEED while the drone stands still, so they are in force
when ArduCopter builds the leg (``autopilot.auto``). The takeoff is ArduCopter's auto
takeoff (spool-up, liftoff, shaped climb) and the landing its descent (``autopilot.vertical``).

Per drone, one track speed for the whole move is solved so that every drone of the move
arrives when the slowest does (at the show's speed limits); this keeps straight moves close
to the shared timing curve of the CAPT bound, and the separation is then checked on the
flown profiles, at the nominal autopilot and at every corner of the parameter spread.

Speeds are commanded per axis so that the axis meant to bind binds whatever the stored
(quantised) waypoints are: the main axis gets ``v x component`` (horizontal at least
WPNAV_WP_SPEED_MIN, below which ArduCopter ignores the command), the other axes twice
their need plus 0.5 m/s, which never binds.
"""

from __future__ import annotations

from .common import (
    DELAY_RESERVE_S,
    FLAT_FRACTION,
    NONBINDING_FACTOR,
    NONBINDING_PLUS_MS,
    PAUSE_DELAY_S,
    PAUSE_MS,
    PAUSE_S,
    SPREAD_DEVIATION_M,
    SPREAD_DEVIATION_TARGET_M,
    copter_params,
    corners,
    keyframe_times,
)
from .legs import (
    PARALLEL_MIN_DRONES,
    RETIME_FACTOR,
    RETIME_REFINE,
    RETIME_ROUNDS,
    MoveLegs,
    corner_durations,
    corner_positions,
    delay_wait_s,
    plan_legs,
    spread_deviation_m,
)
from .schedule import (
    ScheduledMove,
)
from .vertical import (
    VerticalMove,
    landing_move,
    takeoff_move,
)

__all__ = [
    "DELAY_RESERVE_S",
    "FLAT_FRACTION",
    "MoveLegs",
    "NONBINDING_FACTOR",
    "NONBINDING_PLUS_MS",
    "PARALLEL_MIN_DRONES",
    "PAUSE_DELAY_S",
    "PAUSE_MS",
    "PAUSE_S",
    "RETIME_FACTOR",
    "RETIME_REFINE",
    "RETIME_ROUNDS",
    "SPREAD_DEVIATION_M",
    "SPREAD_DEVIATION_TARGET_M",
    "ScheduledMove",
    "VerticalMove",
    "copter_params",
    "corner_durations",
    "corner_positions",
    "corners",
    "delay_wait_s",
    "keyframe_times",
    "landing_move",
    "plan_legs",
    "spread_deviation_m",
    "takeoff_move",
]
