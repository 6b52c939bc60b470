"""Upload many drones' missions concurrently, each verified by reading it back.

``upload_jobs`` is the engine (plain jobs in, one DroneResult per job out); the CLI side
(manifest, files, fleet.yaml, table, JSON) is in ``cli.py`` of this package.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from dataclasses import dataclass, field

from ..errors import ShowgenError
from ..model import MissionItem
from .fleet_file import FleetFile
from .protocol import NetworkLink, Vehicle
from .transfer import RetryPolicy, TransferFailed
from .wire import (
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_NAMES,
    Codec,
    first_difference,
)


@dataclass(frozen=True)
class DroneJob:
    """One drone's upload: where it is and what it must hold afterwards."""

    drone_id: int
    network: int
    sysid: int
    items: tuple[MissionItem, ...]
    fence: tuple[MissionItem, ...] | None = None
    # ArduPilot answers a read-back of seq 0 with the home it holds now (set from GPS), not
    # what was uploaded: that item's position is then checked to within this many metres
    # of the file's launch slot (None: exact, like every other field).
    home_tolerance_m: float | None = None
    dialect: str = "ardupilot"  # whose storage rules the read-back is compared in
    params: tuple[tuple[str, float], ...] = ()  # the parameter sheet, sorted by name
    params_mode: str = "skip"  # "set" | "check" | "skip"


@dataclass
class DroneResult:
    """How one drone's upload ended. ``result``: 'verified' or 'failed'; ``failure``: a short
    code ('no_heartbeat', 'armed', 'rejected', 'timeout', 'readback_differs', 'protocol');
    ``reason``: the operator's sentence."""

    drone_id: int
    network: int
    sysid: int
    items: int
    result: str = "failed"
    failure: str | None = None
    reason: str = ""
    time_s: float = 0.0
    retries: int = 0
    restarts: int = 0
    invalid_sequence: int = 0
    fence_items: int | None = None
    notes: list[str] = field(default_factory=list)
    retries_by_step: dict[str, int] = field(default_factory=dict)
    # the vehicle's retransmission timeout at the end (RFC 6298, from ``rtt_samples`` round
    # trips; None: none measured): its waits were min(the devguide's, this), at least the floor
    rto_s: float | None = None
    rtt_samples: int = 0

    @property
    def verified(self) -> bool:
        return self.result == "verified"

    def as_dict(self) -> dict[str, object]:
        return {
            "drone": self.drone_id,
            "network": self.network,
            "sysid": self.sysid,
            "items": self.items,
            "fence_items": self.fence_items,
            "result": self.result,
            "failure": self.failure,
            "reason": self.reason,
            "time_s": round(self.time_s, 3),
            "retries": self.retries,
            "restarts": self.restarts,
            "invalid_sequence": self.invalid_sequence,
            "retries_by_step": dict(self.retries_by_step),
            "rto_ms": None if self.rto_s is None else round(self.rto_s * 1e3, 1),
            "rtt_samples": self.rtt_samples,
            "notes": list(self.notes),
        }


@dataclass
class UploadTimings:
    """Where the time went, for benchmarks: wall time and the link counters."""

    wall_s: float = 0.0
    heartbeat_wait_s: float = 0.0  # until the last heard vehicle was heard
    datagrams_in: int = 0
    datagrams_out: int = 0
    stray: int = 0


def compare_items(
    expected: tuple[MissionItem, ...],
    actual: tuple[MissionItem, ...],
    mission_type: int,
    home_tolerance_m: float | None = None,
    notes: list[str] | None = None,
    dialect: str | None = None,
) -> str | None:
    """None if the vehicle holds ``expected``; else the first difference in words.

    With ``dialect`` ("ardupilot" or "px4") each item is compared in that autopilot's
    canonical terms (``showgen.files.canonical``): the fields it stores, at its precision,
    in the frame it returns; a field it drops is not compared. Without, every field is
    compared float32-exact (NaN equal to NaN), ``current`` excepted. With
    ``home_tolerance_m``, item 0 of a mission (ArduPilot's home) may differ in x, y, z by up
    to that distance (horizontal; 10 m vertical) — the vehicle reports its own home there;
    how far it is from the launch slot goes to ``notes``, and farther is a failure.
    """
    from ..files.canonical import NotStorable, canonical_item, compare_stored

    kind = MISSION_TYPE_NAMES.get(mission_type, str(mission_type))
    if len(actual) != len(expected):
        return f"{kind} read-back holds {len(actual)} items, the file {len(expected)}"
    for want, got in zip(expected, actual, strict=True):
        # What we send carries mission_type on the wire; the file's items may leave it 0.
        want = _as_type(want, mission_type)
        if home_tolerance_m is not None and want.seq == 0 and mission_type == MISSION_TYPE_MISSION:
            problem = _home_difference(want, got, home_tolerance_m, notes, dialect is not None)
            if problem is not None:
                return f"{kind} read-back differs at item 0 (home): {problem}"
            continue
        if dialect is not None:
            try:
                stored = canonical_item(want, dialect)
            except NotStorable as exc:
                return f"{kind} item {want.seq} cannot be stored by {dialect}: {exc}"
            d = compare_stored(want, got, stored)
            if d is not None:
                return f"{kind} read-back differs at {d.describe()}"
            continue
        diff = first_difference(want, got)
        if diff is not None:
            name, a, b = diff
            return f"{kind} read-back differs at item {want.seq} field {name}: file {a!r}, vehicle {b!r}"
    return None


_HOME_VERTICAL_TOLERANCE_M = 10.0  # GPS altitude at arming is coarser than its position


def _home_difference(
    want: MissionItem,
    got: MissionItem,
    tolerance_m: float,
    notes: list[str] | None,
    canonical: bool = False,
) -> str | None:
    from dataclasses import replace

    import pymap3d

    from ..files.mavcmd import MAV_CMD_NAV_WAYPOINT

    if canonical:
        # AP_Mission::read_cmd_from_storage(0): a NAV_WAYPOINT at the vehicle's home; none
        # of the uploaded item 0 comes back, so only its position is checked
        if int(got.command) != MAV_CMD_NAV_WAYPOINT:
            return f"field command: file {int(want.command)}, vehicle {int(got.command)}"
    else:
        diff = first_difference(replace(want, x=got.x, y=got.y, z=got.z), got)
        if diff is not None:
            name, a, b = diff
            return f"field {name}: file {a!r}, vehicle {b!r}"
        if first_difference(want, got) is None:
            return None
    e, n, u = pymap3d.geodetic2enu(
        got.x / 1e7, got.y / 1e7, got.z, want.x / 1e7, want.y / 1e7, want.z
    )
    horizontal = float((e * e + n * n) ** 0.5)
    if horizontal > tolerance_m or abs(float(u)) > _HOME_VERTICAL_TOLERANCE_M:
        return (
            f"the vehicle's home is {horizontal:.2f} m from its launch slot ({float(u):+.1f} m up); "
            f"more than {tolerance_m:.2f} m: is the drone on the right slot?"
        )
    if notes is not None:
        notes.append(
            f"home (seq 0) as the vehicle holds it: {horizontal:.2f} m from the launch slot, "
            f"{float(u):+.1f} m up"
        )
    return None


def _as_type(item: MissionItem, mission_type: int) -> MissionItem:
    if item.mission_type == mission_type:
        return item
    from dataclasses import replace

    return replace(item, mission_type=mission_type)


async def _run_drone(
    job: DroneJob,
    vehicle: Vehicle,
    gate: asyncio.Semaphore,
    *,
    heartbeat_deadline: float,
    heartbeat_timeout_s: float,
    force_armed: bool,
    policy: RetryPolicy,
) -> DroneResult:
    """One drone's upload: wait for its HEARTBEAT (until ``heartbeat_deadline``, loop time),
    refuse a sysid heard from two sources or an armed vehicle (unless ``force_armed``), then,
    holding a place of ``gate``: the parameter sheet (set or checked), the mission and the
    fence, each written and read back and compared in the autopilot's storage terms, the
    armed state checked afresh before each write and read-back. Returns the drone's
    ``DroneResult`` ("verified", or the failure and its reason in words, with the retries)."""
    loop = asyncio.get_running_loop()
    res = DroneResult(job.drone_id, job.network, job.sysid, len(job.items))
    if job.fence is not None:
        res.fence_items = len(job.fence)
    try:
        await asyncio.wait_for(vehicle.heard.wait(), max(0.0, heartbeat_deadline - loop.time()))
    except TimeoutError:
        res.failure = "no_heartbeat"
        res.reason = (
            f"no HEARTBEAT from network {job.network} sysid {job.sysid} "
            f"within {heartbeat_timeout_s:g} s"
        )
        if vehicle.bad_signatures:
            res.reason += (
                f" ({vehicle.bad_signatures} of its packets are signed with another key than "
                "--signing-key, or corrupted)"
            )
        if vehicle.unsigned:
            res.reason += (
                f" ({vehicle.unsigned} unsigned packets with its sysid were refused: "
                "--signing-key requires every packet signed; --allow-unsigned loosens that)"
            )
        res.reason += _signing_hint(vehicle) if not vehicle.unsigned else ""
        return res
    problem = vehicle.conflict()
    if problem is not None:
        res.failure, res.reason = "duplicate_sysid", problem
        return res
    if vehicle.armed and not force_armed:
        res.failure = "armed"
        res.reason = "vehicle is armed: left alone (--force-armed to upload anyway)"
        return res
    async with gate:
        t0 = loop.time()
        vehicle.begin()
        try:
            # the armed state from a heartbeat sent after this moment, right before the first
            # write (the parameters, then MISSION_COUNT), and again before the read-back
            await _fresh_check(vehicle, job, force_armed, "before writing to it")
            if job.params and job.params_mode != "skip":
                await _parameters(vehicle, job, policy, res)
            transfers = [(MISSION_TYPE_MISSION, job.items)]
            if job.fence is not None:
                transfers.append((MISSION_TYPE_FENCE, job.fence))
            for mission_type, items in transfers:
                if mission_type != MISSION_TYPE_MISSION:
                    await _fresh_check(vehicle, job, force_armed, "before MISSION_COUNT")
                vehicle.stats.acked = True
                await vehicle.upload(items, mission_type, policy)
                acked = vehicle.stats.acked
                await _fresh_check(vehicle, job, force_armed, "before the read-back")
                held = await vehicle.download(mission_type, policy)
                vehicle.check_live()
                diff = compare_items(
                    items,
                    held,
                    mission_type,
                    job.home_tolerance_m,
                    vehicle.stats.notes,
                    dialect=_storage_rules(vehicle, job),
                )
                if diff is not None:
                    res.failure = "readback_differs"
                    res.reason = diff
                    if not acked:
                        res.reason += " (the vehicle never sent the final MISSION_ACK)"
                    return res
            res.result = "verified"
            res.failure = None
            res.reason = ""
        except TransferFailed as exc:
            res.failure = exc.kind
            res.reason = str(exc)
            if exc.kind == "timeout":
                res.reason = f"timed out: {exc}" + _signing_hint(vehicle)
        finally:
            vehicle.end()
            res.time_s = loop.time() - t0
            st = vehicle.stats
            res.retries = st.retries
            res.restarts = st.restarts
            res.invalid_sequence = st.invalid_sequence
            res.notes = list(st.notes)
            res.retries_by_step = dict(st.retries_by_step)
            res.rto_s = vehicle.rtt.rto(policy.floor_s)
            res.rtt_samples = vehicle.rtt.samples
    return res


def _storage_rules(vehicle: Vehicle, job: DroneJob) -> str | None:
    """Whose storage rules the read-back is held to: the autopilot's own heartbeat says
    (ArduPilot or PX4); any other (a generic MAVLink vehicle) is compared field for field."""
    from .wire import mavlink

    hb = vehicle.heartbeat
    kind = getattr(hb, "autopilot", None)
    rules = {
        mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA: "ardupilot",
        mavlink.MAV_AUTOPILOT_PX4: "px4",
    }.get(kind)
    if rules is None:
        note = "read-back compared field for field (the vehicle is neither ArduPilot nor PX4)"
        if note not in vehicle.stats.notes:
            vehicle.stats.notes.append(note)
    elif rules != job.dialect:
        note = f"the vehicle runs {rules}, the mission set was built for {job.dialect}"
        if note not in vehicle.stats.notes:
            vehicle.stats.notes.append(note)
    return rules


def _signing_hint(vehicle: Vehicle) -> str:
    """Why a vehicle may not answer: it signs and we do not, or it does not and we require."""
    if not vehicle.link.codec.signed and vehicle.signed_seen:
        return (
            " (the vehicle signs its packets (MAVLink 2 signing) and ignores unsigned ones: "
            "give --signing-key)"
        )
    if vehicle.link.codec.signed and vehicle.unsigned:
        return (
            f" ({vehicle.unsigned} unsigned packets from it were refused: --signing-key "
            "requires signed packets)"
        )
    return ""


#: How long to wait for a heartbeat sent after the armed check starts: ArduPilot sends one a
#: second, so this is that many heartbeats (a lossy link loses some: at 30 % loss, three in a
#: row 2.7 % of the time, eight 0.007 %).
FRESH_HEARTBEAT_S = 8.0


async def _fresh_check(vehicle: Vehicle, job: DroneJob, force_armed: bool, when: str) -> None:
    hb = await vehicle.fresh_heartbeat(FRESH_HEARTBEAT_S)
    if hb is None:
        raise TransferFailed(
            "no_heartbeat",
            when,
            f"no fresh HEARTBEAT {when} ({FRESH_HEARTBEAT_S:g} s): the vehicle went silent",
        )
    vehicle.check_live()
    if vehicle.armed and not force_armed:
        raise TransferFailed(
            "armed", when, f"the vehicle is armed ({when}): nothing more sent to it"
        )


async def _parameters(
    vehicle: Vehicle, job: DroneJob, policy: RetryPolicy, res: DroneResult
) -> None:
    """Set (or check) every parameter of the sheet; verified by the PARAM_VALUE answer."""
    import numpy as np

    for name, value in job.params:
        got = await vehicle.param(name, value if job.params_mode == "set" else None, policy)
        if np.float32(got) != np.float32(value):
            verb = "set to" if job.params_mode == "set" else "expected"
            raise TransferFailed(
                "param",
                f"parameter {name}",
                f"parameter {name}: {verb} {value!r}, the vehicle holds {got!r}",
            )
    vehicle.stats.notes.append(
        f"{len(job.params)} parameters {'set' if job.params_mode == 'set' else 'checked'}"
    )


async def upload_jobs_async(
    jobs: list[DroneJob],
    fleet: FleetFile,
    *,
    signing_key: bytes | None = None,
    force_armed: bool = False,
    concurrency: int = 32,
    heartbeat_timeout_s: float = 10.0,
    policy: RetryPolicy | None = None,
    on_result: Callable[[DroneResult], None] | None = None,
    timings: UploadTimings | None = None,
    allow_unsigned: bool = False,
) -> list[DroneResult]:
    """Upload and verify every job: per drone the parameter sheet (set or checked), the
    mission and the fence, each read back and compared in the autopilot's storage terms.

    Needs a running event loop; ``upload_jobs`` runs it in its own. One UDP socket a network
    (``fleet``), every drone's transfer on it concurrently.

    Parameters
    ----------
    jobs : list of DroneJob
        One a drone: its network (0-based) and sysid (1..250), the mission items (on
        ArduPilot seq 0 is the home), the fence items or None, the parameter sheet and
        ``params_mode``.
    fleet : FleetFile
        How to reach each network (``read_fleet_file``); every job's network must be in it.
    signing_key : bytes or None
        The 32-byte MAVLink 2 signing key: every packet sent is signed and every packet
        heard must be; None: unsigned.
    force_armed : bool
        Upload to armed vehicles too (otherwise they are left alone, ``failure`` "armed").
    concurrency : int
        Transfers in flight per network, at least 1.
    heartbeat_timeout_s : float
        Seconds, from the start, within which each vehicle's HEARTBEAT must be heard.
    policy : RetryPolicy or None
        The mission protocol's timeouts (s) and retries (None: the MAVLink devguide's).
    on_result : callable or None
        Called with each DroneResult as its drone finishes (the CLI's progress lines).
    timings : UploadTimings or None
        Filled in: the wall seconds and the datagram counters.
    allow_unsigned : bool
        With ``signing_key``: accept unsigned packets from vehicles (not recommended).

    Returns
    -------
    list of DroneResult
        In job order: ``result`` "verified" or "failed", the ``failure`` code and the
        operator's ``reason``, the seconds and retries it took.

    Raises
    ------
    ShowgenError
        A bad ``concurrency``, a job's network missing from ``fleet``, a socket that cannot
        open. A drone that fails is a result, not an exception.
    """
    if concurrency < 1:
        raise ShowgenError(f"--concurrency is {concurrency}; it must be at least 1")
    policy = policy or RetryPolicy()
    loop = asyncio.get_running_loop()
    t_start = loop.time()
    by_network: dict[int, list[DroneJob]] = {}
    for job in jobs:
        by_network.setdefault(job.network, []).append(job)
    links: dict[int, NetworkLink] = {}
    try:
        for index, net_jobs in sorted(by_network.items()):
            net = fleet.network(index)
            if net is None:
                raise ShowgenError(f"fleet {fleet.path} has no network {index}")
            sysids = tuple(sorted({j.sysid for j in net_jobs}))
            link = NetworkLink(
                index, net.connection, Codec(signing_key, allow_unsigned=allow_unsigned), sysids
            )
            link.refuse_armed = not force_armed
            await link.open()
            links[index] = link
        gates = {i: asyncio.Semaphore(concurrency) for i in links}
        deadline = loop.time() + heartbeat_timeout_s

        async def one(job: DroneJob) -> DroneResult:
            r = await _run_drone(
                job,
                links[job.network].vehicles[job.sysid],
                gates[job.network],
                heartbeat_deadline=deadline,
                heartbeat_timeout_s=heartbeat_timeout_s,
                force_armed=force_armed,
                policy=policy,
            )
            if on_result is not None:
                on_result(r)
            return r

        results = await asyncio.gather(*(one(j) for j in jobs))
    finally:
        for link in links.values():
            link.close()
    if timings is not None:
        timings.wall_s = loop.time() - t_start
        for link in links.values():
            timings.datagrams_in += link.datagrams_in
            timings.datagrams_out += link.datagrams_out
            timings.stray += link.stray
    return list(results)


def upload_jobs(jobs: list[DroneJob], fleet: FleetFile, **kwargs: object) -> list[DroneResult]:
    """``upload_jobs_async`` in its own event loop."""
    return asyncio.run(upload_jobs_async(jobs, fleet, **kwargs))  # type: ignore[arg-type]
