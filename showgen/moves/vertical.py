"""The takeoff (ArduCopter's auto takeoff: spool-up, liftoff, shaped climb) and the
landing (RTL's descent) of every drone, nominal autopilot and over the spread."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..autopilot import vertical
from ..autopilot.params import (
    NOMINAL_LIFTOFF_S,
    SPREAD_LIFTOFF_S,
    CopterParams,
)
from ..config import Show
from ..errors import ShowgenError
from .common import (
    SPREAD_DEVIATION_TARGET_M,
    copter_params,
)


@dataclass(frozen=True)
class VerticalMove:
    """The takeoff (climb) or the landing (descent) of every drone, nominal autopilot.

    ``start_m`` (N, 3) where each drone starts; ``dz_m`` (N,) signed height change;
    ``delay_s`` the wait before the vertical motion starts (spool-up and liftoff for a
    takeoff, 0 for a landing); ``profiles`` per distinct height; ``duration_s`` nominal;
    ``worst_duration_s`` over the spread (liftoff delay); ``climb_speed_ms`` the takeoff's
    climb limit (a DO_CHANGE_SPEED before NAV_TAKEOFF).
    """

    kind: str
    start_m: np.ndarray
    dz_m: np.ndarray
    delay_s: float
    profile_index: np.ndarray
    profiles: tuple[vertical.VerticalProfile, ...]
    duration_s: float
    worst_duration_s: float
    climb_speed_ms: float

    def positions(self, t_local_s: np.ndarray) -> np.ndarray:
        t = np.asarray(t_local_s, dtype=np.float64) - self.delay_s
        out = np.broadcast_to(self.start_m[:, None, :], (len(self.start_m), len(t), 3)).copy()
        for k, prof in enumerate(self.profiles):
            rows = self.profile_index == k
            out[rows, :, 2] += np.where(
                t[None, :] > 0.0, prof.at(np.clip(t, 0.0, None))[None, :], 0.0
            )
        return out


def _vertical(
    kind: str, start: np.ndarray, dz: np.ndarray, params: CopterParams, climb_ms: float
) -> VerticalMove:
    heights = np.round(np.abs(dz), 4)
    distinct, index = np.unique(heights, return_inverse=True)
    profiles = []
    for hgt in distinct:
        if hgt <= 0:
            profiles.append(vertical.VerticalProfile(np.array([0.0]), np.array([0.0]), 0.0))
        elif kind == "takeoff":
            profiles.append(vertical.takeoff_climb(float(hgt), climb_ms, params))
        else:
            profiles.append(vertical.land_descent(float(hgt), params))
    longest = max((p.duration_s for p in profiles), default=0.0)
    if kind == "takeoff":
        spool = params.mot_spool_time_s
        delay = spool + NOMINAL_LIFTOFF_S
        worst = spool + max(SPREAD_LIFTOFF_S) + longest
    else:
        # RTL over the own launch slot: the cone caps the return altitude at the current one
        # (ModeRTL::compute_return_target), then RTL_LOIT_TIME before the descent
        delay = params.rtl_loit_time_s if climb_ms < 0 else 0.0
        worst = delay + longest
    return VerticalMove(
        kind=kind,
        start_m=np.asarray(start, dtype=np.float64),
        dz_m=np.asarray(dz, dtype=np.float64),
        delay_s=delay,
        profile_index=index.reshape(-1),
        profiles=tuple(profiles),
        duration_s=delay + longest,
        worst_duration_s=worst,
        climb_speed_ms=climb_ms,
    )


def takeoff_move(launch_m: np.ndarray, lifted_m: np.ndarray, show: Show) -> VerticalMove:
    """NAV_TAKEOFF from the launch slots to the takeoff layers (``_AutoTakeoff::run``)."""
    params = copter_params(show)
    dz = lifted_m[:, 2] - launch_m[:, 2]
    if np.any(dz < 1.0):
        raise ShowgenError(
            "a takeoff layer is less than 1 m above the ground; ArduCopter's takeoff climbs "
            "at least 1 m (ModeAuto::takeoff_start): raise launch.takeoff_altitude_m"
        )
    # liftoff is detected anywhere in the spread: climbing at most this fast keeps every
    # drone within SPREAD_DEVIATION_M of the plan while it climbs
    early_late = max(abs(s - NOMINAL_LIFTOFF_S) for s in SPREAD_LIFTOFF_S)
    climb = min(
        show.limits.max_speed_v_ms, params.wpnav_speed_up_ms, SPREAD_DEVIATION_TARGET_M / early_late
    )
    return _vertical("takeoff", launch_m, dz, params, float(np.float32(climb)))


def landing_move(approach_m: np.ndarray, landing_m: np.ndarray, show: Show) -> VerticalMove:
    """NAV_LAND straight down from the approach points (``land_run_vertical_control``), or
    with ``mission.end: rtl`` ModeRTL's loiter over home and the same descent."""
    params = copter_params(show)
    dz = landing_m[:, 2] - approach_m[:, 2]
    rtl = -1.0 if show.mission.end == "rtl" else 0.0  # _vertical's flag for the RTL loiter
    return _vertical("landing", approach_m, dz, params, rtl)
