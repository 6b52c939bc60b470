"""One straight leg as ArduCopter 4.5 builds and flies it: ``libraries/AP_Math/SCurve.cpp``.

A leg is 23 time segments (``SCurve::add_segments``): 0 the initial state, 1-7 the
acceleration S-curve, 8-14 a speed-change S-curve (empty unless ``set_speed_max`` fills it),
15 cruise, 16-22 the deceleration S-curve. Jerk is a raised cosine rising over ``tj`` (snap
limited), held, and falling over ``tj``; each segment stores its end time, acceleration,
velocity and position, and its type and reference jerk. Segment durations come from
``SCurve::calculate_path`` for half the leg, so a leg too short to reach its speed (or its
acceleration, or even its full jerk) is shortened there, exactly as ArduPilot does.

Written from reading ArduPilot (GPLv3) at Copter-4.5.5; no code is copied. Units are SI
(m, s) — SCurve itself is unit-agnostic (ArduPilot feeds it cm) — and ArduPilot's float
tolerances (``FLT_EPSILON`` in ``is_positive``/``is_zero``/``is_equal``) are applied as-is to
our values (in m they are 100x tighter than in ArduPilot's cm; no practical difference).
ArduPilot's ``MIN``/``MAX`` are ``a < b ? a : b`` / ``a > b ? a : b``; ``_ap_min``/``_ap_max``
keep their NaN behaviour, which ArduPilot's validity checks rely on.

Differences from 4.6 (checked at ``36b0bfb708``): ``calculate_path``, ``add_segments`` and
``set_speed_max`` are unchanged (4.6 still has the ``powf(x, 1/3)`` integer-exponent quirk
noted in :meth:`SCurve.set_speed_max`); only ``advance_target_along_track`` differs (see
``wpnav``). ArduPilot master fixes the exponent to ``1.0f/3.0f``.
"""

from __future__ import annotations

from .leg import SCurve
from .legs import (
    LegSample,
    SCurveLegs,
    build_legs,
    build_tracks,
    leg_duration,
    track_durations,
    track_limits,
)
from .path import (
    CONSTANT_JERK,
    FLT_EPS,
    N_SEG,
    NEGATIVE_JERK,
    POSITIVE_JERK,
    SEG_ACCEL_END,
    SEG_ACCEL_MAX,
    SEG_CONST,
    SEG_DECEL_END,
    SEG_INIT,
    SEG_SPEED_CHANGE_END,
    PathTimes,
    calculate_path,
    kinematic_limit,
)

__all__ = [
    "FLT_EPS",
    "N_SEG",
    "SEG_INIT",
    "SEG_ACCEL_MAX",
    "SEG_ACCEL_END",
    "SEG_SPEED_CHANGE_END",
    "SEG_CONST",
    "SEG_DECEL_END",
    "CONSTANT_JERK",
    "POSITIVE_JERK",
    "NEGATIVE_JERK",
    "kinematic_limit",
    "PathTimes",
    "calculate_path",
    "LegSample",
    "SCurveLegs",
    "build_legs",
    "track_limits",
    "build_tracks",
    "leg_duration",
    "track_durations",
    "SCurve",
]
