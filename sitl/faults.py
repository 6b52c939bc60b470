"""Faults a fake vehicle can be told to have: link faults and scripted protocol faults.

The protocol faults are those QGroundControl's own mock vehicle offers
(MockLinkMissionItemHandler's FailureMode_t), generalised from "item 0 / item 1" to any
item ``seq`` and from "first time only" to ``times`` (None = always).
"""

from __future__ import annotations

import enum
import random
from dataclasses import dataclass, field


class FaultKind(enum.Enum):
    # upload (ground -> vehicle)
    COUNT_NO_RESPONSE = "count_no_response"  # no MISSION_REQUEST_INT 0 after MISSION_COUNT
    REQUEST_NO_RESPONSE = "request_no_response"  # never request item ``seq``
    REQUEST_WRONG_SEQ = "request_wrong_seq"  # request seq+1 when seq is due
    REQUEST_ERROR_ACK = "request_error_ack"  # error MISSION_ACK instead of requesting ``seq``
    FINAL_ACK_NO_RESPONSE = "final_ack_no_response"  # mission stored, final ACK not sent
    FINAL_ACK_ERROR = "final_ack_error"  # error as the final ACK, mission not stored
    FINAL_ACK_EARLY = "final_ack_early"  # ACCEPTED after ``seq`` items, the rest never asked
    # download (vehicle -> ground)
    LIST_NO_RESPONSE = "list_no_response"  # no MISSION_COUNT after MISSION_REQUEST_LIST
    ITEM_NO_RESPONSE = "item_no_response"  # no MISSION_ITEM_INT for a request of ``seq``
    ITEM_WRONG_SEQ = "item_wrong_seq"  # answer a request for ``seq`` with item seq+1
    ITEM_ERROR_ACK = "item_error_ack"  # error MISSION_ACK instead of item ``seq``


@dataclass
class ProtocolFault:
    """One scripted protocol fault. ``times``: how often it fires (None = every time).

    ``mission_type`` None matches every mission type; ``result`` is the MAV_MISSION_RESULT
    an error ACK carries (default MAV_MISSION_ERROR = 1).
    """

    kind: FaultKind
    seq: int = 0
    times: int | None = None
    result: int = 1
    mission_type: int | None = None
    fired: int = 0

    def matches(self, kind: FaultKind, seq: int, mission_type: int) -> bool:
        if kind is not self.kind:
            return False
        if self.mission_type is not None and self.mission_type != mission_type:
            return False
        if kind not in (FaultKind.COUNT_NO_RESPONSE, FaultKind.LIST_NO_RESPONSE) and (
            seq != self.seq
        ):
            return False
        return self.times is None or self.fired < self.times


@dataclass
class Faults:
    """A vehicle's faults; change any field at run time (the loop reads them per packet).

    ``loss``: fraction of datagrams dropped in each direction (seeded by ``seed``);
    ``latency_s``: added one-way delay in each direction; ``dead``: the vehicle neither
    answers nor sends anything (heartbeats included); ``protocol``: scripted faults.
    """

    loss: float = 0.0
    latency_s: float = 0.0
    dead: bool = False
    seed: int = 0
    protocol: list[ProtocolFault] = field(default_factory=list)
    _rng: random.Random = field(default=None, repr=False, compare=False)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if not 0.0 <= self.loss <= 1.0:
            raise ValueError(f"loss must be a fraction in [0, 1] (got {self.loss})")
        if self.latency_s < 0:
            raise ValueError(f"latency_s must be >= 0 (got {self.latency_s})")
        self._rng = random.Random(self.seed)

    def reseed(self, seed: int) -> None:
        self.seed = seed
        self._rng = random.Random(seed)

    def drop(self) -> bool:
        """Whether this datagram is lost (one seeded draw per datagram and direction)."""
        return self.loss > 0.0 and self._rng.random() < self.loss

    def fire(self, kind: FaultKind, seq: int = 0, mission_type: int = 0) -> ProtocolFault | None:
        """The armed protocol fault of this kind for ``seq``, counted as fired; else None."""
        for fault in self.protocol:
            if fault.matches(kind, seq, mission_type):
                fault.fired += 1
                return fault
        return None

    def add(self, kind: FaultKind, seq: int = 0, times: int | None = None, **kw: int) -> None:
        self.protocol.append(ProtocolFault(kind, seq=seq, times=times, **kw))

    def clear_protocol(self) -> None:
        self.protocol.clear()
