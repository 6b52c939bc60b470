"""The vehicle side of the MAVLink mission protocol (MISSION, FENCE and RALLY), ArduPilot-style.

Behaviour follows the MAVLink devguide's mission protocol and ArduPilot's
GCS_MAVLink/MissionItemProtocol:

- upload: MISSION_COUNT -> MISSION_REQUEST per seq (ArduPilot 4.5 asks with the legacy
  message; the answer may be MISSION_ITEM_INT or MISSION_ITEM) -> MISSION_ACK. A request that gets
  no item is re-sent every ``request_resend_s`` (ArduPilot: 1 s), at most
  ``request_retries`` times for one item (the spec's 5); the upload is cancelled with
  MAV_MISSION_OPERATION_CANCELLED when the retries run out or nothing was received for
  ``upload_timeout_s`` (ArduPilot: 8 s). An item that was not the one requested gets
  MAV_MISSION_INVALID_SEQUENCE and the transfer goes on (recoverable, as on ArduPilot). A
  MISSION_COUNT from the same ground station restarts the upload; from another one, or any
  download request of that type meanwhile, gets MAV_MISSION_DENIED. The stored mission is
  replaced only when the last item is in (atomic, unlike ArduPilot).
- an item outside an upload gets MAV_MISSION_ERROR (ArduPilot does the same, so a lost final
  ACK makes the ground station's retry fail: verify by read-back).
- download is stateless on the vehicle: MISSION_REQUEST_LIST -> MISSION_COUNT, and every
  MISSION_REQUEST_INT (or legacy MISSION_REQUEST, answered with MISSION_ITEM as ArduPilot
  does) gets its item; the ground station's final ACK is ignored.
- MAV_MISSION_NO_SPACE over ``capacity``; an upload is accepted while armed, in AUTO too
  (ArduPilot's handle_mission_count does not check: the ground station must refuse);
  MISSION_CLEAR_ALL is refused with MAV_MISSION_ERROR while the mission runs
  (AP_Mission::clear).

Items are stored in ArduPilot's canonical form (``storage``: the packed record of
AP_Mission, whole-centimetre altitudes, 16-bit holds, dropped params, frame 0/3/10, x, y, z
zero for commands without a location); seq 0 reads back as the vehicle's home. A request
past the end gets MISSION_COUNT then MAV_MISSION_ERROR, as MissionItemProtocol_Waypoints.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from . import storage
from .faults import FaultKind, Faults
from .mavlink import mavlink

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
FENCE = mavlink.MAV_MISSION_TYPE_FENCE
RALLY = mavlink.MAV_MISSION_TYPE_RALLY
ALL = mavlink.MAV_MISSION_TYPE_ALL
MISSION_TYPES = (MISSION, FENCE, RALLY)

_GLOBAL_FRAMES = {
    mavlink.MAV_FRAME_GLOBAL,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_INT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}
_KNOWN_COMMANDS = frozenset(mavlink.enums["MAV_CMD"].keys())
_FENCE_COMMANDS = frozenset(range(5001, 5005))
_RALLY_COMMANDS = frozenset({5100})


def _f32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", value))[0]


@dataclass(frozen=True, slots=True)
class Item:
    """One stored mission item, fields as MISSION_ITEM_INT carries them."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = MISSION

    @classmethod
    def from_message(cls, msg: Any) -> Item:
        """From a MISSION_ITEM_INT, or a legacy MISSION_ITEM (degrees converted to 1e7)."""
        x, y = msg.x, msg.y
        if msg.get_type() == "MISSION_ITEM":
            # AP_Mission::convert_MISSION_ITEM_to_MISSION_ITEM_INT: degrees * 1.0e7f (float32)
            # for a command with a location, the float as it is otherwise; C truncates
            if msg.command in storage.LOCATION_COMMANDS:
                x = int(storage._F32(x) * storage._F32(1.0e7))
                y = int(storage._F32(y) * storage._F32(1.0e7))
            else:
                x, y = int(x), int(y)
        return cls(
            msg.seq,
            msg.frame,
            msg.command,
            msg.current,
            msg.autocontinue,
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            int(x),
            int(y),
            msg.z,
            getattr(msg, "mission_type", MISSION),
        )

    def same_fields(self, other: Item) -> bool:
        """Field-for-field equality after the float32 cast, NaN equal to NaN."""
        for name in self.__dataclass_fields__:
            a, b = getattr(self, name), getattr(other, name)
            if isinstance(a, float) or isinstance(b, float):
                fa, fb = _f32(float(a)), _f32(float(b))
                if not (fa == fb or (math.isnan(fa) and math.isnan(fb))):
                    return False
            elif a != b:
                return False
        return True


def stored_form(item: Item) -> Item | int:
    """The item as ArduPilot stores it (``storage``), or the MAV_MISSION_RESULT refusing
    it. Mission items go through the packed record; fence items keep lat/lng and their
    vertex count or radius; rally points are kept as sent."""
    mt, cmd = item.mission_type, item.command
    if cmd not in _KNOWN_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED
    if mt == FENCE:
        if cmd not in _FENCE_COMMANDS:
            return mavlink.MAV_MISSION_UNSUPPORTED
        kept = storage.fence_values(item)
        if isinstance(kept, int):
            return kept
        return Item(item.seq, 0, cmd, 0, 0, kept[0], 0.0, 0.0, 0.0, item.x, item.y, 0.0, mt)
    if mt == RALLY:
        if cmd not in _RALLY_COMMANDS:
            return mavlink.MAV_MISSION_UNSUPPORTED
        if item.frame not in _GLOBAL_FRAMES:
            return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
        return item
    rec = storage.encode(item)
    if isinstance(rec, int):
        return rec
    frame, p, x, y, z = storage.decode(rec)
    return Item(item.seq, frame, cmd, 0, 1, p[0], p[1], p[2], p[3], x, y, z, mt)


class MissionHost(Protocol):
    """What the mission server needs from its vehicle."""

    mav: Any
    faults: Faults
    sysid: int

    def send(self, msg: Any, addr: tuple[str, int] | None) -> None: ...
    def broadcast(self, msg: Any) -> None: ...
    def call_later(self, delay_s: float, fn: Callable[[], None]) -> Any: ...
    def wall_time(self) -> float: ...
    def replace_refused(self, mission_type: int) -> str | None: ...
    def mission_changed(self, mission_type: int) -> None: ...
    def set_current(self, seq: int) -> str | None: ...
    def home_item(self) -> Item: ...
    def current_seq(self) -> int: ...
    def statustext(self, severity: int, text: str) -> None: ...


@dataclass
class _Upload:
    mission_type: int
    count: int
    src: tuple[int, int]  # (sysid, compid) of the uploader
    addr: tuple[str, int] | None
    request_i: int = 0
    items: list[Item] | None = None
    last_receive: float = 0.0
    resends: int = 0
    timer: Any = None


@dataclass
class MissionSettings:
    """Capacities and timing of the vehicle side; defaults are ArduPilot's (see module doc)."""

    capacity: dict[int, int] | None = None  # per mission type; default 700 / 100 / 20
    request_resend_s: float = 1.0
    request_retries: int = 5
    upload_timeout_s: float = 8.0

    def capacity_of(self, mission_type: int) -> int:
        caps = {MISSION: 700, FENCE: 100, RALLY: 20}
        if self.capacity:
            caps.update(self.capacity)
        return caps[mission_type]


class MissionServer:
    """Stored missions of one vehicle and its side of the mission protocol."""

    def __init__(self, host: MissionHost, settings: MissionSettings | None = None) -> None:
        self.host = host
        self.settings = settings or MissionSettings()
        self.items: dict[int, tuple[Item, ...]] = {t: () for t in MISSION_TYPES}
        self._uploads: dict[int, _Upload] = {}
        self.uploads_completed = 0
        self._item_warned = False  # MissionItemProtocol's one-time STATUSTEXT warnings
        self._request_warned = False
        self.handlers: dict[str, Callable[[Any, tuple[str, int] | None], None]] = {
            "MISSION_COUNT": self._on_count,
            "MISSION_ITEM_INT": self._on_item,
            "MISSION_ITEM": self._on_item,
            "MISSION_REQUEST_LIST": self._on_request_list,
            "MISSION_REQUEST_INT": self._on_request,
            "MISSION_REQUEST": self._on_request,
            "MISSION_CLEAR_ALL": self._on_clear_all,
            "MISSION_SET_CURRENT": self._on_set_current,
            "MISSION_ACK": lambda msg, addr: None,  # the ground's final download ACK
        }

    # ---- API -----------------------------------------------------------------------------
    def receiving(self, mission_type: int = MISSION) -> bool:
        return mission_type in self._uploads

    def clear(self) -> None:
        """Forget every stored item and any transfer (a reboot without storage)."""
        for up in list(self._uploads.values()):
            self._end_upload(up)
        self.items = {t: () for t in MISSION_TYPES}

    def handle(self, msg: Any, addr: tuple[str, int] | None) -> bool:
        handler = self.handlers.get(msg.get_type())
        if handler is None:
            return False
        handler(msg, addr)
        return True

    # ---- helpers -------------------------------------------------------------------------
    def _ack(self, msg: Any, addr: Any, result: int, mission_type: int) -> None:
        ack = self.host.mav.mission_ack_encode(
            msg.get_srcSystem(), msg.get_srcComponent(), result, mission_type
        )
        self.host.send(ack, addr)

    def _end_upload(self, up: _Upload) -> None:
        if up.timer is not None:
            up.timer.cancel()
            up.timer = None
        self._uploads.pop(up.mission_type, None)

    def _arm_timer(self, up: _Upload) -> None:
        if up.timer is not None:
            up.timer.cancel()
        up.timer = self.host.call_later(self.settings.request_resend_s, lambda: self._tick(up))

    def _tick(self, up: _Upload) -> None:
        up.timer = None
        if self._uploads.get(up.mission_type) is not up:
            return
        now = self.host.wall_time()
        timed_out = now - up.last_receive > self.settings.upload_timeout_s
        if timed_out or up.resends >= self.settings.request_retries:
            self._end_upload(up)
            ack = self.host.mav.mission_ack_encode(
                up.src[0],
                up.src[1],
                mavlink.MAV_MISSION_OPERATION_CANCELLED,
                up.mission_type,
            )
            self.host.send(ack, up.addr)
            return
        up.resends += 1
        self._request(up)

    def _request(self, up: _Upload) -> None:
        """Ask for item ``up.request_i`` (through the scripted faults) and arm the resend."""
        faults = self.host.faults
        seq = up.request_i
        fault = faults.fire(FaultKind.REQUEST_ERROR_ACK, seq, up.mission_type)
        if fault is not None:
            self._end_upload(up)
            ack = self.host.mav.mission_ack_encode(
                up.src[0], up.src[1], fault.result, up.mission_type
            )
            self.host.send(ack, up.addr)
            return
        self._arm_timer(up)
        if faults.fire(FaultKind.REQUEST_NO_RESPONSE, seq, up.mission_type) is not None:
            return
        if faults.fire(FaultKind.REQUEST_WRONG_SEQ, seq, up.mission_type) is not None:
            seq += 1
        # ArduPilot 4.5 asks with MISSION_REQUEST (MissionItemProtocol::queued_request_send)
        # and takes MISSION_ITEM_INT or MISSION_ITEM in answer
        req = self.host.mav.mission_request_encode(up.src[0], up.src[1], seq, up.mission_type)
        self.host.send(req, up.addr)

    def _check_item(self, item: Item) -> int:
        """MAV_MISSION_ACCEPTED or the error ArduPilot would give for this item."""
        stored = stored_form(item)
        return stored if isinstance(stored, int) else mavlink.MAV_MISSION_ACCEPTED

    # ---- upload --------------------------------------------------------------------------
    def _on_count(self, msg: Any, addr: Any) -> None:
        mt = getattr(msg, "mission_type", MISSION)
        if mt not in MISSION_TYPES:
            self._ack(msg, addr, mavlink.MAV_MISSION_UNSUPPORTED, mt)
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        current = self._uploads.get(mt)
        if current is not None and current.src != src:
            self._ack(msg, addr, mavlink.MAV_MISSION_DENIED, mt)
            return
        if self.host.faults.fire(FaultKind.COUNT_NO_RESPONSE, 0, mt) is not None:
            return
        # accepted while armed, in AUTO too: ArduPilot's handle_mission_count does not check
        # (the ground side must refuse to write to an armed vehicle)
        if current is not None:
            self._end_upload(current)  # the same uploader starts over
        if msg.count > self.settings.capacity_of(mt):
            self.host.statustext(
                mavlink.MAV_SEVERITY_WARNING,
                f"Only {self.settings.capacity_of(mt)} items are supported",
            )
            self._ack(msg, addr, mavlink.MAV_MISSION_NO_SPACE, mt)
            return
        if msg.count == 0:
            self._commit(mt, ())
            self._ack(msg, addr, mavlink.MAV_MISSION_ACCEPTED, mt)
            return
        up = _Upload(mt, msg.count, src, addr, items=[], last_receive=self.host.wall_time())
        self._uploads[mt] = up
        self._request(up)

    def _on_item(self, msg: Any, addr: Any) -> None:
        mt = getattr(msg, "mission_type", MISSION)
        up = self._uploads.get(mt)
        if up is None:
            self._ack(msg, addr, mavlink.MAV_MISSION_ERROR, mt)
            return
        if msg.seq != up.request_i:
            self._ack(msg, addr, mavlink.MAV_MISSION_INVALID_SEQUENCE, mt)
            return
        if (msg.get_srcSystem(), msg.get_srcComponent()) != up.src:
            self._ack(msg, addr, mavlink.MAV_MISSION_DENIED, mt)
            return
        if msg.get_type() == "MISSION_ITEM" and not self._item_warned:
            self._item_warned = True
            self.host.statustext(
                mavlink.MAV_SEVERITY_WARNING, "got MISSION_ITEM; GCS should send MISSION_ITEM_INT"
            )
        stored = stored_form(Item.from_message(msg))
        if isinstance(stored, int):
            self._end_upload(up)
            self._ack(msg, addr, stored, mt)
            return
        item = stored
        assert up.items is not None
        up.items.append(item)
        up.addr = addr
        up.last_receive = self.host.wall_time()
        up.resends = 0
        up.request_i += 1
        faults = self.host.faults
        if up.request_i >= up.count:
            self._end_upload(up)
            fault = faults.fire(FaultKind.FINAL_ACK_ERROR, 0, mt)
            if fault is not None:
                self._ack(msg, addr, fault.result, mt)
                return
            self._commit(mt, tuple(up.items))
            if faults.fire(FaultKind.FINAL_ACK_NO_RESPONSE, 0, mt) is None:
                self._ack(msg, addr, mavlink.MAV_MISSION_ACCEPTED, mt)
            return
        early = faults.fire(FaultKind.FINAL_ACK_EARLY, up.request_i, mt)
        if early is not None:
            self._end_upload(up)
            self._commit(mt, tuple(up.items))
            self._ack(msg, addr, mavlink.MAV_MISSION_ACCEPTED, mt)
            return
        self._request(up)

    def _commit(self, mission_type: int, items: tuple[Item, ...]) -> None:
        self.items[mission_type] = items
        self.uploads_completed += 1
        self.host.mission_changed(mission_type)

    # ---- download ------------------------------------------------------------------------
    def _on_request_list(self, msg: Any, addr: Any) -> None:
        mt = getattr(msg, "mission_type", MISSION)
        if mt not in MISSION_TYPES:
            self._ack(msg, addr, mavlink.MAV_MISSION_UNSUPPORTED, mt)
            return
        if self.receiving(mt):
            self._ack(msg, addr, mavlink.MAV_MISSION_DENIED, mt)
            return
        if self.host.faults.fire(FaultKind.LIST_NO_RESPONSE, 0, mt) is not None:
            return
        count = self.host.mav.mission_count_encode(
            msg.get_srcSystem(), msg.get_srcComponent(), len(self.items[mt]), mt
        )
        self.host.send(count, addr)

    def _on_request(self, msg: Any, addr: Any) -> None:
        """MISSION_REQUEST(_INT) during a download: the stored item ``msg.seq`` as ArduPilot's
        ``MissionItemProtocol::handle_mission_request_int`` sends it (seq 0 of a mission is
        home; past the end, MISSION_COUNT with the real size then MAV_MISSION_ERROR; the
        legacy MISSION_REQUEST answered as MISSION_ITEM, once warned), unless a scripted
        fault (no answer, an error ack, the wrong sequence) says otherwise; DENIED while an
        upload of that type is under way."""
        mt = getattr(msg, "mission_type", MISSION)
        if mt not in MISSION_TYPES:
            self._ack(msg, addr, mavlink.MAV_MISSION_UNSUPPORTED, mt)
            return
        if self.receiving(mt):
            self._ack(msg, addr, mavlink.MAV_MISSION_DENIED, mt)
            return
        faults = self.host.faults
        seq = msg.seq
        if faults.fire(FaultKind.ITEM_NO_RESPONSE, seq, mt) is not None:
            return
        fault = faults.fire(FaultKind.ITEM_ERROR_ACK, seq, mt)
        if fault is not None:
            self._ack(msg, addr, fault.result, mt)
            return
        if faults.fire(FaultKind.ITEM_WRONG_SEQ, seq, mt) is not None:
            seq += 1
        items = self.items[mt]
        if mt == MISSION and seq == 0 and seq == msg.seq:
            it = self.host.home_item()  # always readable (read_cmd_from_storage index 0)
        elif seq < len(items):
            it = items[seq]
        elif seq == msg.seq:
            if mt == MISSION:
                # MissionItemProtocol_Waypoints::get_item: tell the GCS the real size first
                self.host.send(
                    self.host.mav.mission_count_encode(
                        msg.get_srcSystem(), msg.get_srcComponent(), len(items), mt
                    ),
                    addr,
                )
                self._ack(msg, addr, mavlink.MAV_MISSION_ERROR, mt)
            else:
                self._ack(msg, addr, mavlink.MAV_MISSION_INVALID_SEQUENCE, mt)
            return
        else:  # the wrong-sequence fault ran past the end: a blank item, as QGC's mock sends
            it = Item(seq, 0, 0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0.0, mt)
        current = it.current
        if mt == MISSION:
            # get_item marks current when the command id equals the current nav index (sic)
            current = 1 if it.command == self.host.current_seq() else 0
        ts, tc = msg.get_srcSystem(), msg.get_srcComponent()
        if msg.get_type() == "MISSION_REQUEST":
            # convert_MISSION_ITEM_INT_to_MISSION_ITEM: * 1.0e-7f for a location command
            located = it.command in storage.LOCATION_COMMANDS
            x = float(storage._F32(it.x) * storage._F32(1.0e-7)) if located else float(it.x)
            y = float(storage._F32(it.y) * storage._F32(1.0e-7)) if located else float(it.y)
            out = self.host.mav.mission_item_encode(
                ts, tc, seq, it.frame, it.command, current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, x, y, it.z, mt,
            )  # fmt: skip
            if not self._request_warned:
                self._request_warned = True
                self.host.statustext(
                    mavlink.MAV_SEVERITY_WARNING, "got MISSION_REQUEST; use MISSION_REQUEST_INT!"
                )
        else:
            out = self.host.mav.mission_item_int_encode(
                ts, tc, seq, it.frame, it.command, current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, mt,
            )  # fmt: skip
        self.host.send(out, addr)

    # ---- clear / current -----------------------------------------------------------------
    def _on_clear_all(self, msg: Any, addr: Any) -> None:
        mt = getattr(msg, "mission_type", MISSION)
        types = MISSION_TYPES if mt == ALL else (mt,)
        if any(t not in MISSION_TYPES for t in types):
            self._ack(msg, addr, mavlink.MAV_MISSION_UNSUPPORTED, mt)
            return
        if any(self.receiving(t) for t in types):
            self._ack(msg, addr, mavlink.MAV_MISSION_ERROR, mt)
            return
        for t in types:
            # AP_Mission::clear refuses while the mission runs (MAV_MISSION_ERROR)
            if self.host.replace_refused(t) is not None:
                self._ack(msg, addr, mavlink.MAV_MISSION_ERROR, mt)
                return
        for t in types:
            self.items[t] = ()
            self.host.mission_changed(t)
        self._ack(msg, addr, mavlink.MAV_MISSION_ACCEPTED, mt)

    def _on_set_current(self, msg: Any, addr: Any) -> None:
        problem = self.host.set_current(msg.seq)
        if problem is not None:
            self.host.statustext(mavlink.MAV_SEVERITY_WARNING, problem)
