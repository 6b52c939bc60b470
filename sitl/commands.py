"""COMMAND_LONG / COMMAND_INT / SET_MODE handling of a fake vehicle, each with COMMAND_ACK.

The handlers reach the vehicle through ``CommandHost``, the little of it a command needs.
"""

from __future__ import annotations

from typing import Any, Protocol

from .autopilot import Autopilot
from .mavlink import mavlink
from .telemetry_server import TelemetryServer

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
FAILED = mavlink.MAV_RESULT_FAILED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED

_FORCE_MAGIC = 21196  # ArduPilot's "force" value of param2 for arm/disarm


class CommandHost(Protocol):
    """What the command handlers need from their vehicle (``vehicle.Vehicle``)."""

    mav: Any
    autopilot: Autopilot
    telemetry: TelemetryServer

    def now_s(self) -> float: ...
    def send(self, msg: Any, addr: tuple[str, int] | None = None) -> None: ...
    def statustext(self, severity: int, text: str) -> None: ...
    def after_command(self) -> None: ...
    def reboot(self, downtime_s: float = 1.0, keep_mission: bool = False) -> None: ...


def _params(msg: Any) -> tuple[float, float, float, float, float, float, float]:
    """p1..p7 of a COMMAND_LONG, or of a COMMAND_INT (x, y as degrees for global frames)."""
    if msg.get_type() == "COMMAND_INT":
        return (msg.param1, msg.param2, msg.param3, msg.param4, msg.x * 1e-7, msg.y * 1e-7, msg.z)
    return (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)


def handle_command(vehicle: CommandHost, msg: Any, addr: Any) -> None:
    """Run one COMMAND_LONG/COMMAND_INT and answer with a COMMAND_ACK to its sender."""
    cmd = msg.command
    p = _params(msg)
    result, after = _run(vehicle, cmd, p, msg, addr)
    ack = vehicle.mav.command_ack_encode(
        cmd, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
    )
    vehicle.send(ack, addr)
    if after is not None:
        after()
    vehicle.after_command()


def handle_set_mode(vehicle: CommandHost, msg: Any, addr: Any) -> None:
    """SET_MODE message: ArduPilot answers it with a COMMAND_ACK whose command is 11."""
    result = _set_mode(vehicle, msg.base_mode, msg.custom_mode)
    ack = vehicle.mav.command_ack_encode(
        mavlink.MAVLINK_MSG_ID_SET_MODE, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
    )
    vehicle.send(ack, addr)
    vehicle.after_command()


def _set_mode(vehicle: CommandHost, base_mode: float, custom_mode: float) -> int:
    if not int(base_mode) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return UNSUPPORTED
    problem = vehicle.autopilot.set_mode(vehicle.now_s(), int(custom_mode))
    if problem is not None:
        vehicle.statustext(mavlink.MAV_SEVERITY_WARNING, problem)
        return FAILED
    return ACCEPTED


def _result(vehicle: CommandHost, problem: str | None) -> int:
    if problem is None:
        return ACCEPTED
    vehicle.statustext(mavlink.MAV_SEVERITY_WARNING, problem)
    return FAILED


def _run(
    vehicle: CommandHost, cmd: int, p: tuple[float, ...], msg: Any, addr: Any
) -> tuple[int, Any]:
    """(MAV_RESULT, an action to run after the ACK is sent or None)."""
    ap = vehicle.autopilot
    t = vehicle.now_s()
    if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
        force = int(p[1]) == _FORCE_MAGIC
        if p[0] == 1:
            return _result(vehicle, ap.arm(t, force=force)), None
        if p[0] == 0:
            return _result(vehicle, ap.disarm(t, force=force)), None
        return mavlink.MAV_RESULT_DENIED, None
    if cmd == mavlink.MAV_CMD_DO_SET_MODE:
        return _set_mode(vehicle, p[0], p[1]), None
    if cmd == mavlink.MAV_CMD_MISSION_START:
        return _result(vehicle, ap.mission_start(t, int(p[0]))), None
    if cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
        return _result(vehicle, ap.takeoff(t, float(p[6]))), None
    if cmd == mavlink.MAV_CMD_NAV_LAND:
        return _result(vehicle, ap.land(t)), None
    if cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return _result(vehicle, ap.rtl(t)), None
    if cmd == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
        problem = ap.set_current(t, int(p[0]))
        return _result(vehicle, problem), None
    if cmd == mavlink.MAV_CMD_DO_CHANGE_SPEED:
        ap.change_speed(t, int(p[0]), float(p[1]))
        return ACCEPTED, None
    if cmd == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        if int(p[0]) != 1:
            return ACCEPTED, None
        return ACCEPTED, lambda: vehicle.send(vehicle.telemetry.autopilot_version(), addr)
    if cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
        built = vehicle.telemetry.build_message(int(p[0]))
        if built is None:
            return FAILED, None
        return ACCEPTED, lambda: vehicle.send(built, addr)
    if cmd == mavlink.MAV_CMD_GET_HOME_POSITION:
        return ACCEPTED, lambda: vehicle.send(vehicle.telemetry.build_message(242), addr)
    if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
        ok = vehicle.telemetry.set_message_interval(int(p[0]), float(p[1]))
        return (ACCEPTED if ok else FAILED), None
    if cmd == mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
        if int(p[0]) != 1:
            return UNSUPPORTED, None
        if ap.armed:
            return FAILED, None
        return ACCEPTED, lambda: vehicle.reboot(downtime_s=1.0, keep_mission=False)
    return UNSUPPORTED, None


__all__ = ["CommandHost", "handle_command", "handle_set_mode"]
