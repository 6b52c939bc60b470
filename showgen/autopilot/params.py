"""The ArduCopter 4.5 parameters the flight model reads, with the firmware's own defaults.

Fields are SI (m, s, rad only where named); ``to_sheet`` and ``from_sheet`` convert to and
from ArduPilot's names and units (cm, cm/s, centidegrees, deg/s) for ``params.parm``.
Defaults are the ``AP_GROUPINFO`` / ``GSCALAR`` defaults of Copter 4.5.5:
AC_WPNav.cpp (WPNAV_*), AC_AttitudeControl.cpp (ATC_INPUT_TC 0.15 "medium", ATC_RATE_*_MAX
0 = unlimited, ATC_ACCEL_R/P_MAX 110000 cdeg/s²), AC_PosControl.h (PSC_JERK_Z 5 m/s³),
AP_MotorsMulticopter.h (MOT_SPOOL_TIME 0.5 s), ArduCopter/Parameters.cpp and config.h
(LAND_SPEED 50 cm/s, LAND_SPEED_HIGH 0, LAND_ALT_LOW 1000 cm, TKOFF_SLEW_TIME 2 s,
AUTO_OPTIONS 0, RTL_ALT 1500 cm, RTL_SPEED 0, RTL_LOIT_TIME 5000 ms, RTL_CONE_SLOPE 3,
RTL_CLIMB_MIN 0), AP_RTC.cpp (RTC_TYPES 1, RTC_TZ_MIN 0).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace

#: ArduCopter AUTO_OPTIONS bits (ArduCopter/mode.h, ModeAuto::Options): 1 AllowArming,
#: 2 AllowTakeOffWithoutRaisingThrottle. A show started by the ground station needs both.
AUTO_OPTIONS_SHOW = 1 | 2

#: AC_WPNav.h WPNAV_WP_SPEED_MIN: AC_WPNav::set_speed_xy ignores a speed below 20 cm/s.
WP_SPEED_MIN_MS = 0.20

#: ArduCopter's main loop (and so wp_nav and AP_Mission::update) runs at 400 Hz.
LOOP_DT_S = 0.0025


@dataclass(frozen=True)
class CopterParams:
    """What the model reads, SI units; ArduPilot name in each comment."""

    wpnav_speed_ms: float = 10.0  # WPNAV_SPEED 1000 cm/s
    wpnav_speed_up_ms: float = 2.5  # WPNAV_SPEED_UP 250 cm/s
    wpnav_speed_dn_ms: float = 1.5  # WPNAV_SPEED_DN 150 cm/s
    wpnav_accel_mss: float = 2.5  # WPNAV_ACCEL 250 cm/s²
    wpnav_accel_z_mss: float = 1.0  # WPNAV_ACCEL_Z 100 cm/s²
    wpnav_jerk_msss: float = 1.0  # WPNAV_JERK 1 m/s³
    wpnav_radius_m: float = 2.0  # WPNAV_RADIUS 200 cm
    wpnav_accel_c_mss: float = 0.0  # WPNAV_ACCEL_C 0 = 2 x WPNAV_ACCEL
    atc_input_tc_s: float = 0.15  # ATC_INPUT_TC
    atc_rate_r_max_degs: float = 0.0  # ATC_RATE_R_MAX, 0 = unlimited
    atc_rate_p_max_degs: float = 0.0  # ATC_RATE_P_MAX
    atc_rate_y_max_degs: float = 0.0  # ATC_RATE_Y_MAX
    atc_accel_r_max_degss: float = 1100.0  # ATC_ACCEL_R_MAX 110000 cdeg/s²
    atc_accel_p_max_degss: float = 1100.0  # ATC_ACCEL_P_MAX 110000 cdeg/s²
    psc_jerk_z_msss: float = 5.0  # PSC_JERK_Z
    psc_accz_filt_e_hz: float = 20.0  # PSC_ACCZ_FLTE (limits the z jerk, set_max_speed_accel_z)
    psc_posz_p: float = 1.0  # PSC_POSZ_P (the landing's sqrt controller gain)
    mot_spool_time_s: float = 0.5  # MOT_SPOOL_TIME
    land_speed_ms: float = 0.5  # LAND_SPEED 50 cm/s
    land_speed_high_ms: float = 0.0  # LAND_SPEED_HIGH 0 = WPNAV_SPEED_DN
    land_alt_low_m: float = 10.0  # LAND_ALT_LOW 1000 cm
    tkoff_slew_time_s: float = 2.0  # TKOFF_SLEW_TIME
    auto_options: int = 0  # AUTO_OPTIONS
    rtc_types: int = 1  # RTC_TYPES: 1 = GPS is the time source
    rtc_tz_min: int = 0  # RTC_TZ_MIN: NAV_DELAY reads UTC (get_time_utc), never local time
    wp_yaw_behavior: int = 2  # WP_YAW_BEHAVIOR
    rtl_alt_m: float = 15.0  # RTL_ALT 1500 cm
    rtl_speed_ms: float = 0.0  # RTL_SPEED 0 = WPNAV_SPEED
    rtl_loit_time_s: float = 5.0  # RTL_LOIT_TIME 5000 ms
    rtl_cone_slope: float = 3.0  # RTL_CONE_SLOPE
    rtl_climb_min_m: float = 0.0  # RTL_CLIMB_MIN

    def with_changes(self, **changes: float) -> CopterParams:
        return replace(self, **changes)


#: ArduPilot name, our field, the factor from our unit to ArduPilot's.
_SHEET: tuple[tuple[str, str, float], ...] = (
    ("WPNAV_SPEED", "wpnav_speed_ms", 100.0),
    ("WPNAV_SPEED_UP", "wpnav_speed_up_ms", 100.0),
    ("WPNAV_SPEED_DN", "wpnav_speed_dn_ms", 100.0),
    ("WPNAV_ACCEL", "wpnav_accel_mss", 100.0),
    ("WPNAV_ACCEL_Z", "wpnav_accel_z_mss", 100.0),
    ("WPNAV_JERK", "wpnav_jerk_msss", 1.0),
    ("WPNAV_RADIUS", "wpnav_radius_m", 100.0),
    ("WPNAV_ACCEL_C", "wpnav_accel_c_mss", 100.0),
    ("ATC_INPUT_TC", "atc_input_tc_s", 1.0),
    ("ATC_RATE_R_MAX", "atc_rate_r_max_degs", 1.0),
    ("ATC_RATE_P_MAX", "atc_rate_p_max_degs", 1.0),
    ("ATC_RATE_Y_MAX", "atc_rate_y_max_degs", 1.0),
    ("ATC_ACCEL_R_MAX", "atc_accel_r_max_degss", 100.0),
    ("ATC_ACCEL_P_MAX", "atc_accel_p_max_degss", 100.0),
    ("PSC_JERK_Z", "psc_jerk_z_msss", 1.0),
    ("PSC_ACCZ_FLTE", "psc_accz_filt_e_hz", 1.0),
    ("PSC_POSZ_P", "psc_posz_p", 1.0),
    ("MOT_SPOOL_TIME", "mot_spool_time_s", 1.0),
    ("LAND_SPEED", "land_speed_ms", 100.0),
    ("LAND_SPEED_HIGH", "land_speed_high_ms", 100.0),
    ("LAND_ALT_LOW", "land_alt_low_m", 100.0),
    ("TKOFF_SLEW_TIME", "tkoff_slew_time_s", 1.0),
    ("AUTO_OPTIONS", "auto_options", 1.0),
    ("RTC_TYPES", "rtc_types", 1.0),
    ("RTC_TZ_MIN", "rtc_tz_min", 1.0),
    ("WP_YAW_BEHAVIOR", "wp_yaw_behavior", 1.0),
    ("RTL_ALT", "rtl_alt_m", 100.0),
    ("RTL_SPEED", "rtl_speed_ms", 100.0),
    ("RTL_LOIT_TIME", "rtl_loit_time_s", 1000.0),
    ("RTL_CONE_SLOPE", "rtl_cone_slope", 1.0),
    ("RTL_CLIMB_MIN", "rtl_climb_min_m", 100.0),
)
_INT_FIELDS = {f.name for f in fields(CopterParams) if f.type in ("int", int)}


def to_sheet(params: CopterParams) -> dict[str, float]:
    """ArduPilot name -> value in ArduPilot's units, every parameter the model reads."""
    out: dict[str, float] = {}
    for name, attr, factor in _SHEET:
        value = getattr(params, attr) * factor
        out[name] = int(round(value)) if attr in _INT_FIELDS else round(value, 6)
    return out


def from_sheet(values: Mapping[str, float], base: CopterParams | None = None) -> CopterParams:
    """A CopterParams from ArduPilot names/units; names absent keep ``base`` (defaults)."""
    base = base or CopterParams()
    changes: dict[str, float] = {}
    for name, attr, factor in _SHEET:
        if name in values:
            value = float(values[name])
            if not math.isfinite(value):
                raise ValueError(f"parameter {name} = {value} is not a finite number")
            changes[attr] = int(round(value)) if attr in _INT_FIELDS else value / factor
    return replace(base, **changes)


def sheet_names() -> tuple[str, ...]:
    return tuple(name for name, _, _ in _SHEET)


@dataclass(frozen=True)
class Corner:
    """One autopilot of the parameter spread: its parameters and its liftoff delay (s)."""

    name: str
    params: CopterParams
    liftoff_s: float


#: The nominal autopilot detects liftoff this long after spool-up: the middle of the
#: spread, so the plan is never more than 0.75 s from a real drone's liftoff. (The
#: firmware's own figure depends on thrust: the throttle ramps at 1/TKOFF_SLEW_TIME per
#: second (takeoff.cpp, _AutoTakeoff::run) to about the hover throttle, MOT_THST_HOVER 0.35
#: by default, about 0.7 s.)
NOMINAL_LIFTOFF_S = 0.75

#: The spread every show must hold for (issue 13): liftoff detected 0-1.5 s after spool-up,
#: WPNAV_JERK 1-20 m/s³, ATC_INPUT_TC 0.15-0.25 s.
SPREAD_LIFTOFF_S = (0.0, 1.5)
SPREAD_JERK_MSSS = (1.0, 20.0)
SPREAD_INPUT_TC_S = (0.15, 0.25)


def spread_corners(params: CopterParams) -> tuple[Corner, ...]:
    """The nominal autopilot first, then the eight corners of the spread around ``params``."""
    out = [Corner("nominal", params, NOMINAL_LIFTOFF_S)]
    for liftoff in SPREAD_LIFTOFF_S:
        for jerk in SPREAD_JERK_MSSS:
            for tc in SPREAD_INPUT_TC_S:
                out.append(
                    Corner(
                        f"liftoff {liftoff:g} s, WPNAV_JERK {jerk:g}, ATC_INPUT_TC {tc:g}",
                        replace(params, wpnav_jerk_msss=jerk, atc_input_tc_s=tc),
                        liftoff,
                    )
                )
    return tuple(out)
