"""What the storage rules of both autopilots share: the C conversions of a parameter into
its stored field, the frame sets, the stored record and the refusal."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import ShowgenError
from ..model import MissionItem
from .mavcmd import (
    MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    MAV_FRAME_MISSION,
    MAV_MISSION_TYPE_FENCE,
    MAV_MISSION_TYPE_MISSION,
    mav_cmd,
)

DIALECTS = ("ardupilot", "px4")
MISSION = MAV_MISSION_TYPE_MISSION
FENCE = MAV_MISSION_TYPE_FENCE
_VERTEX = (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
_CIRCLE = (MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION)

_F = np.float32
#: Every field of a mission item that is mission content (``current`` is the vehicle's state:
#: on download it reports the item being executed).
ITEM_FIELDS: tuple[str, ...] = (
    "seq",
    "frame",
    "command",
    "autocontinue",
    "param1",
    "param2",
    "param3",
    "param4",
    "x",
    "y",
    "z",
    "mission_type",
)
_ALL_FIELDS = ITEM_FIELDS
_FLOATS = frozenset({"param1", "param2", "param3", "param4", "z"})
COMMAND_NAMES = {
    mav_cmd(name): name
    for name in (
        "NAV_WAYPOINT",
        "NAV_LOITER_UNLIM",
        "NAV_LOITER_TURNS",
        "NAV_LOITER_TIME",
        "NAV_RETURN_TO_LAUNCH",
        "NAV_LAND",
        "NAV_TAKEOFF",
        "NAV_DELAY",
        "CONDITION_DELAY",
        "CONDITION_DISTANCE",
        "CONDITION_YAW",
        "DO_JUMP",
        "DO_CHANGE_SPEED",
        "DO_SET_HOME",
        "DO_SET_RELAY",
        "DO_SET_SERVO",
        "DO_LAND_START",
        "DO_SET_ROI",
        "DO_SEND_SCRIPT_MESSAGE",
        "NAV_FENCE_RETURN_POINT",
        "NAV_FENCE_POLYGON_VERTEX_INCLUSION",
        "NAV_FENCE_POLYGON_VERTEX_EXCLUSION",
        "NAV_FENCE_CIRCLE_INCLUSION",
        "NAV_FENCE_CIRCLE_EXCLUSION",
        "NAV_RALLY_POINT",
    )
}


class NotStorable(ShowgenError):
    """The autopilot would refuse this item on upload; ``result`` is the MAV_MISSION_RESULT."""

    def __init__(self, message: str, result: str) -> None:
        super().__init__(message)
        self.result = result


def command_name(command: int) -> str:
    return COMMAND_NAMES.get(int(command), f"command {int(command)}")


# ---- C conversions as ArduPilot's SITL build does them (x86: truncate to int32, keep the
# low bits); NaN converts to 0 (undefined in C; a NaN never reaches these fields on upload,
# sanity_check_params refuses it)


def _f32(v: float) -> float:
    return float(_F(v))


def _trunc_i32(v: float) -> int:
    f = _f32(v)
    if math.isnan(f) or math.isinf(f):
        return 0
    t = int(f)  # toward zero
    return ((t + 2**31) % 2**32) - 2**31


def _u16(v: float) -> float:
    return float(_trunc_i32(v) & 0xFFFF)


def _i16(v: float) -> float:
    return float(((_trunc_i32(v) + 2**15) % 2**16) - 2**15)


def _u8(v: float) -> float:
    return float(_trunc_i32(v) & 0xFF)


def _i8(v: float) -> float:
    return float(((_trunc_i32(v) + 2**7) % 2**8) - 2**7)


def _fl(v: float) -> float:
    return _f32(v)


def _zero(_v: float) -> float:
    return 0.0


def _sign_ccw(v: float) -> float:
    """NAV_LAND param4: only ``loiter_ccw = is_negative(param4)`` is kept (not when NaN)."""
    f = _f32(v)
    return -1.0 if (not math.isnan(f) and f < 0) else 1.0


def _centi_u16(v: float) -> float:
    """``packet.param * 100`` into a uint16_t field, read back as ``field / 100.0f``."""
    return _f32(_u16(_f32(_f32(v) * _f32(100.0))) / _f32(100.0))


def _centi_u16_times(v: float) -> float:
    """``packet.param * 100`` into a uint16_t field, read back as ``field * 0.01f``."""
    return _f32(_u16(_f32(_f32(v) * _f32(100.0))) * _f32(0.01))


def _positive(v: float) -> float:
    """A bool stored as ``param > 0``, read back 1 or 0."""
    return 1.0 if _f32(v) > 0 else 0.0


def _commands(names: str) -> frozenset[int]:
    """The numbers of the MAV_CMDs named (space-separated, without ``MAV_CMD_``)."""
    return frozenset(mav_cmd(n) for n in names.split())


_Conv = Callable[[float], float]
_RELATIVE = {MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
_TERRAIN = {MAV_FRAME_GLOBAL_TERRAIN_ALT, MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
_ABSOLUTE = {MAV_FRAME_GLOBAL, MAV_FRAME_MISSION, MAV_FRAME_GLOBAL_INT}


@dataclass(frozen=True)
class Stored:
    """An item as the autopilot returns it, and which of its fields it keeps."""

    item: MissionItem
    kept: tuple[str, ...]  # fields that carry what was uploaded (compared on read-back)
    yaw_fields: tuple[str, ...] = ()  # compared modulo 360 degrees (PX4 wraps yaw)
