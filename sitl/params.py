"""A fake ArduCopter's parameter table and its side of the MAVLink parameter protocol.

Defaults are ArduCopter 4.5's ``AP_GROUPINFO`` / ``GSCALAR`` defaults, read from
AC_WPNav.cpp (WPNAV_*), AC_AttitudeControl.cpp (ATC_*, Copter's INPUT_TC 0.15),
AP_MotorsMulticopter.cpp (MOT_*), ArduCopter/Parameters.cpp and config.h (LAND_*, RTL_ALT,
WP_YAW_BEHAVIOR, AUTO_OPTIONS, FRAME_*), AP_RTC.cpp (RTC_*), AC_Fence.cpp (FENCE_*),
AP_Arming.cpp (ARMING_CHECK) and AP_BattMonitor_Params.cpp (BATT_*), plus what ground
software reads when it connects (SYSID_*, FLTMODE*, SERIAL0_*, GPS_TYPE, EK3_ENABLE...).

The protocol follows GCS_MAVLink/GCS_Param.cpp:
- PARAM_REQUEST_LIST: every parameter as PARAM_VALUE with ``param_index`` / ``param_count``;
- PARAM_REQUEST_READ: by index, or by name when ``param_index`` is -1;
- PARAM_SET (``handle_param_set``): an unknown name, NaN or infinity is ignored (no
  answer); a read-only one gets "Param write denied (NAME)" and its unchanged value; else
  the value is stored (``AP_Param::set_float``: integers get +-0.01 then truncate, clamped to
  the type's range) and PARAM_VALUE goes to every link with ``param_index`` -1 (65535).
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Iterator, Mapping
from typing import Any, Protocol

import numpy as np

from .mavlink import mavlink

INT8 = mavlink.MAV_PARAM_TYPE_INT8
INT16 = mavlink.MAV_PARAM_TYPE_INT16
INT32 = mavlink.MAV_PARAM_TYPE_INT32
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
_RANGE = {INT8: (-128, 127), INT16: (-32768, 32767), INT32: (-(2**31), 2**31 - 1)}
_PARAM_BATCH = 25  # PARAM_VALUEs per loop turn while streaming the table

# name: (default, MAV_PARAM_TYPE)
DEFAULTS: dict[str, tuple[float, int]] = {
    # AC_WPNav.cpp
    "WPNAV_SPEED": (1000.0, REAL32),
    "WPNAV_RADIUS": (200.0, REAL32),
    "WPNAV_SPEED_UP": (250.0, REAL32),
    "WPNAV_SPEED_DN": (150.0, REAL32),
    "WPNAV_ACCEL": (250.0, REAL32),
    "WPNAV_ACCEL_Z": (100.0, REAL32),
    "WPNAV_RFND_USE": (1, INT8),
    "WPNAV_JERK": (1.0, REAL32),
    "WPNAV_TER_MARGIN": (10.0, REAL32),
    "WPNAV_ACCEL_C": (0.0, REAL32),
    # AC_PosControl.cpp (Copter: POSCONTROL_POS_Z_P 1, POSCONTROL_JERK_Z 5 m/s^3,
    # _pid_accel_z's filt_E_hz POSCONTROL_ACC_Z_FILT_HZ 20)
    "PSC_POSZ_P": (1.0, REAL32),
    "PSC_JERK_Z": (5.0, REAL32),
    "PSC_JERK_XY": (5.0, REAL32),
    "PSC_ACCZ_FLTE": (20.0, REAL32),
    # AC_AttitudeControl.cpp (Copter)
    "ATC_SLEW_YAW": (6000.0, REAL32),
    "ATC_ACCEL_Y_MAX": (27000.0, REAL32),
    "ATC_RATE_FF_ENAB": (1, INT8),
    "ATC_ACCEL_R_MAX": (110000.0, REAL32),
    "ATC_ACCEL_P_MAX": (110000.0, REAL32),
    "ATC_ANGLE_BOOST": (1, INT8),
    "ATC_ANG_LIM_TC": (1.0, REAL32),
    "ATC_RATE_R_MAX": (0.0, REAL32),
    "ATC_RATE_P_MAX": (0.0, REAL32),
    "ATC_RATE_Y_MAX": (0.0, REAL32),
    "ATC_INPUT_TC": (0.15, REAL32),
    # AP_MotorsMulticopter.cpp
    "MOT_SPOOL_TIME": (0.5, REAL32),
    "MOT_SPOOL_TIM_DN": (0.0, REAL32),
    "MOT_SPIN_ARM": (0.1, REAL32),
    "MOT_SPIN_MIN": (0.15, REAL32),
    "MOT_SPIN_MAX": (0.95, REAL32),
    "MOT_THST_HOVER": (0.35, REAL32),
    "MOT_PWM_MIN": (1000, INT16),
    "MOT_PWM_MAX": (2000, INT16),
    "MOT_SAFE_TIME": (1.0, REAL32),
    # ArduCopter/Parameters.cpp, config.h
    "SYSID_THISMAV": (1, INT16),
    "SYSID_MYGCS": (255, INT16),
    "FRAME_CLASS": (1, INT8),  # quad (the SITL default; the firmware's own default is 0)
    "FRAME_TYPE": (1, INT8),  # X
    "PILOT_TKOFF_ALT": (0.0, REAL32),
    "TKOFF_SLEW_TIME": (2.0, REAL32),  # ParametersG2 takeoff_throttle_slew_time
    "PILOT_SPEED_UP": (250, INT16),
    "PILOT_SPEED_DN": (0, INT16),
    "RTL_ALT": (1500, INT16),
    "RTL_ALT_FINAL": (0, INT16),
    "RTL_LOIT_TIME": (5000, INT32),
    "RTL_SPEED": (0, INT16),  # Parameters.cpp rtl_speed_cms, 0 = WPNAV_SPEED
    "RTL_CONE_SLOPE": (3.0, REAL32),  # config.h RTL_CONE_SLOPE_DEFAULT
    "RTL_CLIMB_MIN": (0, INT16),  # config.h RTL_CLIMB_MIN_DEFAULT
    "WP_YAW_BEHAVIOR": (2, INT8),
    "LAND_SPEED": (50, INT16),
    "LAND_SPEED_HIGH": (0, INT16),
    "LAND_ALT_LOW": (1000, INT16),
    "AUTO_OPTIONS": (0, INT32),
    "FS_THR_ENABLE": (1, INT8),
    "FS_GCS_ENABLE": (0, INT8),
    "FLTMODE_CH": (5, INT8),
    "FLTMODE1": (0, INT8),
    "FLTMODE2": (0, INT8),
    "FLTMODE3": (0, INT8),
    "FLTMODE4": (0, INT8),
    "FLTMODE5": (0, INT8),
    "FLTMODE6": (0, INT8),
    "DISARM_DELAY": (10, INT8),
    # AP_RTC.cpp
    "RTC_TYPES": (1, INT8),
    "RTC_TZ_MIN": (0, INT16),
    # AP_Mission.cpp (MIS_TOTAL is read-only: the mission's item count)
    "MIS_TOTAL": (0, INT16),
    "MIS_RESTART": (0, INT8),
    "MIS_OPTIONS": (0, INT16),
    # AC_Fence.cpp (Copter)
    "FENCE_ENABLE": (0, INT8),
    "FENCE_TYPE": (7, INT8),
    "FENCE_ACTION": (1, INT8),
    "FENCE_ALT_MAX": (100.0, REAL32),
    "FENCE_RADIUS": (300.0, REAL32),
    "FENCE_MARGIN": (2.0, REAL32),
    # AP_Arming.cpp
    "ARMING_CHECK": (1, INT32),
    "ARMING_REQUIRE": (1, INT8),
    # AP_BattMonitor_Params.cpp (a monitor fitted: analog voltage and current)
    "BATT_MONITOR": (4, INT8),
    "BATT_CAPACITY": (5000, INT32),
    "BATT_LOW_VOLT": (10.5, REAL32),
    "BATT_CRT_VOLT": (0.0, REAL32),
    "BATT_LOW_MAH": (0, INT32),
    "BATT_CRT_MAH": (0, INT32),
    "BATT_FS_LOW_ACT": (0, INT8),
    "BATT_FS_CRT_ACT": (0, INT8),
    "BATT_ARM_VOLT": (0.0, REAL32),
    # what ground software reads at connect
    "SERIAL0_PROTOCOL": (2, INT8),
    "SERIAL0_BAUD": (115, INT32),
    "GPS_TYPE": (1, INT8),
    "AHRS_EKF_TYPE": (3, INT8),
    "EK3_ENABLE": (1, INT8),
    "EK2_ENABLE": (0, INT8),
    "BRD_SAFETY_DEFLT": (0, INT8),
    "INS_GYRO_FILTER": (20, INT16),
    "COMPASS_USE": (1, INT8),
    "LOG_BACKEND_TYPE": (1, INT8),
    "SR0_POSITION": (0, INT16),
    "SR0_EXT_STAT": (0, INT16),
    "SR0_EXTRA1": (0, INT16),
    "SR0_EXTRA2": (0, INT16),
    "SR0_EXTRA3": (0, INT16),
    "SR0_PARAMS": (0, INT16),
}
READ_ONLY = frozenset({"MIS_TOTAL"})
# the parameters the flight model reads (a change reaches it at once)
FLIGHT = frozenset(
    {
        "WPNAV_SPEED",
        "WPNAV_SPEED_UP",
        "WPNAV_SPEED_DN",
        "WPNAV_ACCEL",
        "WPNAV_ACCEL_Z",
        "WPNAV_RADIUS",
        "LAND_SPEED",
        "LAND_ALT_LOW",
        "RTL_ALT",
        "AUTO_OPTIONS",
        "BATT_CAPACITY",
    }
)


def _f32(v: float) -> float:
    return float(np.float32(v))


def stored_value(value: float, ptype: int) -> float:
    """What AP_Param::set_float keeps of ``value`` for a parameter of MAV_PARAM_TYPE
    ``ptype``: float32, or +-0.01 then truncated and clamped for the integer types."""
    v = _f32(value)
    if ptype == REAL32:
        return v
    lo, hi = _RANGE[ptype]
    v = _f32(v + (-0.01 if v < 0 else 0.01))
    v = min(max(v, lo), hi)
    return float(int(v))


class ParamTable(Mapping[str, float]):
    """Name -> value (a float, as PARAM_VALUE carries it), in a fixed index order."""

    def __init__(self, overrides: Mapping[str, float] | None = None) -> None:
        self._names = sorted(DEFAULTS)
        self._index = {n: i for i, n in enumerate(self._names)}
        self._values = {n: stored_value(d, t) for n, (d, t) in DEFAULTS.items()}
        for name, v in (overrides or {}).items():
            self._values[name] = stored_value(v, DEFAULTS[name][1])

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)

    def index_of(self, name: str) -> int:
        return self._index[name]

    def name_at(self, index: int) -> str | None:
        return self._names[index] if 0 <= index < len(self._names) else None

    def type_of(self, name: str) -> int:
        return DEFAULTS[name][1]

    def set(self, name: str, value: float) -> float | None:
        """Store ``value`` (as ArduPilot does); the stored value, or None if refused."""
        if name not in self._values or not math.isfinite(value) or name in READ_ONLY:
            return None
        self._values[name] = stored_value(value, DEFAULTS[name][1])
        return self._values[name]

    def force(self, name: str, value: float) -> None:
        """Set a value the firmware sets itself (MIS_TOTAL, SYSID_THISMAV at boot)."""
        self._values[name] = stored_value(value, DEFAULTS[name][1])


def param_name(raw: str | bytes) -> str:
    """PARAM_* param_id (char[16], NUL-padded when shorter) as text."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0]


class ParamHost(Protocol):
    """What the parameter server needs from its vehicle (``vehicle.Vehicle``)."""

    mav: Any
    loop: asyncio.AbstractEventLoop | None

    def send(self, msg: Any, addr: tuple[str, int] | None = None) -> None: ...
    def broadcast(self, msg: Any) -> None: ...
    def statustext(self, severity: int, text: str) -> None: ...
    def flight_params_changed(self) -> None: ...


class ParamServer:
    """The vehicle side of the parameter protocol over ``table`` (see the module doc)."""

    def __init__(self, host: ParamHost, table: ParamTable) -> None:
        self.host = host
        self.table = table
        self._stream: Any = None  # the timer of the PARAM_REQUEST_LIST answer under way

    def handle(self, kind: str, msg: Any, addr: tuple[str, int]) -> None:
        """PARAM_REQUEST_LIST, PARAM_REQUEST_READ or PARAM_SET ``msg`` from ``addr``."""
        t = self.table
        if kind == "PARAM_REQUEST_LIST":
            self._send_banner(addr)
            if self._stream is not None:
                self._stream.cancel()
            self._stream_params(0, addr)
            return
        if kind == "PARAM_REQUEST_READ":
            if msg.param_index >= 0:
                name = t.name_at(msg.param_index)
            else:
                name = param_name(msg.param_id)
                name = name if name in t else None
            if name is not None:
                self.host.send(self._value(name, t.index_of(name)), addr)
            return
        name = param_name(msg.param_id)  # PARAM_SET
        if name not in t or not math.isfinite(msg.param_value):
            return  # handle_param_set: unknown names and NaN/inf are ignored
        if t.set(name, msg.param_value) is None:
            self.host.statustext(mavlink.MAV_SEVERITY_WARNING, f"Param write denied ({name})")
            self.host.send(self._value(name, -1), addr)
            return
        if name in FLIGHT:
            self.host.flight_params_changed()
        self.host.broadcast(self._value(name, -1))

    def _value(self, name: str, index: int) -> Any:
        t = self.table
        return self.host.mav.param_value_encode(
            name.encode("ascii"), t[name], t.type_of(name), len(t), index & 0xFFFF
        )

    def _stream_params(self, start: int, addr: tuple[str, int]) -> None:
        """PARAM_VALUE for every parameter, a batch per loop turn (queued_param_send)."""
        self._stream = None
        t = self.table
        end = min(len(t), start + _PARAM_BATCH)
        for i in range(start, end):
            name = t.name_at(i)
            assert name is not None
            self.host.send(self._value(name, i), addr)
        loop = self.host.loop
        if end < len(t) and loop is not None:
            self._stream = loop.call_later(0.002, self._stream_params, end, addr)

    def _send_banner(self, addr: tuple[str, int]) -> None:
        """GCS_MAVLINK::send_banner: firmware and frame, as STATUSTEXT."""
        mav = self.host.mav
        for text in ("ArduCopter V4.5.7 (sitl)", "Frame: QUAD/X"):
            self.host.send(mav.statustext_encode(mavlink.MAV_SEVERITY_INFO, text.encode()), addr)


__all__ = [
    "DEFAULTS",
    "FLIGHT",
    "ParamHost",
    "ParamServer",
    "ParamTable",
    "READ_ONLY",
    "param_name",
    "stored_value",
]
