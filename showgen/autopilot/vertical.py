"""Vertical flight outside waypoint legs: the auto takeoff climb and the landing descent.

Both are ArduCopter's jerk-limited kinematic shaping of the vertical position target,
stepped at the 400 Hz loop rate as the firmware steps it:
- ``libraries/AP_Math/control.cpp``: ``sqrt_controller``, ``shape_accel``,
  ``shape_vel_accel``, ``shape_pos_vel_accel``, ``update_pos_vel_accel``;
- ``AC_PosControl::input_pos_vel_accel_z`` (takeoff) and ``input_vel_accel_z`` via
  ``land_at_climb_rate_cm`` (landing), with the vertical jerk of
  ``AC_PosControl::set_max_speed_accel_z`` (PSC_JERK_Z, bounded by the accel filter);
- ``ArduCopter/takeoff.cpp`` ``_AutoTakeoff::run``: spool to THROTTLE_UNLIMITED
  (MOT_SPOOL_TIME), liftoff detection (a spread, not a formula: it depends on the real
  thrust), then the shaped climb, complete when the target is within the stopping distance
  of 10 % climb rate and the climb rate is under 10 % of the maximum;
- ``ArduCopter/mode.cpp`` ``Mode::land_run_vertical_control``: the descent rate is a sqrt
  controller on the height above LAND_ALT_LOW (at least 1 m), bounded by LAND_SPEED_HIGH
  (or WPNAV_SPEED_DN) above and LAND_SPEED below.
Perfect tracking is assumed: the vehicle is where its position target is.
Our code, written from reading those functions (GPLv3: nothing copied).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .params import LOOP_DT_S, CopterParams

GRAVITY_MSS = 9.80665
#: AC_PosControl::input_*_z bound the descent acceleration at 750 cm/s².
ACCEL_Z_DOWN_CAP_MSS = 7.5


def sqrt_controller(error: float, p: float, second_ord_lim: float, dt: float) -> float:
    """control.cpp ``sqrt_controller``: linear near zero, square root beyond, never overshooting
    the error within one step."""
    if second_ord_lim <= 0.0:
        rate = error * p
    elif p == 0.0:
        rate = math.copysign(math.sqrt(2.0 * second_ord_lim * abs(error)), error) if error else 0.0
    else:
        linear = second_ord_lim / (p * p)
        if error > linear:
            rate = math.sqrt(2.0 * second_ord_lim * (error - linear / 2.0))
        elif error < -linear:
            rate = -math.sqrt(2.0 * second_ord_lim * (-error - linear / 2.0))
        else:
            rate = error * p
    if dt > 0.0:
        bound = abs(error) / dt
        rate = min(max(rate, -bound), bound)
    return rate


def shape_vel_accel(
    vel_input: float,
    accel_input: float,
    vel: float,
    accel: float,
    accel_min: float,
    accel_max: float,
    jerk_max: float,
    dt: float,
    limit_total: bool,
) -> float:
    """control.cpp ``shape_vel_accel`` (1-D): the new acceleration target toward ``vel_input``."""
    vel_error = vel_input - vel
    kpa = jerk_max / accel_max if vel_error > 0.0 else jerk_max / -accel_min
    target = sqrt_controller(vel_error, kpa, jerk_max, dt)
    target = min(max(target, accel_min), accel_max) + accel_input
    if limit_total:
        target = min(max(target, accel_min), accel_max)
    # shape_accel: the acceleration moves toward its target at most jerk_max * dt
    step = jerk_max * dt
    return accel + min(max(target - accel, -step), step)


def shape_pos_vel_accel(
    pos_input: float,
    vel_input: float,
    accel_input: float,
    pos: float,
    vel: float,
    accel: float,
    vel_min: float,
    vel_max: float,
    accel_min: float,
    accel_max: float,
    jerk_max: float,
    dt: float,
    limit_total: bool,
) -> float:
    """control.cpp ``shape_pos_vel_accel`` (1-D): a sqrt-controlled velocity toward the
    position, then ``shape_vel_accel`` toward that velocity."""
    pos_error = pos_input - pos
    if pos_error > 0.0:
        accel_tc_max, kpv = -0.5 * accel_min, 0.5 * jerk_max / -accel_min
    else:
        accel_tc_max, kpv = 0.5 * accel_max, 0.5 * jerk_max / accel_max
    vel_target = sqrt_controller(pos_error, kpv, accel_tc_max, dt)
    if vel_min < 0.0 or vel_max > 0.0:
        vel_target = min(max(vel_target, vel_min), vel_max)
    vel_target += vel_input
    if limit_total:
        vel_target = min(max(vel_target, vel_min), vel_max)
    return shape_vel_accel(
        vel_target, accel_input, vel, accel, accel_min, accel_max, jerk_max, dt, limit_total
    )


def jerk_z_msss(params: CopterParams, accel_z_mss: float) -> float:
    """``AC_PosControl::set_max_speed_accel_z``: PSC_JERK_Z, bounded so the vertical
    acceleration controller's error filter (PSC_ACCZ_FLTE) can follow it.

    Parameters
    ----------
    params : CopterParams
        The autopilot's parameters (PSC_JERK_Z in m/s³, PSC_ACCZ_FLTE in Hz).
    accel_z_mss : float
        The vertical acceleration limit in force, m/s² (WPNAV_ACCEL_Z).

    Returns
    -------
    float
        The vertical jerk limit, m/s³.
    """
    jerk = params.psc_jerk_z_msss
    if params.psc_accz_filt_e_hz > 0.0:
        jerk = min(
            jerk, min(GRAVITY_MSS, accel_z_mss) * 2.0 * math.pi * params.psc_accz_filt_e_hz / 5.0
        )
    return jerk


@dataclass(frozen=True)
class VerticalProfile:
    """Height above the start (m) at the loop ticks ``t_s`` (s from the start of the climb or
    descent); ``duration_s`` is when the firmware counts it complete."""

    t_s: np.ndarray
    dz_m: np.ndarray
    duration_s: float

    def at(self, t_s: np.ndarray) -> np.ndarray:
        """Height change at local times (clipped to the profile's ends)."""
        return np.interp(t_s, self.t_s, self.dz_m)


def takeoff_climb(climb_m: float, speed_up_ms: float, params: CopterParams) -> VerticalProfile:
    """The climb of ``_AutoTakeoff::run`` after liftoff, from rest to ``climb_m`` above the
    ground, stepped at the 400 Hz loop rate (memoised on its inputs).

    Parameters
    ----------
    climb_m : float
        The climb, metres above where the drone lifted off (> 0).
    speed_up_ms : float
        The position controller's climb limit, m/s: WPNAV_SPEED_UP, or a DO_CHANGE_SPEED
        climb speed in force.
    params : CopterParams
        WPNAV_ACCEL_Z (m/s²), WPNAV_SPEED_DN (m/s) and the vertical jerk (``jerk_z_msss``).

    Returns
    -------
    VerticalProfile
        ``t_s`` (n_ticks,) s from liftoff, ``dz_m`` (n_ticks,) m above the start, rising to
        about ``climb_m``; ``duration_s`` when the firmware counts the takeoff complete.
    """
    a_max = params.wpnav_accel_z_mss
    return _takeoff_climb(
        round(climb_m, 4),
        round(speed_up_ms, 6),
        a_max,
        jerk_z_msss(params, a_max),
        params.wpnav_speed_dn_ms,
    )


@lru_cache(maxsize=1024)
def _takeoff_climb(
    climb_m: float, speed_up_ms: float, a_max: float, jerk: float, speed_dn_ms: float
) -> VerticalProfile:
    dt = LOOP_DT_S
    a_min = -min(a_max, ACCEL_Z_DOWN_CAP_MSS)
    v_dn = -speed_dn_ms
    stop = 0.5 * (0.1 * speed_up_ms) ** 2 / a_max
    p = v = a = 0.0
    ts, zs = [0.0], [0.0]
    for tick in range(1, 200_000):
        p += v * dt + 0.5 * a * dt * dt  # update_pos_vel_accel
        v += a * dt
        a = shape_pos_vel_accel(
            climb_m, 0.0, 0.0, p, v, a, v_dn, speed_up_ms, a_min, a_max, jerk, dt, True
        )
        ts.append(tick * dt)
        zs.append(p)
        if p >= climb_m - stop and v < 0.1 * speed_up_ms:
            break
    return VerticalProfile(np.array(ts), np.array(zs), ts[-1])


def land_descent(height_m: float, params: CopterParams) -> VerticalProfile:
    """``Mode::land_run_vertical_control`` from rest at ``height_m`` above the ground to
    touchdown, stepped at the 400 Hz loop rate (memoised on its inputs).

    Parameters
    ----------
    height_m : float
        Height above the ground where the descent starts, metres (> 0).
    params : CopterParams
        LAND_SPEED, LAND_SPEED_HIGH (0: WPNAV_SPEED_DN) in m/s, LAND_ALT_LOW (m, at least
        1), PSC_POSZ_P, WPNAV_ACCEL_Z (m/s²) and the vertical jerk (``jerk_z_msss``).

    Returns
    -------
    VerticalProfile
        ``t_s`` (n_ticks,) s from the start of the descent, ``dz_m`` (n_ticks,) m, negative
        (down), ending at ``-height_m`` on touchdown; ``duration_s`` the touchdown's time
        (the land detector's delay is the caller's).
    """
    a_max = params.wpnav_accel_z_mss
    high = params.land_speed_high_ms if params.land_speed_high_ms > 0 else params.wpnav_speed_dn_ms
    return _land_descent(
        round(height_m, 4),
        a_max,
        jerk_z_msss(params, a_max),
        abs(params.land_speed_ms),
        high,
        max(params.land_alt_low_m, 1.0),
        params.psc_posz_p,
    )


@lru_cache(maxsize=1024)
def _land_descent(
    height_m: float, a_max: float, jerk: float, land: float, high: float, alt_low: float, kp: float
) -> VerticalProfile:
    dt = LOOP_DT_S
    a_min = -min(a_max, ACCEL_Z_DOWN_CAP_MSS)
    v_floor = min(-high, -land)
    z, v, a = height_m, 0.0, 0.0
    ts, zs = [0.0], [0.0]
    for tick in range(1, 2_000_000):
        climb = sqrt_controller(alt_low - z, kp, a_max, dt)
        climb = min(max(climb, v_floor), -land)
        z += v * dt + 0.5 * a * dt * dt
        v += a * dt
        a = shape_vel_accel(climb, 0.0, v, a, a_min, a_max, jerk, dt, True)
        ts.append(tick * dt)
        if z <= 0.0:
            zs.append(-height_m)
            break
        zs.append(z - height_m)
    return VerticalProfile(np.array(ts), np.array(zs), ts[-1])
