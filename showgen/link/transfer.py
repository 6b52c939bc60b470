"""What every transfer with a vehicle shares: its retry policy, its failure, its costs, the
inbox that drives its steps, and the contract of the vehicle (and link) the steps talk to.

A transfer step is a generator that yields how long it waits for the next message and is
sent that message (None: the wait ran out); ``Inbox.run`` drives it. The steps
(``mission_transfer``, ``param_transfer``) reach the vehicle only through ``TransferPeer``,
which ``protocol.Vehicle`` is.
"""

from __future__ import annotations

import asyncio
import math
from collections import deque
from collections.abc import Generator
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

from ..model import MissionItem
from .wire import Codec

_TIMER_SLACK_S = 0.001  # a wait's timer may fire this early (the loop's clock resolution)
_CLOCK_GRANULARITY_S = 0.001  # RFC 6298's G: the event loop's timers are this coarse
_T = TypeVar("_T")


class RttEstimator:
    """One vehicle's round trip, as RFC 6298 estimates a TCP peer's (section 2).

    The first sample R sets SRTT = R and RTTVAR = R/2; each later one RTTVAR = 3/4 RTTVAR +
    1/4 |SRTT - R|, then SRTT = 7/8 SRTT + 1/8 R; RTO = SRTT + max(G, 4 RTTVAR), at most
    ``RTO_MAX_S``. G is the clock's granularity (1 ms, the loop's timers) unless the caller
    gives a coarser one: the vehicles' waits take ``RetryPolicy.floor_s`` (a loaded machine's
    scheduling delay is the granularity of an answer), so even a link whose round trip never
    varies (a radio's fixed latency) is waited for that much longer than it takes. RFC 6298's
    1 s lower bound is not taken (the floor is). Only samples from exchanges sent once are
    given (Karn's rule: a re-sent request's answer may be the first one's)."""

    __slots__ = ("srtt", "rttvar", "samples")

    RTO_MAX_S = 10.0

    def __init__(self) -> None:
        self.srtt: float | None = None  # smoothed round trip (s); None before any sample
        self.rttvar = 0.0
        self.samples = 0

    def sample(self, rtt_s: float) -> None:
        """One round trip, request sent once -> its answer (s)."""
        srtt = self.srtt
        if srtt is None:
            self.srtt, self.rttvar = rtt_s, rtt_s / 2
        else:
            self.rttvar = 0.75 * self.rttvar + 0.25 * abs(srtt - rtt_s)
            self.srtt = 0.875 * srtt + 0.125 * rtt_s
        self.samples += 1

    def rto(self, granularity_s: float = _CLOCK_GRANULARITY_S) -> float | None:
        """The retransmission timeout (s) for a clock granularity G of ``granularity_s``;
        None before the first sample."""
        if self.srtt is None:
            return None
        return min(self.RTO_MAX_S, self.srtt + max(granularity_s, 4 * self.rttvar))


@dataclass(frozen=True)
class RetryPolicy:
    """Timeouts and retries of the mission protocol (defaults: the MAVLink devguide's).

    The devguide (https://mavlink.io/en/services/mission.html, "Timeouts and Retries"): "A
    timeout should be set for all messages that require a response. If the expected response
    is not received before the timeout then the message must be resent." It gives the
    *recommended* values: 1500 ms by default, 250 ms for mission items, at most 5 retries.
    They are the client's (our) choice, not a rule the vehicle relies on: the vehicle keeps
    its own timers (ArduPilot re-requests an item after 1 s and cancels after 8 s without
    one), a re-send only ever reaches it sooner than the devguide's wait would, and a
    duplicate is recoverable by the protocol itself (an item out of sequence is dropped and
    the expected one requested again; ArduPilot answers MAV_MISSION_INVALID_SEQUENCE and goes
    on). The parameter protocol gives no value; PARAM_SET waits the default timeout here.

    So each wait is the devguide's until the vehicle has shown its round trip, then the
    round trip's retransmission timeout (RFC 6298, ``RttEstimator``, with ``floor_s`` as its
    granularity G) where that is shorter: ``min(devguide, max(floor_s, RTO))``. ``floor_s``
    (40 ms) sits above a loaded machine's scheduling delays: on this project's 2-core machine
    with four CPU-bound processes beside a 20-vehicle fleet, 99.9 % of 22,500 loopback
    answers came within 31 ms, 0.09 % took longer than 40 ms, and those spread out to
    126 ms (0.09 % past 50 ms, 0.01 % past 100 ms: a higher floor saves few re-sends); a
    re-send that was needless costs one duplicate the vehicle ignores. Past half the retries
    the wait doubles (``item_wait_s``, ``step_wait_s``) from the adapted base, never longer
    than the devguide's wait would be then. A shorter wait never makes a step give up
    sooner: it re-sends until both its retries and the time the devguide's waits would take
    for them (``give_up_s``) are used. One wait is not adapted: after the vehicle NACKed our
    re-sent item (it has it), its own re-request moves the upload on, not our re-sends.

    ``retries`` is the devguide's 5 on a clean link. On a lossy one (the loss measured from
    the gaps in the vehicle's MAVLink packet sequence numbers) a step gets as many retries as
    make its failure less likely than ``step_failure`` (at most ``max_retries``): 30 % loss
    each way needs 20, where 5 would fail one step in 57. A vehicle that answers nothing
    on a clean link is still given up after the devguide's 5 retries' time.
    ``restarts``: after a step used up its retries, the whole transfer starts again (keeping
    what a download already holds) — only if the failed attempt made progress.
    """

    timeout_s: float = 1.5
    item_timeout_s: float = 0.25
    retries: int = 5
    restarts: int = 8
    step_failure: float = 1e-6
    max_retries: int = 30
    floor_s: float = 0.04

    def retries_at(self, loss: float) -> int:
        """Retries of one step when a fraction ``loss`` of datagrams is lost each way."""
        loss = min(max(loss, 0.0), 0.95)
        p_try = 1.0 - (1.0 - loss) ** 2  # the request or its answer is lost
        if p_try <= 0.0:
            return self.retries
        tries = math.ceil(math.log(self.step_failure) / math.log(p_try))
        return max(self.retries, min(self.max_retries, tries - 1))

    def adapted_s(self, spec_s: float, rto: float | None) -> float:
        """The base of a wait whose devguide value is ``spec_s``: that value before any round
        trip was measured (``rto`` None), else ``min(spec_s, max(floor_s, rto))``."""
        if rto is None:
            return spec_s
        return min(spec_s, max(self.floor_s, rto))

    def item_wait_s(self, tries: int, loss: float = 0.0, rto: float | None = None) -> float:
        """Wait for an answer about one item after ``tries`` re-sends: the devguide's 250 ms
        (shorter once ``rto`` shows the vehicle answers sooner: ``adapted_s``); past half the
        retries a lossy link needs, doubled each time (at most 2 s), so a fleet that is slow
        to answer (loaded, a stalled process) is not flooded with duplicates."""
        steady = max(1, self.retries_at(loss) // 2)
        factor = 2 ** max(0, tries - steady)
        base = self.adapted_s(self.item_timeout_s, rto)
        return min(base * factor, max(2.0, self.item_timeout_s))

    def step_wait_s(self, tries: int, loss: float = 0.0, rto: float | None = None) -> float:
        """Wait for the answer to a step's request (MISSION_COUNT, MISSION_REQUEST_LIST,
        PARAM_SET) after ``tries`` re-sends: the devguide's 1500 ms; once ``rto`` shows a
        faster vehicle, ``adapted_s``, doubled past half the retries up to the 1500 ms."""
        base = self.adapted_s(self.timeout_s, rto)
        if base >= self.timeout_s:
            return self.timeout_s
        steady = max(1, self.retries_at(loss) // 2)
        return min(base * 2 ** max(0, tries - steady), self.timeout_s)

    def give_up_s(self, retries: int, loss: float = 0.0, item: bool = False) -> float:
        """How long one request is re-sent before its step fails: what ``retries`` re-sends
        take at the devguide's waits (``item``: the item wait and its doubling)."""
        if item:
            return sum(self.item_wait_s(t, loss) for t in range(retries + 1))
        return self.timeout_s * (retries + 1)

    def stall_s(self, loss: float = 0.0) -> float:
        """How long a transfer may go without progress before it is abandoned."""
        return self.timeout_s * (self.retries_at(loss) + 1)


def sends_left(
    peer: TransferPeer, policy: RetryPolicy, sends: int, first_at: float, item: bool
) -> bool:
    """Whether a request sent ``sends`` times, first at loop time ``first_at``, goes out
    again: while its retries last, and after them while the devguide's waits for them would
    still run (``RetryPolicy.give_up_s``): a shorter wait re-sends more often in that time,
    it never gives up sooner."""
    retries = peer.retries(policy)
    if sends <= retries:
        return True
    elapsed = asyncio.get_running_loop().time() - first_at
    return elapsed < policy.give_up_s(retries, peer.link_loss(), item)


class TransferFailed(Exception):
    """A mission transfer that did not complete: ``kind`` is 'timeout', 'rejected' or
    'protocol'; ``step`` says where; ``result`` is the MAV_MISSION_RESULT name if rejected."""

    def __init__(self, kind: str, step: str, message: str, result: str | None = None) -> None:
        super().__init__(message)
        self.kind = kind
        self.step = step
        self.result = result
        self.progressed = False  # set by an attempt that got further than the one before
        self.highest = -1  # upload: the highest item the vehicle requested so far


@dataclass
class TransferStats:
    """What one vehicle's transfers cost: retries we made, and the vehicle's recoverable NACKs."""

    retries: int = 0  # messages we re-sent after a timeout
    restarts: int = 0  # transfers started again after a step ran out of retries
    invalid_sequence: int = 0  # ArduPilot's NACK for an unrequested item: recoverable
    rerequests: int = 0  # items the vehicle asked for again (it missed our answer)
    sent: int = 0
    received: int = 0
    acked: bool = True  # False: the final MISSION_ACK never came (the read-back decides)
    notes: list[str] = field(default_factory=list)
    retries_by_step: dict[str, int] = field(default_factory=dict)

    def count_retry(self, step: str) -> None:
        self.retries_by_step[step] = self.retries_by_step.get(step, 0) + 1


class Inbox:
    """A vehicle's mission-protocol messages, handed straight to the transfer in progress.

    A transfer step is a generator that yields how long it waits for the next message and
    is sent that message (None: the wait ran out). The link's ``datagram_received`` drives
    it synchronously: no future, timer, task wake-up or loop turn per message. One timer per
    vehicle, re-armed lazily (a later deadline waits for the one armed to fire), ends waits;
    the awaiting coroutine wakes once per step. Messages that arrive while no step waits are
    queued for the next (as an asyncio queue would hold them)."""

    __slots__ = ("_loop", "_queue", "_gen", "_fut", "_deadline", "_timer", "_timer_at")

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self._queue: deque[Any] = deque()
        self._gen: Generator[float, Any, Any] | None = None
        self._fut: asyncio.Future[Any] | None = None
        self._deadline = 0.0
        self._timer: asyncio.TimerHandle | None = None
        self._timer_at = 0.0

    def put(self, msg: Any) -> None:
        if self._gen is not None:
            self._advance(msg)
        else:
            self._queue.append(msg)

    async def run(self, gen: Generator[float, Any, _T]) -> _T:
        """Drive the step ``gen`` to its end; its return value (or exception)."""
        fut: asyncio.Future[_T] = self._loop.create_future()
        self._gen, self._fut = gen, fut
        self._advance(None)  # runs it to its first wait
        try:
            return await fut
        finally:
            if self._gen is gen:  # cancelled while waiting
                self._gen = self._fut = None
                gen.close()

    def close(self) -> None:
        """Stop: no step waits any more (the transfer ended), nothing queued is kept."""
        self._queue.clear()
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    def _advance(self, msg: Any) -> None:
        gen, fut = self._gen, self._fut
        assert gen is not None and fut is not None
        queue = self._queue
        try:
            wait = gen.send(msg)
            while True:
                if queue:
                    wait = gen.send(queue.popleft())
                elif wait <= 0:
                    wait = gen.send(None)
                else:
                    break
        except StopIteration as stop:
            self._gen = self._fut = None
            if not fut.done():
                fut.set_result(stop.value)
            return
        except Exception as exc:  # noqa: BLE001 (handed to the awaiting coroutine)
            self._gen = self._fut = None
            if not fut.done():
                fut.set_exception(exc)
            return
        deadline = self._loop.time() + wait
        self._deadline = deadline
        timer = self._timer
        if timer is not None:
            if self._timer_at <= deadline:
                return  # fires first; re-armed then for what is left
            timer.cancel()
        self._timer_at = deadline
        self._timer = self._loop.call_at(deadline, self._expire)

    def _expire(self) -> None:
        self._timer = None
        if self._gen is None:
            return
        deadline = self._deadline
        if self._loop.time() + _TIMER_SLACK_S < deadline:
            self._timer_at = deadline
            self._timer = self._loop.call_at(deadline, self._expire)
            return
        self._advance(None)


class PeerLink(Protocol):
    """What a transfer's steps use of the network link (``protocol.NetworkLink``)."""

    codec: Codec

    def rto(self) -> float: ...


class TransferPeer(Protocol):
    """What a transfer's steps use of the vehicle they talk to (``protocol.Vehicle``)."""

    link: PeerLink
    inbox: Inbox | None
    stats: TransferStats
    last_item_sent_at: float

    def target(self) -> tuple[int, int]: ...
    def wait_s(self, policy: RetryPolicy, tries: int, item: bool) -> float: ...
    def rtt_sample(self, rtt_s: float) -> None: ...
    def spurious_resend(self, wait_s: float) -> None: ...
    def send(self, msg: Any) -> None: ...
    def send_item(self, items: tuple[MissionItem, ...], seq: int) -> None: ...
    def send_frame(self, packet: bytes) -> None: ...
    def check_live(self) -> None: ...
    def retries(self, policy: RetryPolicy) -> int: ...
    def stall_s(self, policy: RetryPolicy) -> float: ...
    def link_loss(self) -> float: ...
    def clean_link(self) -> bool: ...
