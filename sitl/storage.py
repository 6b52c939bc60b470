"""Mission items stored the way ArduCopter 4.5 stores them: a packed 15-byte record each.

Written from ArduPilot's libraries/AP_Mission/AP_Mission.cpp (and .h), not from showgen:

- upload (``mavlink_int_to_mission_cmd``): ``sanity_check_params`` refuses NaN (param4 of
  NAV_WAYPOINT / NAV_LAND / NAV_TAKEOFF excepted) and infinities; a command's params go into
  a 16-bit ``p1`` and the ``Mission_Command`` content union (C conversions: float to integer
  truncates); a command with a location (``stored_in_location``) keeps lat/lng as int32 and
  the altitude as ``int32(z * 100.0f)`` centimetres in 24 bits, with option bits
  (relative_alt, loiter_ccw, terrain_alt, loiter_xtrack) from the frame and params.
- storage (``write_cmd_to_storage`` / ``read_cmd_from_storage``): command id byte, p1, 12
  bytes of content (ids >= 256: a tag byte, 16-bit id, p1, 10 bytes). Index 0 always reads
  back as home (``AP::ahrs().get_home()``), whatever was written there.
- download (``mission_cmd_to_mavlink_int`` with ``MissionItemProtocol_Waypoints::get_item``):
  param1..4 and frame start at 0, autocontinue 1; frame 3 for a relative location, 10 for
  terrain, else 0; z = alt_cm * 0.01f; x, y, z stay 0 for a command without a location.

The fence (``MissionItemProtocol_Fence``): a vertex count (uint8) or a radius (float) and
lat/lng; returned with frame 0, autocontinue 0, z 0.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

from .mavlink import mavlink

_F32 = np.float32
HOME_SEQ = 0


def _f(v: float) -> float:
    return float(_F32(v))


def _c_int(v: float, bits: int, signed: bool) -> int:
    """C's conversion of a float to an integer type on the SITL build (x86): truncate to
    int32 (cvttss2si), keep the low ``bits``."""
    f = _f(v)
    t = 0 if not math.isfinite(f) else int(f)
    t = ((t + 2**31) % 2**32) - 2**31
    mask = (1 << bits) - 1
    t &= mask
    if signed and t >= 1 << (bits - 1):
        t -= 1 << bits
    return t


def u8(v: float) -> int:
    return _c_int(v, 8, False)


def i8(v: float) -> int:
    return _c_int(v, 8, True)


def u16(v: float) -> int:
    return _c_int(v, 16, False)


def i16(v: float) -> int:
    return _c_int(v, 16, True)


# AP_Mission::stored_in_location
LOCATION_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_NAV_WAYPOINT,
        mavlink.MAV_CMD_NAV_LOITER_UNLIM,
        mavlink.MAV_CMD_NAV_LOITER_TURNS,
        mavlink.MAV_CMD_NAV_LOITER_TIME,
        mavlink.MAV_CMD_NAV_LAND,
        mavlink.MAV_CMD_NAV_TAKEOFF,
        mavlink.MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT,
        mavlink.MAV_CMD_NAV_LOITER_TO_ALT,
        mavlink.MAV_CMD_NAV_SPLINE_WAYPOINT,
        mavlink.MAV_CMD_NAV_GUIDED_ENABLE,
        mavlink.MAV_CMD_DO_SET_HOME,
        mavlink.MAV_CMD_DO_LAND_START,
        mavlink.MAV_CMD_DO_GO_AROUND,
        mavlink.MAV_CMD_DO_SET_ROI,
        mavlink.MAV_CMD_NAV_VTOL_TAKEOFF,
        mavlink.MAV_CMD_NAV_VTOL_LAND,
        mavlink.MAV_CMD_NAV_PAYLOAD_PLACE,
    }
)
_NAN_P4_OK = frozenset(
    {
        mavlink.MAV_CMD_NAV_WAYPOINT,
        mavlink.MAV_CMD_NAV_LAND,
        mavlink.MAV_CMD_NAV_TAKEOFF,
        mavlink.MAV_CMD_NAV_VTOL_TAKEOFF,
    }
)
_LOCATION_ALT_MAX_M = 83000
_OPT_RELATIVE, _OPT_CCW, _OPT_TERRAIN, _OPT_XTRACK = 0x01, 0x04, 0x08, 0x20

# content layouts (struct formats, little-endian, packed) of the commands without a location:
# (format, which of param1..param4 fill it, in order, and each one's C type)
_CONTENT: dict[int, tuple[str, tuple[tuple[int, str], ...]]] = {
    mavlink.MAV_CMD_NAV_DELAY: ("<fbbb", ((1, "f"), (2, "b"), (3, "b"), (4, "b"))),
    mavlink.MAV_CMD_CONDITION_DELAY: ("<f", ((1, "f"),)),
    mavlink.MAV_CMD_CONDITION_DISTANCE: ("<f", ((1, "f"),)),
    mavlink.MAV_CMD_CONDITION_YAW: ("<ffbB", ((1, "f"), (2, "f"), (3, "b"), (4, "B"))),
    mavlink.MAV_CMD_DO_JUMP: ("<Hh", ((1, "H"), (2, "h"))),
    mavlink.MAV_CMD_DO_CHANGE_SPEED: ("<Bff", ((1, "B"), (2, "f"), (3, "f"))),
    mavlink.MAV_CMD_DO_SET_RELAY: ("<BB", ((1, "B"), (2, "B"))),
    mavlink.MAV_CMD_DO_REPEAT_RELAY: ("<Bhf", ((1, "B"), (2, "h"), (3, "f"))),
    mavlink.MAV_CMD_DO_SET_SERVO: ("<BH", ((1, "B"), (2, "H"))),
    mavlink.MAV_CMD_DO_REPEAT_SERVO: ("<BHhf", ((1, "B"), (2, "H"), (3, "h"), (4, "f"))),
    mavlink.MAV_CMD_DO_MOUNT_CONTROL: ("<fff", ((1, "f"), (2, "f"), (3, "f"))),
    mavlink.MAV_CMD_DO_SET_CAM_TRIGG_DIST: ("<fB", ((1, "f"), (3, "B"))),
    mavlink.MAV_CMD_DO_GRIPPER: ("<BB", ((1, "B"), (2, "B"))),
    mavlink.MAV_CMD_DO_SEND_SCRIPT_MESSAGE: ("<fff", ((2, "f"), (3, "f"), (4, "f"))),
    mavlink.MAV_CMD_DO_GUIDED_LIMITS: ("<fff", ((2, "f"), (3, "f"), (4, "f"))),
    mavlink.MAV_CMD_NAV_SET_YAW_SPEED: ("<ffB", ((1, "f"), (2, "f"), (3, "B"))),
    mavlink.MAV_CMD_DO_AUX_FUNCTION: ("<HB", ((1, "H"), (2, "B"))),
    mavlink.MAV_CMD_DO_WINCH: ("<BBff", ((1, "B"), (2, "B"), (3, "f"), (4, "f"))),
}
# commands whose param1 goes into the 16-bit p1 (besides any content)
_P1_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_NAV_WAYPOINT,
        mavlink.MAV_CMD_NAV_LOITER_TIME,
        mavlink.MAV_CMD_NAV_LAND,
        mavlink.MAV_CMD_NAV_TAKEOFF,
        mavlink.MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT,
        mavlink.MAV_CMD_NAV_SPLINE_WAYPOINT,
        mavlink.MAV_CMD_NAV_GUIDED_ENABLE,
        mavlink.MAV_CMD_DO_SET_HOME,
        mavlink.MAV_CMD_DO_SET_ROI,
        mavlink.MAV_CMD_DO_FENCE_ENABLE,
        mavlink.MAV_CMD_DO_PARACHUTE,
        mavlink.MAV_CMD_DO_INVERTED_FLIGHT,
        mavlink.MAV_CMD_DO_AUTOTUNE_ENABLE,
        mavlink.MAV_CMD_DO_SET_RESUME_REPEAT_DIST,
        mavlink.MAV_CMD_DO_SPRAYER,
        mavlink.MAV_CMD_DO_SEND_SCRIPT_MESSAGE,
        mavlink.MAV_CMD_DO_GUIDED_LIMITS,
        mavlink.MAV_CMD_DO_PAUSE_CONTINUE,
        mavlink.MAV_CMD_JUMP_TAG,
    }
)
_NOTHING = frozenset(
    {
        mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH,
        mavlink.MAV_CMD_DO_LAND_START,
        mavlink.MAV_CMD_DO_GO_AROUND,
    }
)
SUPPORTED = (
    frozenset(_CONTENT)
    | _P1_COMMANDS
    | _NOTHING
    | {
        mavlink.MAV_CMD_NAV_LOITER_UNLIM,
        mavlink.MAV_CMD_NAV_LOITER_TO_ALT,
        mavlink.MAV_CMD_NAV_LOITER_TURNS,
    }
)


@dataclass(frozen=True, slots=True)
class Record:
    """One stored command: id, the 16-bit p1, the option bits and 12 bytes of content."""

    command: int
    p1: int
    content: bytes
    options: int = 0


def _int_of(v: float, code: str) -> int:
    return {"B": u8, "b": i8, "H": u16, "h": i16}[code](v)


def encode(item: object) -> Record | int:
    """The record ArduPilot stores for a MISSION_ITEM_INT-shaped ``item``, or the
    MAV_MISSION_RESULT it refuses the item with."""
    cmd = int(item.command)  # type: ignore[attr-defined]
    params = [_f(getattr(item, f"param{i}")) for i in range(1, 5)]
    for i, p in enumerate(params, start=1):
        if math.isinf(p) or (math.isnan(p) and not (i == 4 and cmd in _NAN_P4_OK)):
            return getattr(mavlink, f"MAV_MISSION_INVALID_PARAM{i}")
    if cmd in (0, 1):
        return mavlink.MAV_MISSION_INVALID
    if cmd not in SUPPORTED:
        return mavlink.MAV_MISSION_UNSUPPORTED
    p1 = 0
    options = 0
    content = b""
    if cmd in _P1_COMMANDS:
        p1 = u16(params[0])
    if cmd == mavlink.MAV_CMD_NAV_LOITER_UNLIM:
        p1 = u16(abs(params[2]))
        options |= _OPT_CCW if params[2] < 0 else 0
    elif cmd == mavlink.MAV_CMD_NAV_LOITER_TIME:
        options |= (_OPT_CCW if params[2] < 0 else 0) | (_OPT_XTRACK if params[3] > 0 else 0)
    elif cmd == mavlink.MAV_CMD_NAV_LOITER_TO_ALT:
        p1 = u16(abs(params[1]))
        options |= (_OPT_CCW if params[1] < 0 else 0) | (_OPT_XTRACK if params[3] > 0 else 0)
    elif cmd == mavlink.MAV_CMD_NAV_LOITER_TURNS:
        turns, bits = params[0], 0
        if 0 < turns < 1:
            turns = _f(turns * 256.0)
            bits |= 2
        lo = min(255, u16(turns))
        r = abs(params[2])
        if r <= 255:
            hi = int(r)
        else:
            hi = min(255, int(_f(r * 0.1)))
            bits |= 1
        p1 = (hi << 8) | (lo & 0xFF)
        options |= (_OPT_CCW if params[2] < 0 else 0) | (_OPT_XTRACK if params[3] > 0 else 0)
        options |= bits << 6  # type_specific_bits 0 and 1 live in the top two option bits
    elif cmd == mavlink.MAV_CMD_NAV_LAND and not math.isnan(params[3]):
        options |= _OPT_CCW if params[3] < 0 else 0
    if cmd in _CONTENT:
        fmt, fields = _CONTENT[cmd]
        values = [
            _f(params[i - 1]) if code == "f" else _int_of(params[i - 1], code) for i, code in fields
        ]
        content = struct.pack(fmt, *values)
    if cmd in LOCATION_COMMANDS:
        x, y, z = int(item.x), int(item.y), _f(item.z)  # type: ignore[attr-defined]
        if not -900_000_000 <= x <= 900_000_000:
            return mavlink.MAV_MISSION_INVALID_PARAM5_X
        if not -1_800_000_000 <= y <= 1_800_000_000:
            return mavlink.MAV_MISSION_INVALID_PARAM6_Y
        if math.isnan(z) or abs(z) >= _LOCATION_ALT_MAX_M:
            return mavlink.MAV_MISSION_INVALID_PARAM7
        frame = int(item.frame)  # type: ignore[attr-defined]
        if frame in (
            mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
            mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        ):
            options |= _OPT_RELATIVE
        elif frame in (
            mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
            mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
        ):
            options |= _OPT_RELATIVE | _OPT_TERRAIN
        elif frame not in (
            mavlink.MAV_FRAME_MISSION,
            mavlink.MAV_FRAME_GLOBAL,
            mavlink.MAV_FRAME_GLOBAL_INT,
        ):
            return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
        alt_cm = int(_F32(z) * _F32(100.0))  # float32 product; the C conversion truncates
        alt_cm = ((alt_cm + 2**23) % 2**24) - 2**23  # a 24-bit field
        # the option bits, then the low 24 bits of the altitude, then lat and lng
        content = bytes([options & 0xFF]) + struct.pack("<i", alt_cm)[:3] + struct.pack("<ii", x, y)
    return Record(cmd, p1 & 0xFFFF, content.ljust(12, b"\0"), options)


def decode(rec: Record) -> tuple[int, list[float], int, int, float]:
    """(frame, [param1..param4], x, y, z) as ``mission_cmd_to_mavlink_int`` returns ``rec``."""
    cmd = rec.command
    p = [0.0, 0.0, 0.0, 0.0]
    frame, x, y, z = 0, 0, 0, 0.0
    opts = rec.options
    if cmd in _P1_COMMANDS:
        p[0] = float(rec.p1)
    if cmd == mavlink.MAV_CMD_NAV_LOITER_UNLIM:
        p[2] = float(rec.p1) * (-1.0 if opts & _OPT_CCW else 1.0)
    elif cmd == mavlink.MAV_CMD_NAV_LOITER_TIME:
        p[2] = -1.0 if opts & _OPT_CCW else 1.0
        p[3] = 1.0 if opts & _OPT_XTRACK else 0.0
    elif cmd == mavlink.MAV_CMD_NAV_LOITER_TO_ALT:
        p[1] = float(rec.p1) * (-1.0 if opts & _OPT_CCW else 1.0)
        p[3] = 1.0 if opts & _OPT_XTRACK else 0.0
    elif cmd == mavlink.MAV_CMD_NAV_LOITER_TURNS:
        p[0] = float(rec.p1 & 0xFF)
        p[2] = float(rec.p1 >> 8)
        if opts & _OPT_CCW:
            p[2] = -p[2]
        if opts & (1 << 6):
            p[2] *= 10
        if opts & (2 << 6):
            p[0] = _f(p[0] / 256.0)
        p[3] = 1.0 if opts & _OPT_XTRACK else 0.0
    elif cmd == mavlink.MAV_CMD_NAV_LAND:
        p[3] = -1.0 if opts & _OPT_CCW else 1.0
    if cmd in _CONTENT:
        fmt, fields = _CONTENT[cmd]
        values = struct.unpack_from(fmt, rec.content)
        for (i, _code), v in zip(fields, values, strict=True):
            p[i - 1] = float(v)
    if cmd in LOCATION_COMMANDS:
        alt_cm = int.from_bytes(rec.content[1:4], "little", signed=True)
        x, y = struct.unpack_from("<ii", rec.content, 4)
        z = float(_F32(alt_cm) * _F32(0.01))
        if opts & _OPT_TERRAIN:
            frame = mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT
        elif opts & _OPT_RELATIVE:
            frame = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
        else:
            frame = mavlink.MAV_FRAME_GLOBAL
    return frame, p, x, y, z


def home_record(lat_deg: float, lon_deg: float, alt_amsl_m: float) -> Record:
    """Home as AHRS holds it (absolute altitude, whole centimetres) in a NAV_WAYPOINT."""
    content = (
        bytes([0])
        + struct.pack("<i", round(alt_amsl_m * 100))[:3]
        + struct.pack("<ii", round(lat_deg * 1e7), round(lon_deg * 1e7))
    )
    return Record(mavlink.MAV_CMD_NAV_WAYPOINT, 0, content, 0)


def fence_values(item: object) -> tuple[float, int] | int:
    """(param1 as kept, 0) for a fence item, or the MAV_MISSION_RESULT refusing it
    (MissionItemProtocol_Fence::convert_MISSION_ITEM_INT_to_AC_PolyFenceItem)."""
    frame, cmd = int(item.frame), int(item.command)  # type: ignore[attr-defined]
    if frame not in (0, 3, 5, 6, 10, 11):
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    p1 = _f(item.param1)  # type: ignore[attr-defined]
    if cmd in (
        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    ):
        return float(u8(p1)), 0
    if cmd in (
        mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    ):
        return p1, 0
    if cmd == mavlink.MAV_CMD_NAV_FENCE_RETURN_POINT:
        return 0.0, 0
    return mavlink.MAV_MISSION_UNSUPPORTED
