"""Waypoint legs as the mission model uses them: a 3-D track between two points, built by
``scurve`` with the speeds in force, and sampled in the show frame.

``AC_WPNav::set_wp_destination`` -> ``SCurve::calculate_track(origin, destination,
speed_xy, speed_up, speed_down, WPNAV_ACCEL, WPNAV_ACCEL_Z, snap, jerk)``; jerk and snap
from ``wpnav.calc_scurve_jerk_and_snap``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import scurve, wpnav
from .params import CopterParams, to_sheet


@dataclass(frozen=True)
class TrackSpec:
    """One leg's inputs to ``SCurve::calculate_track``, SI units, z up."""

    origin_m: tuple[float, float, float]
    destination_m: tuple[float, float, float]
    speed_xy_ms: float
    speed_up_ms: float
    speed_dn_ms: float
    accel_xy_mss: float
    accel_z_mss: float
    jerk_msss: float
    snap_mssss: float


def _arrays(specs: Sequence[TrackSpec]) -> scurve.SCurveLegs:
    rows = np.array(
        [
            (
                *s.origin_m,
                *s.destination_m,
                s.speed_xy_ms,
                s.speed_up_ms,
                s.speed_dn_ms,
                s.accel_xy_mss,
                s.accel_z_mss,
                s.jerk_msss,
                s.snap_mssss,
            )
            for s in specs
        ],
        dtype=np.float64,
    ).reshape(-1, 13)
    return scurve.build_tracks(rows[:, 0:3], rows[:, 3:6], *(rows[:, k] for k in range(6, 13)))


@dataclass(frozen=True)
class TrackSet:
    """Several legs' S-curves (``legs``) with their origins (M, 3) and unit directions."""

    legs: scurve.SCurveLegs | None
    origin_m: np.ndarray

    @classmethod
    def build(cls, specs: Sequence[TrackSpec]) -> TrackSet:
        if not specs:
            return cls(None, np.zeros((0, 3)))
        return cls(
            _arrays(specs), np.array([s.origin_m for s in specs], dtype=np.float64).reshape(-1, 3)
        )

    def durations_s(self) -> np.ndarray:
        """(M,) ``SCurve::time_end`` of every leg."""
        return self.legs.duration_s if self.legs is not None else np.zeros(0)

    def points(self, index: np.ndarray, tau_s: np.ndarray) -> np.ndarray:
        """(M, T, 3) points of legs ``index`` (M,) at their own times ``tau_s`` (M, T)."""
        legs = self.legs
        assert legs is not None
        sub = legs.take(np.asarray(index))
        s = sub.sample_pos(np.asarray(tau_s, dtype=np.float64))
        s = np.minimum(s, sub.length_m[:, None])
        return self.origin_m[index][:, None, :] + s[..., None] * sub.unit[:, None, :]


def duration_s(spec: TrackSpec) -> float:
    """``SCurve::time_end`` of the leg."""
    return float(_arrays([spec]).duration_s[0])


def track_speed_ms(spec: TrackSpec) -> float:
    """The leg's along-track speed limit: ``kinematic_limit`` of the three speeds (scalar
    form of ``scurve.kinematic_limit``, the same rule)."""
    dx, dy, dz = (b - a for a, b in zip(spec.origin_m, spec.destination_m, strict=True))
    norm = math.sqrt(dx * dx + dy * dy + dz * dz)
    if (
        norm * norm < scurve.FLT_EPS
        or min(spec.speed_xy_ms, spec.speed_up_ms, spec.speed_dn_ms) <= 0
    ):
        return 0.0
    xy, z = math.hypot(dx, dy) / norm, dz / norm
    vertical = spec.speed_up_ms if z >= scurve.FLT_EPS else spec.speed_dn_ms
    if abs(xy) < scurve.FLT_EPS:
        return vertical
    if abs(z) < scurve.FLT_EPS:
        return spec.speed_xy_ms
    if abs(z / xy) < vertical / spec.speed_xy_ms:
        return spec.speed_xy_ms / xy
    return abs(vertical / z)


def wpnav_params(params: CopterParams) -> wpnav.WPNavParams:
    """The waypoint-navigation parameters of ``params`` (``wpnav``'s own record)."""
    return _wpnav_params(params)


@lru_cache(maxsize=64)
def _wpnav_params(params: CopterParams) -> wpnav.WPNavParams:
    return wpnav.WPNavParams.from_ardupilot(to_sheet(params))


def jerk_and_snap(params: CopterParams) -> tuple[float, float]:
    """(jerk m/s³, snap m/s⁴) of every S-curve leg: ``AC_WPNav::calc_scurve_jerk_and_snap``
    (``wpnav.scurve_jerk_snap``)."""
    return wpnav.scurve_jerk_snap(wpnav_params(params))
