"""The rehearsal's ground station: command every vehicle, and record what it streams.

Built on ``showgen.link``'s protocol layer (one ``NetworkLink`` socket per network, messages
routed by system id); this module adds what a show needs after the upload: COMMAND_LONG
with COMMAND_ACK and retries (mode, arm, MISSION_START), and the telemetry recorder
(GLOBAL_POSITION_INT, SYSTEM_TIME, HEARTBEAT, MISSION_CURRENT, MISSION_ITEM_REACHED).
Everything recorded is what crossed the UDP socket; nothing is read from the vehicles' side.
"""

from __future__ import annotations

import asyncio
import itertools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..link.fleet_file import FleetFile
from ..link.protocol import NetworkLink
from ..link.protocol import Vehicle as LinkVehicle
from ..link.transfer import RetryPolicy
from ..link.wire import Codec, mavlink

COPTER_MODE_GUIDED = 4
MAX_COMMAND_WAIT_S = 4.0  # the longest wait for one COMMAND_ACK
_POLICY = RetryPolicy()  # the link's waits: its floor, how much faster a vehicle must prove
HEARD_TIMEOUT_S = 15.0  # a vehicle silent this long (wall) after the upload is not commanded
COPTER_MODE_AUTO = 3
# what the rehearsal reads on top of the link's heartbeat and mission protocol
TELEMETRY_IDS = frozenset(
    {
        mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
        mavlink.MAVLINK_MSG_ID_COMMAND_ACK,
        mavlink.MAVLINK_MSG_ID_MISSION_CURRENT,
        mavlink.MAVLINK_MSG_ID_MISSION_ITEM_REACHED,
        mavlink.MAVLINK_MSG_ID_STATUSTEXT,
    }
)


@dataclass
class Telemetry:
    """One vehicle's stream as received: raw wire values, converted later in one go."""

    boot_ms: list[int] = field(default_factory=list)  # GLOBAL_POSITION_INT.time_boot_ms
    lat_e7: list[int] = field(default_factory=list)
    lon_e7: list[int] = field(default_factory=list)
    alt_mm: list[int] = field(default_factory=list)  # AMSL
    rel_alt_mm: list[int] = field(default_factory=list)
    # SYSTEM_TIME pairs (time_unix_usec, time_boot_ms): they put the samples on the show clock
    sync: list[tuple[int, int]] = field(default_factory=list)
    armed_seen: bool = False  # a heartbeat said armed at some point
    flew: bool = False  # a position more than 1 m above home at some point
    mission_seq: int = -1  # MISSION_CURRENT.seq
    mission_total: int = -1  # MISSION_CURRENT.total (the last seq)
    reached: set[int] = field(default_factory=set)  # MISSION_ITEM_REACHED seqs
    last_heard_wall_s: float = 0.0
    sync_wall_s: float = 0.0  # loop time the last SYSTEM_TIME arrived
    texts: list[str] = field(default_factory=list)  # STATUSTEXT, most recent few


class FlightVehicle(LinkVehicle):
    """A link vehicle that also records telemetry and resolves COMMAND_ACKs."""

    def __init__(self, link: NetworkLink, sysid: int, drone_id: int) -> None:
        super().__init__(link, sysid)
        self.drone_id = drone_id
        self.tel = Telemetry()
        self.pending: dict[int, asyncio.Future[int]] = {}  # command -> future of its result
        self._loop = asyncio.get_running_loop()

    def on_message(self, msg: Any, mtype: str) -> None:
        """Besides the upload's messages: the drone's telemetry into ``tel`` (positions, the
        clock's sync, armed, mission progress, texts) and command acks to their waiter."""
        super().on_message(msg, mtype)
        tel = self.tel
        tel.last_heard_wall_s = self._loop.time()
        if mtype == "GLOBAL_POSITION_INT":
            tel.boot_ms.append(msg.time_boot_ms)
            tel.lat_e7.append(msg.lat)
            tel.lon_e7.append(msg.lon)
            tel.alt_mm.append(msg.alt)
            tel.rel_alt_mm.append(msg.relative_alt)
            if msg.relative_alt > 1000:
                tel.flew = True
        elif mtype == "SYSTEM_TIME":
            if msg.time_unix_usec > 0:
                tel.sync.append((msg.time_unix_usec, msg.time_boot_ms))
                tel.sync_wall_s = tel.last_heard_wall_s
        elif mtype == "HEARTBEAT":
            if self.heartbeat is msg and self.armed:
                tel.armed_seen = True
        elif mtype == "COMMAND_ACK":
            fut = self.pending.get(msg.command)
            if fut is not None and not fut.done():
                fut.set_result(int(msg.result))
        elif mtype == "MISSION_CURRENT":
            tel.mission_seq = int(msg.seq)
            tel.mission_total = int(getattr(msg, "total", -1))
        elif mtype == "MISSION_ITEM_REACHED":
            tel.reached.add(int(msg.seq))
        elif mtype == "STATUSTEXT":
            tel.texts = (tel.texts + [str(msg.text)])[-5:]

    @property
    def custom_mode(self) -> int | None:
        return None if self.heartbeat is None else int(self.heartbeat.custom_mode)

    @property
    def mission_done(self) -> bool:
        """Flown and landed: armed once, disarmed now, and at the end of its mission (the
        last item reached, MISSION_CURRENT on it) or back on the ground after flying."""
        tel = self.tel
        if not tel.armed_seen or self.armed:
            return False
        last = tel.mission_total
        at_end = last > 0 and (last in tel.reached or tel.mission_seq >= last)
        on_ground = tel.flew and tel.rel_alt_mm[-1] < 300
        return at_end or on_ground

    async def command(
        self,
        command: int,
        params: tuple[float, ...] = (),
        *,
        done: Callable[[], bool] | None = None,
        timeout_s: float = 0.4,
        retries: int | None = None,
        give_up: Callable[[], bool] | None = None,
    ) -> tuple[bool, str]:
        """COMMAND_LONG until ACCEPTED (or until ``done()`` says the state already shows it:
        a lost ACK must not make us send MISSION_START twice). (ok, what happened).

        ``retries`` None: as many as the loss measured on this vehicle's packets needs
        (the link's RetryPolicy), at least 10. Each wait is ``command_wait_s``; once the
        retries are used, re-sent while the waits of ``timeout_s`` would still run (a
        vehicle that answers fast is waited for less, and given up no sooner)."""
        if retries is None:
            retries = max(10, RetryPolicy().retries_at(self.link_loss()))
        if not self.heard.is_set():
            # nothing can be sent before the vehicle's address is known (its first packet)
            try:
                await asyncio.wait_for(self.heard.wait(), HEARD_TIMEOUT_S)
            except TimeoutError:
                return False, f"nothing heard from it for {HEARD_TIMEOUT_S:g} s"
        p = tuple(float(v) for v in params) + (0.0,) * (7 - len(params))
        last = "no COMMAND_ACK"
        first_at = self._loop.time()
        tries = 0
        for attempt in itertools.count():
            if attempt > retries and (
                self._loop.time() - first_at >= self._command_patience_s(timeout_s, retries)
            ):
                break
            if done is not None and done():
                return True, "state confirms it"
            if give_up is not None and give_up():
                return False, f"no COMMAND_ACK in time ({attempt} tries)"
            fut: asyncio.Future[int] = self._loop.create_future()
            self.pending[command] = fut
            ts = self.sysid
            tc = self.compid if self.compid is not None else mavlink.MAV_COMP_ID_AUTOPILOT1
            # confirmation counts the re-sends, as the command protocol asks
            self.send(mavlink.MAVLink_command_long_message(ts, tc, command, min(attempt, 255), *p))
            tries += 1
            sent_at = self._loop.time()
            wait = self.command_wait_s(timeout_s, attempt)
            try:
                result = await asyncio.wait_for(asyncio.shield(fut), wait)
            except TimeoutError:
                continue
            finally:
                self.pending.pop(command, None)
            if attempt == 0:
                self.rtt_sample(self._loop.time() - sent_at)  # Karn: first sends only
            if result == mavlink.MAV_RESULT_ACCEPTED:
                return True, "accepted"
            name = mavlink.enums["MAV_RESULT"].get(result)
            last = f"{name.name if name else result}"
            if result in (mavlink.MAV_RESULT_UNSUPPORTED, mavlink.MAV_RESULT_DENIED):
                break
            await asyncio.sleep(timeout_s)
        if done is not None and done():
            return True, "state confirms it"
        text = f"; vehicle says {self.tel.texts[-1]!r}" if self.tel.texts else ""
        return False, f"{last} after {tries} tries{text}"

    def command_wait_s(self, timeout_s: float, attempt: int) -> float:
        """How long to wait for the COMMAND_ACK of the send numbered ``attempt`` (0: the
        first), doubling with each re-send (RFC 6298's backoff: a fleet seconds behind is not
        flooded), at most MAX_COMMAND_WAIT_S: ``timeout_s`` stretched to the network's RTO
        (a loaded fleet answers late) until this vehicle has shown a shorter round trip,
        then ``min(timeout_s, max(floor, its RTO))`` as the link's waits (``RetryPolicy``),
        never longer than before."""
        factor = 2.0 ** min(attempt, 16)  # 2**16 x any base is past the 4 s ceiling
        before = min(MAX_COMMAND_WAIT_S, self.link.timeout(timeout_s) * factor)
        rto = self.rtt.rto(_POLICY.floor_s)
        if rto is None or rto >= timeout_s:
            return before
        base = max(_POLICY.adapted_s(timeout_s, rto), self.link.resend_floor_s)
        return min(before, base * factor)

    def _command_patience_s(self, timeout_s: float, retries: int) -> float:
        """What ``retries`` re-sends take at the waits of ``timeout_s`` (today's)."""
        return sum(
            min(MAX_COMMAND_WAIT_S, self.link.timeout(timeout_s) * 2.0 ** min(a, 16))
            for a in range(retries + 1)
        )


class Ground:
    """One socket per network of the fleet, every drone a FlightVehicle (needs a loop)."""

    def __init__(self, fleet: FleetFile, drones: dict[tuple[int, int], int]) -> None:
        """``drones``: (network, sysid) -> drone id, the drones of the show."""
        self.fleet = fleet
        self.drones = drones
        self.links: dict[int, NetworkLink] = {}
        self.vehicles: dict[int, FlightVehicle] = {}  # drone id -> vehicle

    async def open(self) -> None:
        by_net: dict[int, list[int]] = {}
        for (net, sysid), _drone in self.drones.items():
            by_net.setdefault(net, []).append(sysid)
        for net, sysids in sorted(by_net.items()):
            conf = self.fleet.network(net)
            assert conf is not None, f"network {net} is not in {self.fleet.path}"
            link = NetworkLink(net, conf.connection, Codec(), tuple(sorted(sysids)))
            link.vehicles = {s: FlightVehicle(link, s, self.drones[(net, s)]) for s in sysids}
            link.decoded_ids = link.decoded_ids | TELEMETRY_IDS
            await link.open()
            self.links[net] = link
            for v in link.vehicles.values():
                assert isinstance(v, FlightVehicle)
                self.vehicles[v.drone_id] = v

    def close(self) -> None:
        for link in self.links.values():
            link.close()
        self.links.clear()

    def datagrams_in(self) -> int:
        return sum(link.datagrams_in for link in self.links.values())

    def show_time_s(self, start_epoch_s: float, speed: float) -> float | None:
        """The show time now, from the freshest SYSTEM_TIME any vehicle sent and the wall
        time since it arrived at ``speed``; None before any arrived."""
        best = None
        now = asyncio.get_running_loop().time()
        for v in self.vehicles.values():
            if v.tel.sync:
                t = v.tel.sync[-1][0] / 1e6 - start_epoch_s + (now - v.tel.sync_wall_s) * speed
                best = t if best is None else max(best, t)
        return best


async def start_show(
    v: FlightVehicle, too_late: Callable[[], bool] = lambda: False
) -> tuple[bool, str]:
    """GUIDED (if not yet), arm, MISSION_START (ArduCopter does not arm in AUTO;
    MISSION_START switches to AUTO and runs the mission, which waits on its NAV_DELAY for
    the show's start).

    ``too_late()`` is asked before MISSION_START: a drone started after liftoff would wait
    on its NAV_DELAY until that time tomorrow, so it is disarmed and left on the ground."""
    ok, why = await v.command(
        mavlink.MAV_CMD_DO_SET_MODE,
        (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, COPTER_MODE_GUIDED),
        done=lambda: v.custom_mode == COPTER_MODE_GUIDED,
    )
    if not ok:
        return False, f"mode GUIDED refused: {why}"
    ok, why = await v.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,), done=lambda: v.armed)
    if not ok:
        return False, f"arming refused: {why}"
    if too_late():
        await v.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0,), done=lambda: not v.armed)
        return False, "armed too close to liftoff to start; disarmed on the ground"
    ok, why = await v.command(
        mavlink.MAV_CMD_MISSION_START,
        (0, 0),
        done=lambda: v.armed and v.custom_mode == COPTER_MODE_AUTO,
        give_up=too_late,
    )
    if not ok:
        # an armed drone that will not start is disarmed: it stays on the ground
        await v.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0,), done=lambda: not v.armed)
        return False, f"MISSION_START refused: {why}"
    return True, ""


async def prepare(v: FlightVehicle, position_hz: float) -> tuple[bool, str]:
    """Before the show: ask for what the rehearsal reads (SET_MESSAGE_INTERVAL, wall-clock
    rates as on an autopilot: positions at ``position_hz``, SYSTEM_TIME and MISSION_CURRENT
    every 5 s) and put the vehicle in GUIDED, disarmed on the ground."""
    ok, why = await request_streams(v, position_hz)
    if not ok:
        return ok, why
    ok, why = await v.command(
        mavlink.MAV_CMD_DO_SET_MODE,
        (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, COPTER_MODE_GUIDED),
        done=lambda: v.custom_mode == COPTER_MODE_GUIDED,
    )
    return ok, ("" if ok else f"mode GUIDED refused: {why}")


async def request_streams(v: FlightVehicle, position_hz: float) -> tuple[bool, str]:
    """SET_MESSAGE_INTERVAL: positions at ``position_hz``, SYSTEM_TIME and MISSION_CURRENT
    every 5 s (wall-clock rates, as on an autopilot)."""
    for msgid, hz in (
        (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, position_hz),
        (mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, 0.2),
        (mavlink.MAVLINK_MSG_ID_MISSION_CURRENT, 0.2),
    ):
        ok, why = await v.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msgid, 1e6 / hz))
        if not ok:
            name = mavlink.mavlink_map[msgid].msgname if msgid in mavlink.mavlink_map else msgid
            return False, f"SET_MESSAGE_INTERVAL {name} refused: {why}"
    return True, ""


def show_times(tel: Telemetry, start_epoch_s: float) -> np.ndarray:
    """Show-clock seconds of each GLOBAL_POSITION_INT, from the vehicle's own SYSTEM_TIME:
    show time = unix time of boot + time_boot_ms - start_utc (the latest sync before each
    sample; the first sync for samples before it)."""
    boot = np.asarray(tel.boot_ms, dtype=np.float64) / 1e3
    if not tel.sync:
        return np.full(len(boot), np.nan)
    sync = np.asarray(tel.sync, dtype=np.float64)
    epoch_of_boot = sync[:, 0] / 1e6 - sync[:, 1] / 1e3
    sync_boot = sync[:, 1] / 1e3
    k = np.clip(np.searchsorted(sync_boot, boot, side="right") - 1, 0, len(sync) - 1)
    return epoch_of_boot[k] + boot - start_epoch_s
