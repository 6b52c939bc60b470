"""One fake ArduCopter on a UDP socket bound to 127.0.0.1 (MAVLink 2, pymavlink).

The vehicle sends its streams to its ground address (127.0.0.1:(base_port + network)) and to
whoever wrote to it recently, and answers every request at the address it came from.
It runs inside an asyncio loop (the fleet's); the public methods may be called from any
thread: they hop onto the loop and wait for the result.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import ipaddress
import math
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import replace as dataclass_replace
from typing import Any

from .autopilot import MODE, Autopilot, Snapshot, VehicleParams
from .clock import SimClock
from .commands import handle_command, handle_set_mode
from .faults import Faults
from .mavlink import mavlink, mcrf4xx
from .mission_server import MISSION, Item, MissionServer, MissionSettings
from .params import FLIGHT, ParamTable, param_name
from .storage import decode, home_record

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
_SIGNING_EPOCH_S = 1420070400  # 2015-01-01, MAVLink 2 signing timestamps count 10 us from it
_PEER_TTL_S = 30.0
_SHED_LATE_S = 0.15  # a stream tick this late (wall s) skips all but the heartbeat
_UNSIGNED_ALLOWED = {mavlink.MAVLINK_MSG_ID_RADIO_STATUS}  # as ArduPilot accepts unsigned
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
_PARAM_BATCH = 25  # PARAM_VALUEs per loop turn while streaming the table
_PREARM_TEXT_S = 30.0  # ArduPilot repeats a failing pre-arm check every 30 s (disarmed)
_TARGETED = ("target_system",)
# msgid -> (crc_extra, payload struct, fields in wire order): the messages ``Vehicle.pack``
# frames without pymavlink (no array or text fields)
_FAST_PACK: dict[int, tuple[int, Any, tuple[str, ...]]] = {
    c.id: (c.crc_extra, c.unpacker, tuple(c.ordered_fieldnames))
    for c in (
        mavlink.MAVLink_heartbeat_message,
        mavlink.MAVLink_mission_request_message,
        mavlink.MAVLink_mission_request_int_message,
        mavlink.MAVLink_mission_item_int_message,
        mavlink.MAVLink_mission_item_message,
        mavlink.MAVLink_mission_ack_message,
        mavlink.MAVLink_mission_count_message,
    )
}


def check_loopback(host: str) -> str:
    """``host`` if it is a loopback address; the fake fleet never binds anything else."""
    try:
        ok = ipaddress.ip_address(host).is_loopback
    except ValueError:
        ok = False
    if not ok:
        raise ValueError(
            f"sitl binds loopback addresses only (127.0.0.0/8, ::1), not {host!r}; use 127.0.0.1"
        )
    return host


def signing_key_from_hex(text: str) -> bytes:
    """32-byte key from 64 hex digits (the signing key file format)."""
    digits = text.strip()
    try:
        key = bytes.fromhex(digits)
    except ValueError:
        key = b""
    if len(key) != 32:
        raise ValueError(
            "a MAVLink 2 signing key is 64 hex digits (32 bytes); "
            f"got {len(digits)} characters that do not make one"
        )
    return key


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, vehicle: Vehicle) -> None:
        self.vehicle = vehicle

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.vehicle._datagram(data, addr)

    def error_received(self, exc: Exception) -> None:  # ICMP port unreachable etc.
        self.vehicle.send_errors += 1


class Vehicle:
    """A fake ArduCopter: heartbeats, mission protocol, commands, flight and telemetry."""

    def __init__(
        self,
        sysid: int,
        home: tuple[float, float, float],
        clock: SimClock,
        *,
        network: int = 0,
        ground: tuple[str, int] = ("127.0.0.1", 14550),
        host: str = "127.0.0.1",
        params: VehicleParams | None = None,
        faults: Faults | None = None,
        signing_key: bytes | None = None,
        mission_settings: MissionSettings | None = None,
        telemetry_hz: float = 2.0,
        streams: str = "default",
        drone_id: int | None = None,
        compid: int = 1,
    ) -> None:
        if not 1 <= sysid <= 255:
            raise ValueError(f"sysid must be 1..255 (got {sysid})")
        self.sysid = sysid
        self.compid = compid
        self.network = network
        self.drone_id = drone_id
        self.home = (float(home[0]), float(home[1]), float(home[2]))
        self.clock = clock
        self.host = check_loopback(host)
        self.ground = (check_loopback(ground[0]), int(ground[1]))
        self.params = params or VehicleParams()
        self.param_table = ParamTable(self._table_overrides(self.params))
        self.param_table.force("SYSID_THISMAV", sysid)
        self._param_stream: Any = None
        self._prearm_text_at = -1e9
        self.faults = faults or Faults()
        self.signing_key = signing_key
        self.mission_settings = mission_settings or MissionSettings()
        if streams not in ("default", "heartbeat"):
            raise ValueError(f"streams is 'default' or 'heartbeat' (got {streams!r})")
        self.telemetry_hz = telemetry_hz
        self.streams = streams
        self.loop: asyncio.AbstractEventLoop | None = None
        self.transport: asyncio.DatagramTransport | None = None
        self.port = 0
        self.peers: dict[tuple[str, int], float] = {}
        self.rejected_unsigned = 0
        self.received = 0
        self.sent = 0
        self.send_errors = 0
        self.heartbeats_sent = 0
        self.streams_shed = 0
        self.reboots = 0
        self._down_until = 0.0
        self._stream_timer: Any = None
        self._event_timer: Any = None
        self._event_at: float | None = None
        self._intervals: dict[int, float] = {}
        self._next_due: dict[int, float] = {}
        self._boot()

    # ---- lifecycle -----------------------------------------------------------------------
    def _boot(self) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
        self.mav.robust_parsing = True
        if self.signing_key is not None:
            self.mav.signing.secret_key = self.signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 0
            self.mav.signing.timestamp = int((time.time() - _SIGNING_EPOCH_S) * 100_000)
            self.mav.signing.allow_unsigned_callback = lambda _mav, msgid: (
                msgid in _UNSIGNED_ALLOWED
            )
        if not hasattr(self, "missions"):
            self.missions = MissionServer(self, self.mission_settings)
        self.boot_s = self.clock.now_s()
        self.autopilot = Autopilot(
            self.home,
            self.params,
            lambda: self.missions.items[MISSION],
            self.clock.to_utc_s,
            t_s=self.boot_s,
            param_table=self.param_table,  # the flight reads it when it starts
        )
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

    async def start(self, loop: asyncio.AbstractEventLoop, phase_s: float = 0.0) -> None:
        """Bind the socket (127.0.0.1, ephemeral port) and start the streams."""
        await self.bind(loop)
        self.start_streams(phase_s)

    async def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        self.loop = loop
        transport, _ = await loop.create_datagram_endpoint(
            lambda: _Protocol(self), local_addr=(self.host, 0)
        )
        self.transport = transport  # type: ignore[assignment]
        self.port = transport.get_extra_info("sockname")[1]

    def start_streams(self, phase_s: float = 0.0) -> None:
        assert self.loop is not None
        now = self.loop.time()
        self._next_due = {mid: now + phase_s for mid in self._intervals}
        self._schedule_streams()

    def close(self) -> None:
        for timer in (self._stream_timer, self._event_timer):
            if timer is not None:
                timer.cancel()
        self._stream_timer = self._event_timer = None
        if self.transport is not None:
            self.transport.close()
            self.transport = None

    @property
    def address(self) -> tuple[str, int]:
        return (self.host, self.port)

    # ---- time ----------------------------------------------------------------------------
    def now_s(self) -> float:
        """Simulated seconds since the clock's start UTC."""
        return self.clock.now_s()

    def wall_time(self) -> float:
        assert self.loop is not None
        return self.loop.time()

    def call_later(self, delay_s: float, fn: Callable[[], None]) -> Any:
        assert self.loop is not None
        return self.loop.call_later(delay_s, fn)

    # ---- link ----------------------------------------------------------------------------
    @property
    def down(self) -> bool:
        if self.faults.dead:
            return True
        return (
            self._down_until > 0.0 and self.loop is not None and self.loop.time() < self._down_until
        )

    def _datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.down or self.faults.drop():
            return
        if self.faults.latency_s > 0:
            self.call_later(self.faults.latency_s, lambda: self._receive(data, addr))
        else:
            self._receive(data, addr)

    def _receive(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.down:
            return
        msgs = self._packets(data)
        if msgs is None:
            msgs = self._parse_stream(data)
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                if "signature" in str(getattr(msg, "reason", "")).lower():
                    self.rejected_unsigned += 1
                continue
            self.received += 1
            self.peers[addr] = self.wall_time()
            self._dispatch(msg, addr)

    def _packets(self, data: bytes) -> list[Any] | None:
        """The messages of a datagram of whole MAVLink packets, each decoded on its own
        (``MAVLink.decode``: CRC, signature and the signing rules, as the byte-stream parser
        applies them, without its per-byte buffering); a packet that fails becomes BAD_DATA
        as the robust parser makes it. None: not framed packet after packet (the parser
        then reads it, resynchronising on garbage as it does)."""
        mav = self.mav
        out: list[Any] = []
        n = len(data)
        i = 0
        while i < n:
            magic = data[i]
            if magic == 0xFD:
                if i + 10 > n:
                    return None
                flags = data[i + 2]
                size = 12 + data[i + 1] + (13 if flags & 0x01 else 0)
            elif magic == 0xFE:
                if i + 6 > n:
                    return None
                flags = 0
                size = 8 + data[i + 1]
            else:
                return None
            if i + size > n:
                return None
            packet = bytearray(data[i : i + size])
            i += size
            mav.total_bytes_received += size
            mav.total_packets_received += 1
            if flags & ~0x01:
                out.append(mavlink.MAVLink_bad_data(packet, "invalid incompat_flags"))
                continue
            try:
                out.append(mav.decode(packet))
            except mavlink.MAVError as exc:
                mav.total_receive_errors += 1
                out.append(mavlink.MAVLink_bad_data(packet, exc.message))
            except (struct.error, IndexError) as exc:
                mav.total_receive_errors += 1
                out.append(mavlink.MAVLink_bad_data(packet, str(exc)))
        return out

    def _parse_stream(self, data: bytes) -> list[Any]:
        try:
            msgs = self.mav.parse_buffer(data) or []
        except mavlink.MAVError:
            msgs = []
        # a datagram holds whole packets: never let a torn one poison the next datagram
        self.mav.buf = bytearray()
        self.mav.buf_index = 0
        self.mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        return msgs

    def _for_me(self, msg: Any) -> bool:
        ts = getattr(msg, "target_system", 0)
        if ts not in (0, self.sysid):
            return False
        tc = getattr(msg, "target_component", 0)
        return tc in (0, self.compid)

    def _dispatch(self, msg: Any, addr: tuple[str, int]) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            return
        if not self._for_me(msg):
            return
        if self.missions.handle(msg, addr):
            return
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            handle_command(self, msg, addr)
        elif kind == "SET_MODE":
            handle_set_mode(self, msg, addr)
        elif kind == "REQUEST_DATA_STREAM":
            self._request_data_stream(msg.req_stream_id, msg.req_message_rate, msg.start_stop)
        elif kind in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            self._param_message(kind, msg, addr)
        elif kind == "TIMESYNC":
            if msg.tc1 == 0:
                now_ns = int(time.monotonic() * 1e9)
                self.send(self.mav.timesync_encode(now_ns, msg.ts1), addr)

    def send(self, msg: Any, addr: tuple[str, int] | None = None) -> None:
        """Send ``msg`` to ``addr`` (None: to the ground and every recent peer)."""
        if self.down or self.transport is None:
            return
        buf = self.pack(msg)
        self.mav.seq = (self.mav.seq + 1) % 256
        targets = [addr] if addr is not None else self._stream_targets()
        for target in targets:
            self._emit(buf, target)

    def pack(self, msg: Any) -> bytes:
        """``msg`` framed with the next sequence number, as ``msg.pack(self.mav)`` frames it.

        The mission protocol's messages and the heartbeat of an unsigned vehicle are framed
        here (struct payload, trailing zeros cut, CRC in C): pymavlink's generic framing
        costs several times as much. Signed vehicles and other messages go to pymavlink."""
        mav = self.mav
        msgid = type(msg).id  # not msg.id: a field of that name (STATUSTEXT's) shadows it
        spec = _FAST_PACK.get(msgid)
        if spec is None or mav.signing.sign_outgoing:
            return bytes(msg.pack(mav))
        crc_extra, unpacker, fields = spec
        payload = unpacker.pack(*[getattr(msg, f) for f in fields])
        n = len(payload)
        while n > 1 and payload[n - 1] == 0:
            n -= 1
        body = (
            bytes(
                (
                    0xFD,
                    n,
                    0,
                    0,
                    mav.seq,
                    mav.srcSystem,
                    mav.srcComponent,
                    msgid & 0xFF,
                    (msgid >> 8) & 0xFF,
                    msgid >> 16,
                )
            )
            + payload[:n]
        )
        crc = mcrf4xx(body[1:] + bytes((crc_extra,)))
        return body + bytes((crc & 0xFF, crc >> 8))

    def broadcast(self, msg: Any) -> None:
        self.send(msg, None)

    def _stream_targets(self) -> list[tuple[str, int]]:
        now = self.wall_time()
        targets = [self.ground]
        for peer, seen in list(self.peers.items()):
            if now - seen > _PEER_TTL_S:
                del self.peers[peer]
            elif peer != self.ground:
                targets.append(peer)
        return targets

    def _emit(self, buf: bytes, addr: tuple[str, int]) -> None:
        if self.faults.drop():
            return
        if self.faults.latency_s > 0:
            self.call_later(self.faults.latency_s, lambda: self._sendto(buf, addr))
        else:
            self._sendto(buf, addr)

    def _sendto(self, buf: bytes, addr: tuple[str, int]) -> None:
        if self.transport is None or self.down:
            return
        self.transport.sendto(buf, addr)
        self.sent += 1

    def statustext(self, severity: int, text: str) -> None:
        self.broadcast(self.mav.statustext_encode(severity, text.encode()[:50]))

    # ---- hooks for the mission server ----------------------------------------------------
    def replace_refused(self, mission_type: int) -> str | None:
        """Why MISSION_CLEAR_ALL is refused now (AP_Mission::clear: while the mission runs)."""
        if mission_type == MISSION and self.autopilot.mission_running:
            return "mission running"
        return None

    def home_item(self) -> Item:
        """Seq 0 as ArduPilot returns it: home as the vehicle holds it (AHRS home)."""
        lat, lon, alt = self.home
        frame, p, x, y, z = decode(home_record(lat, lon, alt))
        return Item(0, frame, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, *p, x, y, z, MISSION)

    def current_seq(self) -> int:
        return int(self.autopilot.current_seq)

    def mission_changed(self, mission_type: int) -> None:
        if mission_type == MISSION:
            self.param_table.force("MIS_TOTAL", len(self.missions.items[MISSION]))
            self.autopilot.mission_changed(self.now_s())
            self._flush()

    def set_current(self, seq: int) -> str | None:
        problem = self.autopilot.set_current(self.now_s(), seq)
        self._flush()
        self._schedule_event()
        return problem

    # ---- telemetry -----------------------------------------------------------------------
    def set_message_interval(self, msgid: int, interval_us: float) -> bool:
        if msgid not in _ID.values() or msgid == _ID["HEARTBEAT"]:
            return False
        if interval_us < 0:
            self._intervals.pop(msgid, None)
        else:
            period = 1.0 if interval_us == 0 else interval_us / 1e6
            self._intervals[msgid] = max(0.02, period)
            assert self.loop is not None
            self._next_due[msgid] = self.loop.time()
        self._schedule_streams()
        return True

    _DATA_STREAMS = {
        mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "MISSION_CURRENT", "GPS_RAW_INT",
                                                  "BATTERY_STATUS", "EXTENDED_SYS_STATE"),
        mavlink.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT",),
        mavlink.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
        mavlink.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
        mavlink.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME", "BATTERY_STATUS", "EKF_STATUS_REPORT"),
    }  # fmt: skip

    def _request_data_stream(self, stream_id: int, rate_hz: int, start: int) -> None:
        """REQUEST_DATA_STREAM (what MAVProxy and QGC send ArduPilot): a stream's rate."""
        if stream_id == mavlink.MAV_DATA_STREAM_ALL:
            names = {n for group in self._DATA_STREAMS.values() for n in group}
        else:
            names = set(self._DATA_STREAMS.get(stream_id, ()))
        for name in names:
            us = -1.0 if not start or rate_hz <= 0 else 1e6 / rate_hz
            self.set_message_interval(_ID[name], us)

    def _schedule_streams(self) -> None:
        if self.loop is None:
            return
        if self._stream_timer is not None:
            self._stream_timer.cancel()
        due = [self._next_due.get(m, self.loop.time()) for m in self._intervals]
        if not due:
            return
        self._stream_timer = self.loop.call_at(min(due), self._stream_tick)

    def _stream_tick(self) -> None:
        assert self.loop is not None
        self._stream_timer = None
        now = self.loop.time()
        snap: Snapshot | None = None
        hb = _ID["HEARTBEAT"]
        for msgid, period in list(self._intervals.items()):
            due = self._next_due.get(msgid, now)
            if due > now + 1e-4:
                continue
            # fixed-rate schedule without drift, but never a burst after a stall
            nxt = due + period
            self._next_due[msgid] = nxt if nxt > now else now + period
            if self.down:
                continue
            if msgid != hb and now - due > _SHED_LATE_S:
                # the loop is behind (a loaded machine): shed telemetry, keep heartbeats,
                # as ArduPilot slows its streams when the link cannot keep up
                self.streams_shed += 1
                continue
            if snap is None and msgid != _ID["HEARTBEAT"]:
                snap = self.snapshot()
            msg = self.build_message(msgid, snap)
            if msg is not None:
                self.broadcast(msg)
                if msgid == _ID["HEARTBEAT"]:
                    self.heartbeats_sent += 1
                    self._prearm_text(now)
        self._flush()
        self._schedule_streams()

    def _prearm_text(self, now: float) -> None:
        """A failing pre-arm check is announced every 30 s while disarmed (AP_Arming)."""
        if now - self._prearm_text_at < _PREARM_TEXT_S:
            return
        problem = self.prearm_failure()
        if problem is not None:
            self._prearm_text_at = now
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, problem)

    def snapshot(self) -> Snapshot:
        return self.autopilot.snapshot(self.now_s())

    def build_message(self, msgid: int, snap: Snapshot | None = None) -> Any:
        """The message ``msgid`` as the vehicle would send it now (None if not offered)."""
        mav = self.mav
        ap = self.autopilot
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
        snap = snap or self.snapshot()
        boot_ms = int(max(0.0, snap.t_s - self.boot_s) * 1000) & 0xFFFFFFFF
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
            return mav.system_time_encode(int(self.clock.to_utc_s(snap.t_s) * 1e6), boot_ms)
        if msgid == _ID["SYS_STATUS"]:
            present = _SENSORS_PRESENT
            enabled = present
            if not self.param_table["FENCE_ENABLE"]:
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
            cells = self.params.battery_cells
            cell_mv = round(snap.battery_voltage_v * 1000 / cells)
            volts = [cell_mv] * cells + [65535] * (10 - cells)
            used = round(self.autopilot._battery_used_mah)
            return mav.battery_status_encode(
                0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, 32767,
                volts, round(snap.current_a * 100), used, -1, round(snap.battery_remaining_pct),
            )  # fmt: skip
        if msgid == _ID["MISSION_CURRENT"]:
            items = self.missions.items[MISSION]
            if len(items) == 0:
                total, state = 65535, mavlink.MISSION_STATE_NO_MISSION
            else:
                total = max(0, len(items) - 1)
                if snap.mission_running:
                    state = mavlink.MISSION_STATE_ACTIVE
                elif snap.mission_current >= len(items) - 1 and self.autopilot.reached:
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
                int(self.clock.to_utc_s(snap.t_s) * 1e6) & 0xFFFFFFFFFFFFFFFF,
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
            lat, lon, alt = self.home
            return mav.home_position_encode(
                round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
                0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                int(self.clock.to_utc_s(snap.t_s) * 1e6),
            )  # fmt: skip
        return None

    # ---- parameters (GCS_MAVLink/GCS_Param.cpp) --------------------------------------
    @staticmethod
    def _table_overrides(p: VehicleParams) -> dict[str, float]:
        """The parameter values a VehicleParams stands for (ArduPilot names and units)."""
        values = {
            "AUTO_OPTIONS": 1 if p.arm_in_auto else 0,
            "BATT_CAPACITY": round(p.battery_capacity_mah),
        }
        values.update(dict(p.parameters))
        return values

    def _apply_flight_params(self) -> None:
        """A PARAM_SET reaches the vehicle at once: arming in AUTO and the battery here; the
        flight reads the table itself each time it starts (AUTO, LAND, RTL, takeoff)."""
        t = self.param_table
        self.params = dataclass_replace(
            self.params,
            arm_in_auto=bool(int(t["AUTO_OPTIONS"]) & 1),
            battery_capacity_mah=max(1.0, t["BATT_CAPACITY"]),
        )
        self.autopilot.params = self.params

    def _param_value(self, name: str, index: int) -> Any:
        t = self.param_table
        return self.mav.param_value_encode(
            name.encode("ascii"), t[name], t.type_of(name), len(t), index & 0xFFFF
        )

    def _param_message(self, kind: str, msg: Any, addr: tuple[str, int]) -> None:
        t = self.param_table
        if kind == "PARAM_REQUEST_LIST":
            self._send_banner(addr)
            if self._param_stream is not None:
                self._param_stream.cancel()
            self._stream_params(0, addr)
            return
        if kind == "PARAM_REQUEST_READ":
            if msg.param_index >= 0:
                name = t.name_at(msg.param_index)
            else:
                name = param_name(msg.param_id)
                name = name if name in t else None
            if name is not None:
                self.send(self._param_value(name, t.index_of(name)), addr)
            return
        name = param_name(msg.param_id)  # PARAM_SET
        if name not in t or not math.isfinite(msg.param_value):
            return  # handle_param_set: unknown names and NaN/inf are ignored
        if t.set(name, msg.param_value) is None:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, f"Param write denied ({name})")
            self.send(self._param_value(name, -1), addr)
            return
        if name in FLIGHT:
            self._apply_flight_params()
        self.broadcast(self._param_value(name, -1))

    def _stream_params(self, start: int, addr: tuple[str, int]) -> None:
        """PARAM_VALUE for every parameter, a batch per loop turn (queued_param_send)."""
        self._param_stream = None
        t = self.param_table
        end = min(len(t), start + _PARAM_BATCH)
        for i in range(start, end):
            name = t.name_at(i)
            assert name is not None
            self.send(self._param_value(name, i), addr)
        if end < len(t) and self.loop is not None:
            self._param_stream = self.loop.call_later(0.002, self._stream_params, end, addr)

    def _send_banner(self, addr: tuple[str, int]) -> None:
        """GCS_MAVLINK::send_banner: firmware and frame, as STATUSTEXT."""
        for text in ("ArduCopter V4.5.7 (sitl)", "Frame: QUAD/X"):
            self.send(self.mav.statustext_encode(mavlink.MAV_SEVERITY_INFO, text.encode()), addr)

    def prearm_failure(self, snap: Snapshot | None = None) -> str | None:
        """The first failing pre-arm check in ArduPilot's words, None when armable."""
        if self.autopilot.armed:
            return None
        snap = snap or self.snapshot()
        if snap.battery_remaining_pct < 5.0:
            return "PreArm: Battery below minimum"
        return None

    def autopilot_version(self) -> Any:
        uid = (self.network << 8) | self.sysid
        return self.mav.autopilot_version_encode(
            CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0,
            [0] * 8, [0] * 8, [0] * 8, 0x1209, 0x5740, uid,
        )  # fmt: skip

    # ---- events of the flight ------------------------------------------------------------
    def after_command(self) -> None:
        self._flush()
        self._schedule_event()

    def _flush(self) -> None:
        """Send what the autopilot queued (MISSION_CURRENT, ITEM_REACHED, STATUSTEXT)."""
        out, self.autopilot.outbox = self.autopilot.outbox, []
        for entry in out:
            kind = entry[0]
            if kind == "MISSION_CURRENT":
                self.broadcast(self.build_message(_ID["MISSION_CURRENT"]))
            elif kind == "MISSION_ITEM_REACHED":
                self.broadcast(self.mav.mission_item_reached_encode(entry[1]))
            elif kind == "STATUSTEXT":
                self.statustext(entry[1], entry[2])

    def _schedule_event(self) -> None:
        if self.loop is None:
            return
        nxt = self.autopilot.next_event_s()
        if nxt == self._event_at and self._event_timer is not None:
            return
        if self._event_timer is not None:
            self._event_timer.cancel()
            self._event_timer = None
        self._event_at = nxt
        if nxt is not None:
            delay = self.clock.wall_delay_until(nxt)
            self._event_timer = self.loop.call_later(delay, self._event_tick)

    def _event_tick(self) -> None:
        self._event_timer = None
        self._event_at = None
        self.autopilot.advance(self.now_s())
        self._flush()
        self._schedule_event()

    # ---- faults --------------------------------------------------------------------------
    def reboot(self, downtime_s: float = 1.0, keep_mission: bool = False) -> None:
        """Go silent for ``downtime_s`` (wall), then boot again: disarmed, at home, and
        (unless ``keep_mission``) with no mission, fence or rally points."""
        assert self.loop is not None
        self.reboots += 1
        self._down_until = self.loop.time() + downtime_s
        if not keep_mission:
            self.missions.clear()
        if self._event_timer is not None:
            self._event_timer.cancel()
            self._event_timer = None
        self._event_at = None
        self._boot()
        self._next_due = {mid: self._down_until for mid in self._intervals}
        self._schedule_streams()

    # ---- API for other threads -----------------------------------------------------------
    def call(self, fn: Callable[..., Any], *args: Any, timeout_s: float = 10.0) -> Any:
        """Run ``fn(*args)`` on the vehicle's loop and return its result."""
        loop = self.loop
        if loop is None or not loop.is_running():
            return fn(*args)
        if threading.current_thread() is getattr(loop, "_sitl_thread", None):
            return fn(*args)
        fut: concurrent.futures.Future[Any] = concurrent.futures.Future()

        def run() -> None:
            try:
                fut.set_result(fn(*args))
            except BaseException as exc:  # handed to the caller
                fut.set_exception(exc)

        loop.call_soon_threadsafe(run)
        return fut.result(timeout_s)

    def mission(self, mission_type: int = MISSION) -> tuple[Item, ...]:
        """The stored items of ``mission_type`` (0 mission, 1 fence, 2 rally)."""
        return self.missions.items[mission_type]

    def state(self) -> Snapshot:
        return self.call(self.snapshot)

    def set_mission(self, items: list[Item], mission_type: int = MISSION) -> None:
        """Store items directly (no protocol), as if uploaded."""

        def run() -> None:
            self.missions.items[mission_type] = tuple(items)
            self.mission_changed(mission_type)

        self.call(run)

    def arm(self, force: bool = False) -> str | None:
        return self.call(self._api(lambda t: self.autopilot.arm(t, force)))

    def disarm(self, force: bool = False) -> str | None:
        return self.call(self._api(lambda t: self.autopilot.disarm(t, force)))

    def set_mode(self, mode: str | int) -> str | None:
        number = MODE[mode] if isinstance(mode, str) else mode
        return self.call(self._api(lambda t: self.autopilot.set_mode(t, number)))

    def mission_start(self, first: int = 0) -> str | None:
        return self.call(self._api(lambda t: self.autopilot.mission_start(t, first)))

    def set_dead(self, dead: bool) -> None:
        self.faults.dead = dead

    def request_reboot(self, downtime_s: float = 1.0, keep_mission: bool = False) -> None:
        self.call(self.reboot, downtime_s, keep_mission)

    def _api(self, fn: Callable[[float], str | None]) -> Callable[[], str | None]:
        def run() -> str | None:
            result = fn(self.now_s())
            self.after_command()
            return result

        return run
