"""Parameters on the ground side (GCS_Param.cpp on the vehicle): PARAM_SET or
PARAM_REQUEST_READ one name until its PARAM_VALUE comes, as a transfer step."""

from __future__ import annotations

import asyncio
from collections.abc import Generator
from typing import Any

from .transfer import RetryPolicy, TransferFailed, TransferPeer, sends_left
from .wire import mavlink


def _param_id(raw: str | bytes) -> str:
    """PARAM_VALUE's param_id (char[16], NUL-padded when shorter) as text."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0]


def param_steps(
    peer: TransferPeer, name: str, value: float | None, policy: RetryPolicy
) -> Generator[float, Any, float]:
    """PARAM_SET ``name`` to ``value`` (None: PARAM_REQUEST_READ it) until its PARAM_VALUE,
    as a transfer step (``Inbox.run``): a step's wait between sends (``peer.wait_s``: the
    devguide's default 1500 ms until the vehicle's round trip is known), given up as
    ``sends_left`` says. A PARAM_VALUE of another name (a late answer to the step before)
    is passed over; the first of this name ends the step, a late duplicate then goes to
    the next step, which passes it over.

    Parameters
    ----------
    peer : the vehicle.
    name : the ArduPilot parameter name.
    value : the value to set, or None to read it.
    policy : timeouts and retries.

    Returns
    -------
    float
        The value the vehicle reports; TransferFailed (kind 'param') after the retries, as
        ArduPilot does not answer an unknown name.
    """
    loop = asyncio.get_running_loop()
    ts, tc = peer.target()
    pid = name.encode("ascii")
    if value is None:
        msg = mavlink.MAVLink_param_request_read_message(ts, tc, pid, -1)
    else:
        msg = mavlink.MAVLink_param_set_message(
            ts, tc, pid, float(value), mavlink.MAV_PARAM_TYPE_REAL32
        )
    step = f"parameter {name}"
    attempt = 0
    first_at = loop.time()
    while sends_left(peer, policy, attempt, first_at, False):
        peer.check_live()
        if attempt:
            peer.stats.retries += 1
            peer.stats.count_retry("PARAM_SET" if value is not None else "PARAM_REQUEST_READ")
        peer.send(msg)
        sent_at = loop.time()
        until = sent_at + peer.wait_s(policy, attempt, False)
        attempt += 1
        while (left := until - loop.time()) > 0:
            got = yield left
            if got is None:
                break
            if got.get_type() != "PARAM_VALUE":
                continue
            if _param_id(got.param_id) == name:
                if attempt == 1:
                    peer.rtt_sample(loop.time() - sent_at)  # sent once (Karn)
                return float(got.param_value)
    verb = "set" if value is not None else "read"
    raise TransferFailed(
        "param",
        step,
        f"parameter {name}: no PARAM_VALUE after {verb} (sent {attempt} times; "
        "the vehicle may not have this parameter)",
    )
