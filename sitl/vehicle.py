"""One fake ArduCopter on a UDP socket bound to 127.0.0.1 (MAVLink 2, pymavlink).

The vehicle sends its streams to its ground address (127.0.0.1:(base_port + network)) and to
whoever wrote to it recently, and answers every request at the address it came from.
It runs inside an asyncio loop (the fleet's); the public methods may be called from any
thread: they hop onto the loop and wait for the result.

A ``Vehicle`` is an ``endpoint.Endpoint`` (the socket, framing, signing) that routes what it
receives to its servers, each a plugin with its own small contract of the vehicle, as
MAVSDK's server plugins are: ``missions`` (``mission_server``), ``param_server``
(``params``), ``telemetry`` (``telemetry_server``) and the commands (``commands``); the
flight is its ``autopilot``.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import threading
import time
from collections.abc import Callable
from dataclasses import replace as dataclass_replace
from typing import Any

from .autopilot import MODE, Autopilot, Snapshot, VehicleParams
from .clock import SimClock
from .commands import handle_command, handle_set_mode
from .endpoint import Endpoint, new_mavlink
from .faults import Faults
from .mavlink import mavlink
from .mission_server import MISSION, Item, MissionServer, MissionSettings
from .params import ParamServer, ParamTable
from .storage import decode, home_record
from .telemetry_server import TelemetryServer


class Vehicle(Endpoint):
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
        super().__init__(host, ground, faults or Faults())
        self.params = params or VehicleParams()
        self.param_table = ParamTable(self._table_overrides(self.params))
        self.param_table.force("SYSID_THISMAV", sysid)
        self.param_server = ParamServer(self, self.param_table)
        self.signing_key = signing_key
        self.mission_settings = mission_settings or MissionSettings()
        self.telemetry = TelemetryServer(self, streams, telemetry_hz)
        self.reboots = 0
        self._event_timer: Any = None
        self._event_at: float | None = None
        self._boot()

    # ---- lifecycle -----------------------------------------------------------------------
    def _boot(self) -> None:
        self.mav = new_mavlink(self.sysid, self.compid, self.signing_key)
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
        self.telemetry.boot()

    async def start(self, loop: asyncio.AbstractEventLoop, phase_s: float = 0.0) -> None:
        """Bind the socket (127.0.0.1, ephemeral port) and start the streams."""
        await self.bind(loop)
        self.start_streams(phase_s)

    def start_streams(self, phase_s: float = 0.0) -> None:
        assert self.loop is not None
        self.telemetry.start(self.loop.time() + phase_s)

    def close(self) -> None:
        self.telemetry.close()
        if self._event_timer is not None:
            self._event_timer.cancel()
        self._event_timer = None
        super().close()

    def now_s(self) -> float:
        """Simulated seconds since the clock's start UTC."""
        return self.clock.now_s()

    def snapshot(self) -> Snapshot:
        return self.autopilot.snapshot(self.now_s())

    # ---- routing -------------------------------------------------------------------------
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
            self.telemetry.request_data_stream(
                msg.req_stream_id, msg.req_message_rate, msg.start_stop
            )
        elif kind in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            self.param_server.handle(kind, msg, addr)
        elif kind == "TIMESYNC":
            if msg.tc1 == 0:
                now_ns = int(time.monotonic() * 1e9)
                self.send(self.mav.timesync_encode(now_ns, msg.ts1), addr)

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
            self.flush_outbox()

    def set_current(self, seq: int) -> str | None:
        problem = self.autopilot.set_current(self.now_s(), seq)
        self.flush_outbox()
        self._schedule_event()
        return problem

    # ---- parameters (the table's link to VehicleParams) ----------------------------------
    @staticmethod
    def _table_overrides(p: VehicleParams) -> dict[str, float]:
        """The parameter values a VehicleParams stands for (ArduPilot names and units)."""
        values = {
            "AUTO_OPTIONS": 1 if p.arm_in_auto else 0,
            "BATT_CAPACITY": round(p.battery_capacity_mah),
        }
        values.update(dict(p.parameters))
        return values

    def flight_params_changed(self) -> None:
        """A PARAM_SET reaches the vehicle at once: arming in AUTO and the battery here; the
        flight reads the table itself each time it starts (AUTO, LAND, RTL, takeoff)."""
        t = self.param_table
        self.params = dataclass_replace(
            self.params,
            arm_in_auto=bool(int(t["AUTO_OPTIONS"]) & 1),
            battery_capacity_mah=max(1.0, t["BATT_CAPACITY"]),
        )
        self.autopilot.params = self.params

    # ---- events of the flight ------------------------------------------------------------
    def after_command(self) -> None:
        self.flush_outbox()
        self._schedule_event()

    def flush_outbox(self) -> None:
        """Send what the autopilot queued (MISSION_CURRENT, ITEM_REACHED, STATUSTEXT)."""
        out, self.autopilot.outbox = self.autopilot.outbox, []
        for entry in out:
            kind = entry[0]
            if kind == "MISSION_CURRENT":
                self.broadcast(self.telemetry.build_message(mavlink.MAVLINK_MSG_ID_MISSION_CURRENT))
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
        self.flush_outbox()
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
        self.telemetry.start(self._down_until)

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
