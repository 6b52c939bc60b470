"""Mission items as the autopilot stores them and returns them on read-back.

An autopilot does not keep a MISSION_ITEM_INT as it arrived: it converts it to its own
storage and back when a ground station reads the mission. ``canonical_item(item, dialect)``
is that round trip, ``compare_stored`` compares a read-back with it field by field (only the
fields the autopilot keeps, at its precision), and ``dropped_fields`` lists what a mission
relies on that the autopilot will not keep, for the mission builder to warn about.

ArduPilot (Copter 4.5), following ``AP_Mission::mavlink_int_to_mission_cmd`` (upload),
``AP_Mission::write_cmd_to_storage`` / ``read_cmd_from_storage`` (the 15-byte packed record:
a 16-bit ``p1`` and 12 bytes of content, a ``Location`` with altitude in whole centimetres
in 24 bits) and ``AP_Mission::mission_cmd_to_mavlink_int`` (download; param1..4 start at 0,
frame at 0, autocontinue 1), with ``MissionItemProtocol_Waypoints::get_item``:

- seq 0 is home: read back as NAV_WAYPOINT, frame 0, the vehicle's own home
  (``read_cmd_from_storage`` index 0 returns ``AP::ahrs().get_home()``); nothing of the
  uploaded item 0 is returned.
- commands with a location (``AP_Mission::stored_in_location``: NAV_WAYPOINT, LOITER_*,
  NAV_LAND, NAV_TAKEOFF, CONTINUE_AND_CHANGE_ALT, SPLINE_WAYPOINT, GUIDED_ENABLE,
  DO_SET_HOME, DO_LAND_START, DO_GO_AROUND, DO_SET_ROI, VTOL_*, PAYLOAD_PLACE): x and y
  kept exactly (int32 1e-7 degrees); z kept as ``int(float32(z) * 100f)`` centimetres
  (truncated toward zero) and returned as ``cm * 0.01f``; frame returned 3 (relative) for
  frames 3 and 6, 10 (terrain) for 10 and 11, else 0 (frames 0, 2, 5).
- commands without one: frame 0, x = y = 0, z = 0 on read-back.
- autocontinue is not stored: always 1 on read-back. ``current`` is the vehicle's state.
- per command (Copter build): NAV_WAYPOINT keeps only param1, the hold, as uint16 whole
  seconds (param2 acceptance radius, param3 pass radius, param4 yaw: dropped); NAV_TAKEOFF
  param1 (uint16); NAV_LAND param1 (uint16), param4 only its sign (returned -1 or 1);
  NAV_RETURN_TO_LAUNCH nothing; NAV_DELAY param1 float seconds, param2..4 hour, minute,
  second as int8; DO_CHANGE_SPEED param1 uint8 speed type, param2 float m/s, param3 float
  throttle (param4 dropped); DO_SET_SERVO param1 uint8 channel, param2 uint16 PWM;
  DO_SEND_SCRIPT_MESSAGE param1 uint16, param2..4 float; CONDITION_DELAY / DISTANCE param1
  float; CONDITION_YAW float, float, int8, uint8; DO_JUMP uint16 target, int16 repeat;
  the others as their ``Mission_Command`` content fields (see ``_AP_PARAMS``).
- fence items (``MissionItemProtocol_Fence::get_item_as_mission_item``): x, y exact, param1
  the vertex count (uint8) or the circle radius (float), frame 0, z 0, autocontinue 0.

PX4: ``canonical_px4``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from ..errors import ShowgenError
from ..model import MissionItem
from .canonical_px4 import _px4
from .mavcmd import (
    ENGINE_CONTROL_OPTIONS_ALLOW_START_WHILE_DISARMED,
    MAV_CMD_NAV_FENCE_RETURN_POINT,
    MAV_CMD_NAV_LOITER_TO_ALT,
    MAV_CMD_NAV_LOITER_TURNS,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mav_cmd,
)
from .stored import (
    _ABSOLUTE,
    _ALL_FIELDS,
    _CIRCLE,
    _F,
    _FLOATS,
    _RELATIVE,
    _TERRAIN,
    _VERTEX,
    DIALECTS,
    FENCE,
    ITEM_FIELDS,
    MISSION,
    NotStorable,
    Stored,
    _centi_u16,
    _centi_u16_times,
    _commands,
    _Conv,
    _f32,
    _fl,
    _i8,
    _i16,
    _positive,
    _sign_ccw,
    _trunc_i32,
    _u8,
    _u16,
    _zero,
    command_name,
)

__all__ = [
    "ITEM_FIELDS",
    "NotStorable",
    "Stored",
    "canonical_item",
    "command_name",
    "compare_stored",
    "dropped_fields",
    "ardupilot_altitude",
]


# ArduPilot Copter: per command, what param1..param4 come back as (mavlink_int_to_mission_cmd
# then mission_cmd_to_mavlink_int); None: the command is not stored.
_AP_PARAMS: dict[int, tuple[_Conv, _Conv, _Conv, _Conv]] = {
    mav_cmd("NAV_WAYPOINT"): (_u16, _zero, _zero, _zero),  # cmd.p1 = hold seconds
    mav_cmd("NAV_LOITER_UNLIM"): (
        _zero,
        _zero,
        lambda v: math.copysign(
            float(_trunc_i32(abs(_f32(v))) & 0xFFFF), -1.0 if _f32(v) < 0 else 1.0
        ),
        _zero,
    ),  # param3: radius
    mav_cmd("NAV_LOITER_TIME"): (
        _u16,
        _zero,
        lambda v: -1.0 if _f32(v) < 0 else 1.0,
        lambda v: 1.0 if _f32(v) > 0 else 0.0,
    ),
    mav_cmd("NAV_RETURN_TO_LAUNCH"): (_zero, _zero, _zero, _zero),
    mav_cmd("NAV_LAND"): (_u16, _zero, _zero, _sign_ccw),
    mav_cmd("NAV_TAKEOFF"): (_u16, _zero, _zero, _zero),
    mav_cmd("NAV_CONTINUE_AND_CHANGE_ALT"): (_u16, _zero, _zero, _zero),
    mav_cmd("NAV_SPLINE_WAYPOINT"): (_u16, _zero, _zero, _zero),
    mav_cmd("NAV_GUIDED_ENABLE"): (_u16, _zero, _zero, _zero),
    mav_cmd("NAV_DELAY"): (_fl, _i8, _i8, _i8),  # seconds float, hour/min/sec int8
    mav_cmd("CONDITION_DELAY"): (_fl, _zero, _zero, _zero),
    mav_cmd("CONDITION_DISTANCE"): (_fl, _zero, _zero, _zero),
    mav_cmd("CONDITION_YAW"): (_fl, _fl, _i8, _u8),
    mav_cmd("DO_JUMP"): (_u16, _i16, _zero, _zero),
    mav_cmd("DO_CHANGE_SPEED"): (_u8, _fl, _fl, _zero),
    mav_cmd("DO_SET_HOME"): (_u16, _zero, _zero, _zero),
    mav_cmd("DO_SET_RELAY"): (_u8, _u8, _zero, _zero),
    mav_cmd("DO_REPEAT_RELAY"): (_u8, _i16, _fl, _zero),
    mav_cmd("DO_SET_SERVO"): (_u8, _u16, _zero, _zero),
    mav_cmd("DO_REPEAT_SERVO"): (_u8, _u16, _i16, _fl),
    mav_cmd("DO_LAND_START"): (_zero, _zero, _zero, _zero),
    mav_cmd("DO_GO_AROUND"): (_zero, _zero, _zero, _zero),
    mav_cmd("DO_PAUSE_CONTINUE"): (_u16, _zero, _zero, _zero),
    mav_cmd("DO_SET_ROI"): (_u16, _zero, _zero, _zero),
    mav_cmd("DO_MOUNT_CONTROL"): (_fl, _fl, _fl, _zero),
    mav_cmd("DO_SET_CAM_TRIGG_DIST"): (_fl, _zero, _u8, _zero),
    mav_cmd("DO_FENCE_ENABLE"): (_u16, _zero, _zero, _zero),
    mav_cmd("DO_PARACHUTE"): (_u16, _zero, _zero, _zero),
    mav_cmd("DO_INVERTED_FLIGHT"): (_u16, _zero, _zero, _zero),
    mav_cmd("DO_GRIPPER"): (_u8, _u8, _zero, _zero),
    mav_cmd("DO_AUTOTUNE_ENABLE"): (_u16, _zero, _zero, _zero),
    mav_cmd("NAV_SET_YAW_SPEED"): (_fl, _fl, _u8, _zero),
    mav_cmd("DO_SET_RESUME_REPEAT_DIST"): (_u16, _zero, _zero, _zero),
    mav_cmd("DO_SPRAYER"): (_u16, _zero, _zero, _zero),
    mav_cmd("DO_SEND_SCRIPT_MESSAGE"): (_u16, _fl, _fl, _fl),
    mav_cmd("DO_AUX_FUNCTION"): (lambda v: float(_trunc_i32(v) & 0xFFFF), _u8, _zero, _zero),
    mav_cmd("DO_GUIDED_LIMITS"): (_u16, _fl, _fl, _fl),
    mav_cmd("JUMP_TAG"): (_u16, _zero, _zero, _zero),
    mav_cmd("DO_JUMP_TAG"): (_u16, _i16, _zero, _zero),
    mav_cmd("DO_WINCH"): (_u8, _u8, _fl, _fl),
    # start_control, cold_start (param > 0), height_delay_cm (uint16, m -> cm -> m), and
    # param4's ENGINE_CONTROL_OPTIONS_ALLOW_START_WHILE_DISARMED bit (1)
    mav_cmd("DO_ENGINE_CONTROL"): (
        _positive,
        _positive,
        _centi_u16_times,
        lambda v: float(_trunc_i32(v) & ENGINE_CONTROL_OPTIONS_ALLOW_START_WHILE_DISARMED),
    ),
    mav_cmd("NAV_PAYLOAD_PLACE"): (_centi_u16, _zero, _zero, _zero),  # max descent, cm
}
# AP_Mission::stored_in_location
_AP_LOCATION = _commands(
    "NAV_WAYPOINT NAV_LOITER_UNLIM NAV_LOITER_TURNS NAV_LOITER_TIME NAV_LAND NAV_TAKEOFF "
    "NAV_CONTINUE_AND_CHANGE_ALT NAV_LOITER_TO_ALT NAV_SPLINE_WAYPOINT NAV_GUIDED_ENABLE "
    "DO_SET_HOME DO_LAND_START DO_GO_AROUND DO_SET_ROI NAV_VTOL_TAKEOFF NAV_VTOL_LAND "
    "NAV_PAYLOAD_PLACE"
)
# AP_Mission::sanity_check_params: the commands whose param4 may be NaN
_AP_NAN_P4 = _commands("NAV_WAYPOINT NAV_LAND NAV_TAKEOFF NAV_VTOL_TAKEOFF")
_LOCATION_ALT_MAX_M = 83000.0


def _ap_check(item: MissionItem) -> None:
    """``NotStorable`` for what ArduPilot's mission refuses: an infinite or NaN parameter (NaN
    param4 allowed where yaw may be NaN), a latitude, longitude or altitude out of range, a
    location in a frame it does not store."""
    cmd = int(item.command)
    for i, name in enumerate(("param1", "param2", "param3", "param4"), start=1):
        v = _f32(getattr(item, name))
        if math.isinf(v) or (math.isnan(v) and not (i == 4 and cmd in _AP_NAN_P4)):
            raise NotStorable(
                f"item {item.seq} ({command_name(cmd)}): {name} is {v}; ArduPilot refuses it",
                f"MAV_MISSION_INVALID_PARAM{i}",
            )
    if cmd in _AP_LOCATION:
        if not -900_000_000 <= int(item.x) <= 900_000_000:
            raise NotStorable(
                f"item {item.seq}: latitude {item.x} out of range", "MAV_MISSION_INVALID_PARAM5_X"
            )
        if not -1_800_000_000 <= int(item.y) <= 1_800_000_000:
            raise NotStorable(
                f"item {item.seq}: longitude {item.y} out of range", "MAV_MISSION_INVALID_PARAM6_Y"
            )
        z = _f32(item.z)
        if math.isnan(z) or abs(z) >= _LOCATION_ALT_MAX_M:
            raise NotStorable(
                f"item {item.seq}: altitude {z} m out of ArduPilot's range",
                "MAV_MISSION_INVALID_PARAM7",
            )
        if int(item.frame) not in _RELATIVE | _TERRAIN | _ABSOLUTE:
            raise NotStorable(
                f"item {item.seq} ({command_name(cmd)}): frame {item.frame} is not one "
                "ArduPilot stores a location in",
                "MAV_MISSION_UNSUPPORTED_FRAME",
            )


def ardupilot_altitude(z: float) -> float:
    """The altitude ArduPilot returns for ``z`` metres: whole centimetres (truncated toward
    zero, 24-bit), times 0.01 in float32 (``Location::alt`` and ``alt * 0.01f``)."""
    cm = int(_F(z) * _F(100.0))  # float32 product, C conversion truncates
    cm = ((cm + 2**23) % 2**24) - 2**23
    return float(_F(cm) * _F(0.01))


def _ardupilot(item: MissionItem, home: MissionItem | None) -> Stored:
    """``item`` as ArduPilot stores and returns it (mavlink_int_to_mission_cmd, then
    mission_cmd_to_mavlink_int): seq 0 is home (``home``, else the item's own); parameters
    through their command's conversions, a location in one of three frames, whole cm;
    ``NotStorable`` (with ArduPilot's MAV_MISSION result) for what it refuses."""
    cmd = int(item.command)
    mt = int(item.mission_type)
    if mt == FENCE:
        return _ardupilot_fence(item)
    if mt != MISSION:
        return Stored(item, _ALL_FIELDS)
    if int(item.seq) == 0:
        # home: the vehicle's own (AP_Mission::read_cmd_from_storage index 0)
        h = home if home is not None else item
        out = MissionItem(
            0, MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
            int(h.x), int(h.y), _f32(h.z), mt,
        )  # fmt: skip
        return Stored(out, ("seq", "command", "mission_type"))
    if cmd in (0, 1):
        raise NotStorable(f"item {item.seq}: command {cmd} is reserved", "MAV_MISSION_INVALID")
    convs = _AP_PARAMS.get(cmd)
    if convs is None and cmd not in (MAV_CMD_NAV_LOITER_TURNS, MAV_CMD_NAV_LOITER_TO_ALT):
        raise NotStorable(
            f"item {item.seq}: {command_name(cmd)} is not a command ArduPilot's mission stores "
            "(or not one showgen models)",
            "MAV_MISSION_UNSUPPORTED",
        )
    _ap_check(item)
    if cmd == MAV_CMD_NAV_LOITER_TURNS:
        params = _loiter_turns(item)
    elif cmd == MAV_CMD_NAV_LOITER_TO_ALT:
        r = float(_trunc_i32(abs(_f32(item.param2))) & 0xFFFF)
        params = (
            0.0,
            -r if _f32(item.param2) < 0 else r,
            0.0,
            1.0 if _f32(item.param4) > 0 else 0.0,
        )
    else:
        assert convs is not None
        params = tuple(
            c(getattr(item, n))
            for c, n in zip(convs, ("param1", "param2", "param3", "param4"), strict=True)
        )
    kept = ["seq", "command", "mission_type", "frame"]
    for name, conv in zip(
        ("param1", "param2", "param3", "param4"), convs or (None,) * 4, strict=True
    ):
        if conv is not _zero:
            kept.append(name)
    if cmd in _AP_LOCATION:
        frame = int(item.frame)
        if frame in _RELATIVE:
            out_frame = MAV_FRAME_GLOBAL_RELATIVE_ALT
        elif frame in _TERRAIN:
            out_frame = MAV_FRAME_GLOBAL_TERRAIN_ALT
        else:
            out_frame = MAV_FRAME_GLOBAL
        x, y, z = int(item.x), int(item.y), ardupilot_altitude(item.z)
        kept += ["x", "y", "z"]
    else:
        out_frame, x, y, z = MAV_FRAME_GLOBAL, 0, 0, 0.0
    p1, p2, p3, p4 = params
    out = MissionItem(int(item.seq), out_frame, cmd, 0, 1, p1, p2, p3, p4, x, y, z, mt)
    return Stored(out, tuple(kept))


def _loiter_turns(item: MissionItem) -> tuple[float, float, float, float]:
    """NAV_LOITER_TURNS as AP_Mission packs it: turns (x256 below 1) low byte, radius (/10
    above 255 m) high byte, ccw and xtrack bits."""
    p1 = _f32(item.param1)
    bits = 0
    if 0 < p1 < 1:
        p1 = _f32(p1 * 256.0)
        bits |= 2
    turns = min(255.0, float(_trunc_i32(p1) & 0xFFFF)) if p1 >= 0 else float(_trunc_i32(p1) & 0xFF)
    r = abs(_f32(item.param3))
    if r <= 255:
        radius = float(int(r))
    else:
        radius = float(min(255, int(_f32(r * 0.1))))
        bits |= 1
    out1 = float(int(turns) & 0xFF)
    out3 = radius
    if _f32(item.param3) < 0:
        out3 = -out3
    if bits & 1:
        out3 *= 10
    if bits & 2:
        out1 = _f32(out1 / 256.0)
    return (out1, 0.0, out3, 1.0 if _f32(item.param4) > 0 else 0.0)


def _ardupilot_fence(item: MissionItem) -> Stored:
    cmd = int(item.command)
    if cmd == MAV_CMD_NAV_FENCE_RETURN_POINT:
        p1 = 0.0
        kept = ("seq", "command", "mission_type", "x", "y")
    elif cmd in _VERTEX:
        p1 = _u8(item.param1)
        kept = ("seq", "command", "mission_type", "x", "y", "param1")
    elif cmd in _CIRCLE:
        p1 = _f32(item.param1)
        kept = ("seq", "command", "mission_type", "x", "y", "param1")
    else:
        raise NotStorable(f"fence item {item.seq}: {command_name(cmd)}", "MAV_MISSION_UNSUPPORTED")
    out = MissionItem(
        int(item.seq), MAV_FRAME_GLOBAL, cmd, 0, 0, p1, 0.0, 0.0, 0.0,
        int(item.x), int(item.y), 0.0, FENCE,
    )  # fmt: skip
    return Stored(out, kept)


def canonical_item(item: MissionItem, dialect: str, home: MissionItem | None = None) -> Stored:
    """``item`` as ``dialect``'s autopilot stores and returns it; ``home``: the vehicle's home
    as ArduPilot returns it at seq 0 (default: the item itself). Raises NotStorable for an
    item the autopilot would refuse."""
    if dialect == "ardupilot":
        return _ardupilot(item, home)
    if dialect == "px4":
        return _px4(item)
    raise ShowgenError(f"dialect {dialect!r} must be one of {', '.join(DIALECTS)}")


def _differs(a: float, b: float, yaw: bool = False) -> bool:
    fa, fb = _F(a), _F(b)
    if math.isnan(fa) or math.isnan(fb):
        return not (math.isnan(fa) and math.isnan(fb))
    if yaw:
        d = abs((float(fa) - float(fb) + 180.0) % 360.0 - 180.0)
        return d > 1e-3
    return bool(fa != fb)


@dataclass(frozen=True)
class FieldDifference:
    seq: int
    command: int
    field: str
    sent: float | int
    expected: float | int  # what the autopilot should return for what was sent
    read: float | int

    def describe(self) -> str:
        what = f"item {self.seq} ({command_name(self.command)}) field {self.field}"
        if self.expected != self.sent and not (
            isinstance(self.sent, float) and math.isnan(self.sent)
        ):
            return f"{what}: sent {self.sent!r} (stored as {self.expected!r}), read {self.read!r}"
        return f"{what}: sent {self.sent!r}, read {self.read!r}"


def compare_stored(sent: MissionItem, read: MissionItem, stored: Stored) -> FieldDifference | None:
    """The first field the autopilot keeps in which ``read`` differs from what it should hold
    for ``sent``; None if they agree. Fields it drops are not compared."""
    want = stored.item
    for name in stored.kept:
        a, b = getattr(want, name), getattr(read, name)
        if a == b:
            # equal values are equal in float32 and as ints (NaN never equals itself, so it
            # takes the field's own rule below): the common case, without numpy scalars
            continue
        if name in _FLOATS:
            if _differs(a, b, name in stored.yaw_fields):
                return FieldDifference(
                    int(sent.seq), int(sent.command), name, float(_F(getattr(sent, name))),
                    float(_F(a)), float(_F(b)),
                )  # fmt: skip
        elif int(a) != int(b):
            return FieldDifference(
                int(sent.seq), int(sent.command), name, int(getattr(sent, name)), int(a), int(b)
            )
    return None


def dropped_fields(items: Sequence[MissionItem], dialect: str) -> list[str]:
    """What ``items`` rely on that ``dialect``'s autopilot will not keep: one sentence per
    field, naming the item, the command, the value sent and what the autopilot keeps
    (a field it drops, or rounds: ArduPilot's whole-second holds and centimetre altitudes).

    Empty when every value survives. A dropped 0 or NaN (MAVLink's "unset") is not listed:
    nothing relies on it. ArduPilot's home (seq 0) is not listed: it is replaced
    by the vehicle's own, by design. An item the autopilot refuses is listed with the error
    it gets."""
    out: list[str] = []
    for it in items:
        if dialect == "ardupilot" and int(it.seq) == 0 and int(it.mission_type) == MISSION:
            continue
        try:
            st = canonical_item(it, dialect)
        except NotStorable as exc:
            out.append(f"{exc} ({exc.result})")
            continue
        name = command_name(int(it.command))
        for f in _ALL_FIELDS:
            if f in ("seq", "command", "mission_type", "frame"):
                continue
            a, b = getattr(it, f), getattr(st.item, f)
            if f in _FLOATS:
                if not _differs(a, b, f in st.yaw_fields):
                    continue
                sent, kept = float(_F(a)), float(_F(b))
                if math.isnan(sent) or sent == 0.0:
                    continue  # NaN ("no change") or 0: nothing relied on
            else:
                if int(a) == int(b):
                    continue
                sent, kept = int(a), int(b)
            if f not in st.kept:
                out.append(
                    f"item {it.seq} ({name}): {f} {sent!r} is dropped by {dialect} "
                    f"(reads back as {kept!r})"
                )
            else:
                out.append(f"item {it.seq} ({name}): {f} {sent!r} is stored as {kept!r}")
    return out


__all__ = [
    "FieldDifference",
    "NotStorable",
    "Stored",
    "ardupilot_altitude",
    "canonical_item",
    "command_name",
    "compare_stored",
    "dropped_fields",
]
