"""What a fake ArduCopter streams, and when: its telemetry messages and their schedule.

``TelemetryServer.build_message`` makes each message as ArduCopter fills it (HEARTBEAT,
SYS_STATUS, GLOBAL_POSITION_INT, ... from GCS_MAVLink / GCS_MAVLINK_Copter); the schedule
sends each at its period (wall seconds) on a fixed-rate timer, shedding all but the
heartbeat when the loop falls behind, and a ground station changes the periods with
SET_MESSAGE_INTERVAL or REQUEST_DATA_STREAM as it does on ArduPilot. The server reads the
vehicle through the small ``TelemetryHost`` contract.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Mapping
from typing import Any, Protocol

from .autopilot import MODE, Autopilot, Snapshot, VehicleParams
from .clock import SimClock
from .mavlink import mavlink
from .mission_server import MISSION, Item

# ArduCopter 4.5.7 official (major << 24 | minor << 16 | patch << 8 | FIRMWARE_VERSION_TYPE)
FLIGHT_SW_VERSION = (4 << 24) | (5 << 16) | (7 << 8) | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL
CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
_SHED_LATE_S = 0.15  # a stream tick this late (wall s) skips all but the heartbeat
_ID = {
    "HEARTBEAT": mavlink.MAVLINK_MSG_ID_HEARTBEAT,
    "GLOBAL_POSITION_INT": mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    "SYS_STATUS": mavlink.MAVLINK_MSG_ID_SYS_STATUS,
    "BATTERY_STATUS": mavlink.MAVLINK_MSG_ID_BATTERY_STATUS,
    "SYSTEM_TIME": mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
    "MISSION_CURRENT": mavlink.MAVLINK_MSG_ID_MISSION_CURRENT,
    "EXTENDED_SYS_STATE": mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    "HOME_POSITION": mavlink.MAVLINK_MSG_ID_HOME_POSITION,
    "AUTOPILOT_VERSION": mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
    "GPS_RAW_INT": mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
    "ATTITUDE": mavlink.MAVLINK_MSG_ID_ATTITUDE,
    "VFR_HUD": mavlink.MAVLINK_MSG_ID_VFR_HUD,
    "EKF_STATUS_REPORT": mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
}
_S = mavlink
# SYS_STATUS sensors as ArduCopter reports them (GCS_MAVLINK::update_sensor_status_flags,
# GCS_MAVLINK_Copter): IMU, compass, baro, GPS, the control loops, motors, RC, the fence,
# AHRS, logging, battery and the pre-arm check
_SENSORS_PRESENT = (
    _S.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | _S.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | _S.MAV_SYS_STATUS_SENSOR_3D_MAG
    | _S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | _S.MAV_SYS_STATUS_SENSOR_GPS
    | _S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | _S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | _S.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | _S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | _S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | _S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | _S.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
    | _S.MAV_SYS_STATUS_GEOFENCE
    | _S.MAV_SYS_STATUS_AHRS
    | _S.MAV_SYS_STATUS_LOGGING
    | _S.MAV_SYS_STATUS_SENSOR_BATTERY
    | _S.MAV_SYS_STATUS_PREARM_CHECK
)
# EKF_STATUS_REPORT flags of a healthy EKF3 with GPS (NavEKF3_core::send_status_report)
_EKF_OK = (
    _S.EKF_ATTITUDE
    | _S.EKF_VELOCITY_HORIZ
    | _S.EKF_VELOCITY_VERT
    | _S.EKF_POS_HORIZ_REL
    | _S.EKF_POS_HORIZ_ABS
    | _S.EKF_POS_VERT_ABS
    | _S.EKF_POS_VERT_AGL
    | _S.EKF_PRED_POS_HORIZ_REL
    | _S.EKF_PRED_POS_HORIZ_ABS
)
_PREARM_TEXT_S = 30.0  # ArduPilot repeats a failing pre-arm check every 30 s (disarmed)
_DATA_STREAMS = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "MISSION_CURRENT", "GPS_RAW_INT",
                                              "BATTERY_STATUS", "EXTENDED_SYS_STATE"),
    mavlink.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT",),
    mavlink.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
    mavlink.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
    mavlink.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME", "BATTERY_STATUS", "EKF_STATUS_REPORT"),
}  # fmt: skip


class TelemetryHost(Protocol):
    """What the telemetry server reads of its vehicle (``vehicle.Vehicle``)."""

    mav: Any
    loop: asyncio.AbstractEventLoop | None
    autopilot: Autopilot
    params: VehicleParams
    param_table: Mapping[str, float]
    clock: SimClock
    boot_s: float
    home: tuple[float, float, float]
    network: int
    sysid: int

    @property
    def down(self) -> bool: ...
    def snapshot(self) -> Snapshot: ...
    def mission(self, mission_type: int = MISSION) -> tuple[Item, ...]: ...
    def broadcast(self, msg: Any) -> None: ...
    def statustext(self, severity: int, text: str) -> None: ...
    def flush_outbox(self) -> None: ...


class TelemetryServer:
    """A vehicle's telemetry streams: ``streams`` 'default' (heartbeat 1 Hz, position at
    ``telemetry_hz``, status messages every few seconds) or 'heartbeat' (heartbeat only)."""

    def __init__(self, host: TelemetryHost, streams: str, telemetry_hz: float) -> None:
        if streams not in ("default", "heartbeat"):
            raise ValueError(f"streams is 'default' or 'heartbeat' (got {streams!r})")
        self.host = host
        self.streams = streams
        self.telemetry_hz = telemetry_hz
        self.heartbeats_sent = 0
        self.streams_shed = 0
        self._prearm_text_at = -1e9
        self._timer: Any = None
        self._intervals: dict[int, float] = {}
        self._next_due: dict[int, float] = {}

    # ---- the schedule --------------------------------------------------------------------
    def boot(self) -> None:
        """The periods a vehicle starts with (its ground station's changes forgotten)."""
        self._intervals = {_ID["HEARTBEAT"]: 1.0}
        if self.streams == "default":
            # periods in wall seconds; a ground station may change them
            # (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM) as it does on ArduPilot
            self._intervals.update(
                {
                    _ID["SYSTEM_TIME"]: 2.0,
                    _ID["SYS_STATUS"]: 2.0,
                    _ID["BATTERY_STATUS"]: 5.0,
                    _ID["MISSION_CURRENT"]: 2.0,
                    _ID["EXTENDED_SYS_STATE"]: 2.0,
                    _ID["GPS_RAW_INT"]: 2.0,
                    _ID["ATTITUDE"]: 2.0,
                    _ID["VFR_HUD"]: 2.0,
                    _ID["EKF_STATUS_REPORT"]: 5.0,
                    _ID["HOME_POSITION"]: 10.0,
                }
            )
            if self.telemetry_hz > 0:
                self._intervals[_ID["GLOBAL_POSITION_INT"]] = 1.0 / self.telemetry_hz
        self._next_due = {}

    def start(self, at: float) -> None:
        """Every stream first due at loop time ``at``, then at its period."""
        self._next_due = {mid: at for mid in self._intervals}
        self._schedule()

    def close(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
        self._timer = None

    def set_message_interval(self, msgid: int, interval_us: float) -> bool:
        if msgid not in _ID.values() or msgid == _ID["HEARTBEAT"]:
            return False
        if interval_us < 0:
            self._intervals.pop(msgid, None)
        else:
            period = 1.0 if interval_us == 0 else interval_us / 1e6
            self._intervals[msgid] = max(0.02, period)
            loop = self.host.loop
            assert loop is not None
            self._next_due[msgid] = loop.time()
        self._schedule()
        return True

    def request_data_stream(self, stream_id: int, rate_hz: int, start: int) -> None:
        """REQUEST_DATA_STREAM (what MAVProxy and QGC send ArduPilot): a stream's rate."""
        if stream_id == mavlink.MAV_DATA_STREAM_ALL:
            names = {n for group in _DATA_STREAMS.values() for n in group}
        else:
            names = set(_DATA_STREAMS.get(stream_id, ()))
        for name in names:
            us = -1.0 if not start or rate_hz <= 0 else 1e6 / rate_hz
            self.set_message_interval(_ID[name], us)

    def _schedule(self) -> None:
        loop = self.host.loop
        if loop is None:
            return
        if self._timer is not None:
            self._timer.cancel()
        due = [self._next_due.get(m, loop.time()) for m in self._intervals]
        if not due:
            return
        self._timer = loop.call_at(min(due), self._tick)

    def _tick(self) -> None:
        host = self.host
        loop = host.loop
        assert loop is not None
        self._timer = None
        now = loop.time()
        snap: Snapshot | None = None
        hb = _ID["HEARTBEAT"]
        for msgid, period in list(self._intervals.items()):
            due = self._next_due.get(msgid, now)
            if due > now + 1e-4:
                continue
            # fixed-rate schedule without drift, but never a burst after a stall
            nxt = due + period
            self._next_due[msgid] = nxt if nxt > now else now + period
            if host.down:
                continue
            if msgid != hb and now - due > _SHED_LATE_S:
                # the loop is behind (a loaded machine): shed telemetry, keep heartbeats,
                # as ArduPilot slows its streams when the link cannot keep up
                self.streams_shed += 1
                continue
            if snap is None and msgid != _ID["HEARTBEAT"]:
                snap = host.snapshot()
            msg = self.build_message(msgid, snap)
            if msg is not None:
                host.broadcast(msg)
                if msgid == _ID["HEARTBEAT"]:
                    self.heartbeats_sent += 1
                    self._prearm_text(now)
        host.flush_outbox()
        self._schedule()

    def _prearm_text(self, now: float) -> None:
        """A failing pre-arm check is announced every 30 s while disarmed (AP_Arming)."""
        if now - self._prearm_text_at < _PREARM_TEXT_S:
            return
        problem = self.prearm_failure()
        if problem is not None:
            self._prearm_text_at = now
            self.host.statustext(mavlink.MAV_SEVERITY_CRITICAL, problem)

    def prearm_failure(self, snap: Snapshot | None = None) -> str | None:
        """The first failing pre-arm check in ArduPilot's words, None when armable."""
        if self.host.autopilot.armed:
            return None
        snap = snap or self.host.snapshot()
        if snap.battery_remaining_pct < 5.0:
            return "PreArm: Battery below minimum"
        return None

    # ---- the messages --------------------------------------------------------------------
    def autopilot_version(self) -> Any:
        host = self.host
        uid = (host.network << 8) | host.sysid
        return host.mav.autopilot_version_encode(
            CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0,
            [0] * 8, [0] * 8, [0] * 8, 0x1209, 0x5740, uid,
        )  # fmt: skip

    def build_message(self, msgid: int, snap: Snapshot | None = None) -> Any:
        """The message ``msgid`` as the vehicle would send it now (None if not offered).

        Parameters
        ----------
        msgid : the MAVLink message id (HEARTBEAT, GLOBAL_POSITION_INT, SYS_STATUS,
            BATTERY_STATUS, SYSTEM_TIME, MISSION_CURRENT, EXTENDED_SYS_STATE, GPS_RAW_INT,
            ATTITUDE, VFR_HUD, EKF_STATUS_REPORT, HOME_POSITION or AUTOPILOT_VERSION).
        snap : the vehicle's state to report (None: taken now); one snapshot serves every
            message of a stream tick.

        Returns
        -------
        The pymavlink message, its fields in ArduPilot's units; None for another id.
        """
        host = self.host
        mav = host.mav
        ap = host.autopilot
        if msgid == _ID["HEARTBEAT"]:
            base = (
                mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
            )
            if ap.custom_mode in (MODE["AUTO"], MODE["GUIDED"], MODE["RTL"], MODE["LAND"]):
                base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
            if ap.custom_mode == MODE["AUTO"]:
                base |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED
            if ap.armed:
                base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            status = mavlink.MAV_STATE_ACTIVE if ap.armed else mavlink.MAV_STATE_STANDBY
            return mav.heartbeat_encode(
                mavlink.MAV_TYPE_QUADROTOR,
                mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                base,
                ap.custom_mode,
                status,
            )
        if msgid == _ID["AUTOPILOT_VERSION"]:
            return self.autopilot_version()
        snap = snap or host.snapshot()
        clock = host.clock
        boot_ms = int(max(0.0, snap.t_s - host.boot_s) * 1000) & 0xFFFFFFFF
        if msgid == _ID["GLOBAL_POSITION_INT"]:
            v = snap.velocity_enu
            return mav.global_position_int_encode(
                boot_ms,
                round(snap.lat_deg * 1e7),
                round(snap.lon_deg * 1e7),
                round(snap.alt_amsl_m * 1000),
                round(snap.alt_rel_m * 1000),
                round(v[1] * 100),
                round(v[0] * 100),
                round(-v[2] * 100),
                round(snap.heading_deg * 100) % 36000,
            )
        if msgid == _ID["SYSTEM_TIME"]:
            return mav.system_time_encode(int(clock.to_utc_s(snap.t_s) * 1e6), boot_ms)
        if msgid == _ID["SYS_STATUS"]:
            present = _SENSORS_PRESENT
            enabled = present
            if not host.param_table["FENCE_ENABLE"]:
                enabled &= ~mavlink.MAV_SYS_STATUS_GEOFENCE
            health = present  # no fence breach: the fence bit is healthy
            if self.prearm_failure(snap) is not None:
                health &= ~mavlink.MAV_SYS_STATUS_PREARM_CHECK
            return mav.sys_status_encode(
                present, enabled, health, 200,
                round(snap.battery_voltage_v * 1000), round(snap.current_a * 100),
                round(snap.battery_remaining_pct), 0, 0, 0, 0, 0, 0,
            )  # fmt: skip
        if msgid == _ID["BATTERY_STATUS"]:
            cells = host.params.battery_cells
            cell_mv = round(snap.battery_voltage_v * 1000 / cells)
            volts = [cell_mv] * cells + [65535] * (10 - cells)
            used = round(ap._battery_used_mah)
            return mav.battery_status_encode(
                0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, 32767,
                volts, round(snap.current_a * 100), used, -1, round(snap.battery_remaining_pct),
            )  # fmt: skip
        if msgid == _ID["MISSION_CURRENT"]:
            items = host.mission(MISSION)
            if len(items) == 0:
                total, state = 65535, mavlink.MISSION_STATE_NO_MISSION
            else:
                total = max(0, len(items) - 1)
                if snap.mission_running:
                    state = mavlink.MISSION_STATE_ACTIVE
                elif snap.mission_current >= len(items) - 1 and ap.reached:
                    state = mavlink.MISSION_STATE_COMPLETE
                else:
                    state = mavlink.MISSION_STATE_NOT_STARTED
            mode = 1 if ap.custom_mode == MODE["AUTO"] else 0
            return mav.mission_current_encode(snap.mission_current, total, state, mode)
        if msgid == _ID["EXTENDED_SYS_STATE"]:
            landed = (
                mavlink.MAV_LANDED_STATE_ON_GROUND
                if snap.landed
                else mavlink.MAV_LANDED_STATE_IN_AIR
            )
            return mav.extended_sys_state_encode(mavlink.MAV_VTOL_STATE_UNDEFINED, landed)
        if msgid == _ID["GPS_RAW_INT"]:
            v = snap.velocity_enu
            return mav.gps_raw_int_encode(
                int(clock.to_utc_s(snap.t_s) * 1e6) & 0xFFFFFFFFFFFFFFFF,
                mavlink.GPS_FIX_TYPE_3D_FIX,
                round(snap.lat_deg * 1e7), round(snap.lon_deg * 1e7),
                round(snap.alt_amsl_m * 1000), 70, 90,
                round(math.hypot(v[0], v[1]) * 100), round(snap.heading_deg * 100) % 36000, 12,
            )  # fmt: skip
        if msgid == _ID["ATTITUDE"]:
            yaw = math.radians(snap.heading_deg)
            yaw = yaw - 2 * math.pi if yaw > math.pi else yaw
            return mav.attitude_encode(boot_ms, 0.0, 0.0, yaw, 0.0, 0.0, 0.0)
        if msgid == _ID["VFR_HUD"]:
            v = snap.velocity_enu
            ground = math.hypot(v[0], v[1])
            throttle = 0 if not snap.armed else (35 if not snap.landed else 10)
            return mav.vfr_hud_encode(
                ground, ground, round(snap.heading_deg) % 360, throttle,
                snap.alt_amsl_m, float(v[2]),
            )  # fmt: skip
        if msgid == _ID["EKF_STATUS_REPORT"]:
            return mav.ekf_status_report_encode(_EKF_OK, 0.02, 0.03, 0.02, 0.05, 0.0, 0.0)
        if msgid == _ID["HOME_POSITION"]:
            lat, lon, alt = host.home
            return mav.home_position_encode(
                round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
                0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                int(clock.to_utc_s(snap.t_s) * 1e6),
            )  # fmt: skip
        return None
