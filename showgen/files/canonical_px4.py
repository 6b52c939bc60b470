"""PX4's storage of mission items, as ``canonical`` does ArduPilot's.

PX4, following ``MavlinkMissionManager::parse_mavlink_mission_item`` and
``format_mavlink_mission_item`` (src/modules/mavlink/mavlink_mission.cpp), read with
MISSION_REQUEST_INT (int mode):

- global frames (0, 3, 5, 6) come back as 5 (absolute) or 6 (relative); x, y exact
  (``round(lat * 1e7)`` of ``x * 1e-7``), z float exact; MAV_FRAME_MISSION items keep
  param1..4, x, y, z exactly (DO_JUMP: param1, param2 as integers); autocontinue is kept.
- NAV_WAYPOINT keeps param1 (hold, float seconds), param2 (acceptance radius) and param4
  (yaw, wrapped to 0..360 degrees); param3 is dropped. NAV_TAKEOFF keeps param4 (yaw) only;
  NAV_LAND param2 (precision land) and param4 (yaw); LOITER_TIME param1..4; LOITER_UNLIM
  param3, param4.
- DO_SET_SERVO is not accepted by PX4's mission (MAV_MISSION_UNSUPPORTED).
"""

from __future__ import annotations

import math
from dataclasses import replace

from ..model import MissionItem
from .mavcmd import (
    MAV_CMD_DO_JUMP,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_MISSION,
    mav_cmd,
)
from .stored import (
    _RELATIVE,
    _VERTEX,
    NotStorable,
    Stored,
    _commands,
    _f32,
    _trunc_i32,
    command_name,
)

# PX4: the global frames it accepts, the MAV_FRAME_MISSION commands it accepts, and per
# global command the params it keeps
_PX4_GLOBAL = _RELATIVE | {MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT}
_PX4_MISSION_FRAME = _commands(
    "DO_JUMP DO_SET_ROI DO_WINCH DO_GRIPPER DO_CHANGE_SPEED DO_SET_HOME DO_LAND_START "
    "DO_TRIGGER_CONTROL DO_DIGICAM_CONTROL DO_MOUNT_CONFIGURE DO_MOUNT_CONTROL "
    "DO_GIMBAL_MANAGER_PITCHYAW IMAGE_START_CAPTURE IMAGE_STOP_CAPTURE VIDEO_START_CAPTURE "
    "VIDEO_STOP_CAPTURE DO_CONTROL_VIDEO DO_SET_CAM_TRIGG_DIST OBLIQUE_SURVEY "
    "DO_SET_CAM_TRIGG_INTERVAL SET_CAMERA_MODE SET_CAMERA_SOURCE DO_VTOL_TRANSITION NAV_DELAY "
    "NAV_RETURN_TO_LAUNCH DO_SET_ROI_LOCATION DO_SET_ROI_NONE CONDITION_DELAY "
    "CONDITION_DISTANCE DO_SET_ACTUATOR"
)
_PX4_KEEP: dict[int, tuple[bool, bool, bool, bool]] = {
    mav_cmd("NAV_WAYPOINT"): (True, True, False, True),
    mav_cmd("NAV_LOITER_UNLIM"): (False, False, True, True),
    mav_cmd("NAV_LOITER_TIME"): (True, True, True, True),
    mav_cmd("NAV_LAND"): (False, True, False, True),
    mav_cmd("NAV_TAKEOFF"): (False, False, False, True),
    mav_cmd("NAV_LOITER_TO_ALT"): (True, True, False, True),
    mav_cmd("NAV_VTOL_TAKEOFF"): (False, False, False, True),
    mav_cmd("NAV_VTOL_LAND"): (False, False, False, True),
    mav_cmd("NAV_FENCE_RETURN_POINT"): (False, False, False, False),
    mav_cmd("NAV_FENCE_POLYGON_VERTEX_INCLUSION"): (True, False, False, False),
    mav_cmd("NAV_FENCE_POLYGON_VERTEX_EXCLUSION"): (True, False, False, False),
    mav_cmd("NAV_FENCE_CIRCLE_INCLUSION"): (True, False, False, False),
    mav_cmd("NAV_FENCE_CIRCLE_EXCLUSION"): (True, False, False, False),
    mav_cmd("NAV_RALLY_POINT"): (False, False, False, False),
}
_PX4_YAW_P4 = _commands(
    "NAV_WAYPOINT NAV_LOITER_UNLIM NAV_LAND NAV_TAKEOFF NAV_VTOL_TAKEOFF NAV_VTOL_LAND"
)


def _px4(item: MissionItem) -> Stored:
    cmd = int(item.command)
    frame = int(item.frame)
    base = ["seq", "command", "mission_type", "frame", "autocontinue"]
    if frame == MAV_FRAME_MISSION:
        if cmd not in _PX4_MISSION_FRAME:
            raise NotStorable(
                f"item {item.seq}: PX4 does not accept {command_name(cmd)} in a mission",
                "MAV_MISSION_UNSUPPORTED",
            )
        p = [_f32(item.param1), _f32(item.param2), _f32(item.param3), _f32(item.param4)]
        if cmd == MAV_CMD_DO_JUMP:
            p[0], p[1] = float(_trunc_i32(p[0]) & 0xFFFF), float(_trunc_i32(p[1]) & 0xFFFF)
        out = replace(
            item,
            frame=MAV_FRAME_MISSION,
            current=0,
            param1=p[0],
            param2=p[1],
            param3=p[2],
            param4=p[3],
        )
        return Stored(out, tuple(base + ["param1", "param2", "param3", "param4", "x", "y", "z"]))
    if frame not in _PX4_GLOBAL:
        raise NotStorable(
            f"item {item.seq}: PX4 does not accept frame {frame}", "MAV_MISSION_UNSUPPORTED_FRAME"
        )
    keep = _PX4_KEEP.get(cmd)
    if keep is None:
        raise NotStorable(
            f"item {item.seq}: PX4 does not accept {command_name(cmd)} with a position",
            "MAV_MISSION_UNSUPPORTED",
        )
    params = []
    kept = base + ["x", "y", "z"]
    yaw: tuple[str, ...] = ()
    for i, (name, k) in enumerate(zip(("param1", "param2", "param3", "param4"), keep, strict=True)):
        v = _f32(getattr(item, name)) if k else 0.0
        if k and name == "param4" and cmd in _PX4_YAW_P4:
            v = v % 360.0 if math.isfinite(v) else v
            yaw = ("param4",)
        if k and cmd in _VERTEX and i == 0:
            v = float(int(_f32(v) + 0.5) & 0xFFFF)
        params.append(v)
        if k:
            kept.append(name)
    out_frame = MAV_FRAME_GLOBAL_RELATIVE_ALT_INT if frame in _RELATIVE else MAV_FRAME_GLOBAL_INT
    out = replace(
        item,
        frame=out_frame,
        current=0,
        param1=params[0],
        param2=params[1],
        param3=params[2],
        param4=params[3],
        z=_f32(item.z),
    )
    return Stored(out, tuple(kept), yaw)
