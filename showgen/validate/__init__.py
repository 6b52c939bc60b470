"""Safety checks on timed trajectories, independent of how they were made.

Trajectories are piecewise linear between keyframes (that is what the missions encode and
what the autopilot is asked to fly), so every check is exact on that model:

- separation in continuous time: for every keyframe interval, the exact closest approach of
  each pair of linear segments; candidate pairs come from a KD-tree (scipy cKDTree) on the
  interval's midpoints, searched within the reporting radius plus the largest displacement
  of the interval (no pair outside it can come closer), never all pairs;
- horizontal and vertical chord speed between keyframes, and 3-D acceleration as the second
  divided difference at each keyframe (the show starts and ends at rest);
- ceiling, minimum altitude and the geofence polygon (keyframes, plus the crossing of polygon
  edges between keyframes when the polygon is not convex).

Drones standing on or climbing straight out of their own launch/landing slot (z ≈ 0 at the
start of a takeoff segment or the end of a landing segment, horizontally in that slot's
column) are exempt from the minimum altitude, and a pair of such drones from the separation
check: they are at least the launch grid spacing apart and cannot close in.

Violations name 1-based drone ids (as in files and messages), the time and the value; one
violation per drone (or pair) and kind, at its worst. ``min_separation_at`` holds 0-based
drone indices, like every array.

The checks, one module each: ``envelope`` (speeds, acceleration, altitudes, geofence),
``separation`` (continuous-time closest approach), ``ground`` (the takeoff/landing
exemption); ``summary`` puts a result in words, ``spread`` judges the parameter spread.
"""

from __future__ import annotations

from ..config import Limits
from ..model import Trajectories, ValidationResult, Violation
from .envelope import check_envelope
from .separation import check_separation, separation_pairs
from .spread import DISPLAY_LATE_MAX_S, spread_failures
from .summary import describe, summary_text

__all__ = [
    "DISPLAY_LATE_MAX_S",
    "PARALLEL_MIN_VALUES",
    "describe",
    "separation_pairs",
    "spread_failures",
    "summary_text",
    "validate",
]

#: From this many drone-keyframes the separation scan is shared between forked workers
#: (read at every call: a test lowers it here to fork a small show).
PARALLEL_MIN_VALUES = 500_000


def validate(traj: Trajectories, limits: Limits, *, at_rest: bool = True) -> ValidationResult:
    """Check separation, speeds, acceleration, ceiling, minimum altitude and geofence.

    Parameters
    ----------
    traj : Trajectories
        ``t`` (n_keyframes,) float array, seconds, increasing; ``positions``
        (n_drones, n_keyframes, 3) float array, show-frame ENU metres, flown linearly between
        keyframes; ``segments`` name the takeoff, landing and hold intervals.
    limits : Limits
        Minimum separation (m), horizontal and vertical speed (m/s), acceleration (m/s²),
        ceiling (m) and the geofence (polygon in east/north metres, altitudes in metres).
    at_rest : bool
        The drones stand still before the first and after the last keyframe (true of a
        whole show, and of a single move between holds).

    Returns
    -------
    ValidationResult
        The closest approach (m) and where (drone indices i, j 0-based, t in s), the
        largest horizontal and vertical speed (m/s), acceleration (m/s²) and altitude (m),
        and the violations (1-based drone ids), separation first, closest pair first.
    """
    envelope = check_envelope(traj, limits, at_rest=at_rest)
    min_sep, at, breaches = check_separation(
        traj, limits.min_separation_m, parallel_min_values=PARALLEL_MIN_VALUES
    )
    violations = [*envelope.violations, *breaches]
    violations.sort(key=_severity)
    return ValidationResult(
        min_separation_m=min_sep,
        min_separation_at=at,
        max_speed_h_ms=envelope.max_speed_h_ms,
        max_speed_v_ms=envelope.max_speed_v_ms,
        max_accel_ms2=envelope.max_accel_ms2,
        max_altitude_m=envelope.max_altitude_m,
        violations=tuple(violations),
    )


_KIND_ORDER = {"separation": 0, "geofence": 1, "ceiling": 2, "altitude": 3, "time": 4}


def _severity(v: Violation) -> tuple[int, float]:
    """Separation first (closest pair first), then the rest by how far over the limit."""
    if v.kind == "separation":
        return (0, v.value)
    ratio = v.value / v.limit if v.limit else v.value
    if v.kind == "altitude":
        ratio = -v.value
    return (_KIND_ORDER.get(v.kind, 5), -ratio)
