"""``showgen rehearse``: fly a built show on the fake fleet over loopback, compare with the plan.

Steps: (build the show) -> start ``python -m sitl`` on 127.0.0.1 as a child process ->
upload with the real uploader (verified read-back) -> jump the fleet's clock to shortly
before liftoff -> GUIDED, arm, MISSION_START every drone -> record the telemetry that
crosses the sockets until every drone has landed and disarmed (or a bounded timeout) ->
compare flown with planned -> rehearsal.json and rehearsal.png, atomically.
"""

from __future__ import annotations

import asyncio
import datetime as dt
import math
import socket
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pymap3d

from ..errors import ShowgenError
from ..model import Trajectories
from ..rehearsal_compare import FlownTrack, compare, deviation, deviation_by_segment
from .ground import Ground, prepare, show_times, start_show
from .options import RehearsalOptions
from .rehearsed_show import RehearsedShow, load_rehearsed_show
from .sitl_process import SitlOptions, SitlProcess

REHEARSAL_VERSION = 1
EXIT_OK = 0
EXIT_FAILED = 1  # the rehearsal ran and the flown show broke a limit (cli.EXIT_FAILED)
TELEMETRY_INTERVAL_S = 0.5  # simulated seconds between two positions of one drone, at best
MAX_INTERVAL_S = 2.0  # the sparsest telemetry a rehearsal accepts
# Datagrams a second of wall time the two processes (fleet and ground) deliver on this
# machine (2 cores, shared with other work): measured by benchmarks/rehearse.py. Each drone
# also sends a heartbeat a second and SYSTEM_TIME, MISSION_CURRENT every 5 s; what is left
# is for positions. The default clock speed is the fastest that stays within it.
DATAGRAMS_PER_WALL_S = 3000.0
OTHER_DATAGRAMS_PER_DRONE_S = 1.4
MAX_DEFAULT_SPEED = 20.0
MAX_POSITION_HZ = 50.0  # the fake vehicle's fastest stream (SET_MESSAGE_INTERVAL >= 20 ms)
MAX_START_WAIT_S = 120.0  # the longest wall wait before liftoff the start window may ask


def positions_budget(drones: int) -> float:
    """Positions a wall second the whole fleet can send (at least one a drone)."""
    return max(float(drones), DATAGRAMS_PER_WALL_S - OTHER_DATAGRAMS_PER_DRONE_S * drones)


def default_speed(drones: int, interval_s: float = TELEMETRY_INTERVAL_S) -> float:
    """The fastest clock (1x..20x) at which every drone still reports a position every
    ``interval_s`` simulated seconds within the measured budget."""
    return float(min(MAX_DEFAULT_SPEED, max(1.0, positions_budget(drones) * interval_s / drones)))


def choose_clock(
    drones: int, speed: float | None = None, interval_s: float | None = None
) -> tuple[float, float]:
    """(clock speed, simulated seconds between positions). Without a speed: 0.5 s positions
    if that still allows 5x, else 1 s positions at the speed the budget allows. With a speed:
    the positions thin out (up to one every 2 s) so the fleet is not asked for more than the
    budget (a flooded socket drops more than it delivers)."""
    if speed is None:
        if interval_s is None:
            fine = default_speed(drones, TELEMETRY_INTERVAL_S)
            interval_s = TELEMETRY_INTERVAL_S if fine >= 5.0 else 1.0
        return default_speed(drones, interval_s), float(interval_s)
    if interval_s is None:
        need = max(drones / positions_budget(drones), 1.0 / MAX_POSITION_HZ) * speed
        interval_s = min(MAX_INTERVAL_S, max(TELEMETRY_INTERVAL_S, need))
    return float(speed), float(interval_s)


# ------------------------------------------------------------------ ports


def free_base_port(networks: int) -> int:
    """A base port whose ``networks`` consecutive UDP ports on 127.0.0.1 are all free.

    Never the well-known 14550: another fleet on this machine (a test, a real ground
    station's setup) sends there, and its vehicles would answer our commands. Below the
    kernel's ephemeral range (32768+), so a vehicle's own socket cannot take it meanwhile.
    """
    rng = np.random.default_rng()
    for base in rng.integers(20000, 32000 - networks, 100):
        socks = []
        try:
            for k in range(networks):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", int(base) + k))
            return int(base)
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise ShowgenError(f"no {networks} free consecutive UDP ports on 127.0.0.1")


# ------------------------------------------------------------------ the flight


def _say(opts: RehearsalOptions, text: str) -> None:
    """A step of the rehearsal, to the listener (unless ``quiet``)."""
    if opts.listener is not None and not opts.quiet:
        opts.listener.say(f"rehearse: {text}")


async def _fly(
    rehearsed: RehearsedShow,
    sitl_proc: SitlProcess,
    manifest: Any,
    opts: RehearsalOptions,
    options: SitlOptions,
    interval_s: float,
    timings: dict[str, float],
    log: dict[str, Any],
) -> Ground:
    """The rehearsal's flight, on the fake fleet ``sitl_proc`` runs: upload every mission
    (verified by read-back), open the ground's sockets, ask each drone for its position
    stream, jump the fleet's clock to shortly before liftoff, arm and start each drone in
    AUTO, then wait until every started drone has landed and disarmed (or the rest went
    silent, or the landing grace or the wall-clock budget ran out).

    Writes the seconds of each step into ``timings`` (upload_s, prepare_s, start_s,
    flight_s) and what happened into ``log`` (upload, start_window_s, not_started, notes,
    flight_load, ...). Returns the closed ``Ground`` holding every drone's telemetry;
    raises ShowgenError when the start window is used up or the fleet dies mid-show.
    """
    from ..link import prepare_upload, upload_jobs_async

    loop = asyncio.get_running_loop()
    speed = options.speed
    start_epoch = manifest.start_utc.timestamp()
    t0 = time.monotonic()
    up = prepare_upload(rehearsed.folder, sitl_proc.fleet_yaml)
    results = await upload_jobs_async(list(up.jobs), up.fleet, heartbeat_timeout_s=30.0)
    timings["upload_s"] = time.monotonic() - t0
    verified = [r for r in results if r.verified]
    failed = [r for r in results if not r.verified]
    log["upload"] = {
        "verified": len(verified),
        "failed": [{"drone": r.drone_id, "reason": r.reason} for r in failed],
        "retries": int(sum(r.retries for r in results)),
        "wall_s": round(timings["upload_s"], 2),
    }
    _say(
        opts,
        f"uploaded {len(verified)}/{len(results)} missions, verified by read-back, "
        f"in {timings['upload_s']:.1f} s",
    )

    drones = {(d.network, d.sysid): d.id for d in manifest.drones}
    ground = Ground(up.fleet, drones)
    # the uploader's sockets close on the loop's next turns; then the ports are ours
    for attempt in range(50):
        await asyncio.sleep(0.02)
        try:
            await ground.open()
            break
        except ShowgenError:
            ground.close()
            if attempt == 49:
                raise
    try:
        gate = asyncio.Semaphore(512)  # command round trips in flight
        ok_ids = sorted(r.drone_id for r in verified)
        position_hz = speed / interval_s

        async def streams(drone_id: int) -> tuple[int, bool, str]:
            async with gate:
                ok, why = await prepare(ground.vehicles[drone_id], position_hz)
            return drone_id, ok, why

        t1 = time.monotonic()
        asked = await asyncio.gather(*(streams(d) for d in ok_ids))
        timings["prepare_s"] = time.monotonic() - t1
        # arming and starting take about what preparing took (a few commands a drone, all
        # in flight at once): the clock jumps that far ahead of liftoff, with margin
        go_wall_s = min(
            MAX_START_WAIT_S, 3.0 + 3.0 * timings["prepare_s"] + (5.0 if opts.loss > 0 else 0.0)
        )
        jump_to = -max(5.0, go_wall_s * speed)
        log["start_window_s"] = {"wall": round(go_wall_s, 2), "show": round(jump_to, 2)}
        await asyncio.sleep(0.5)
        before = ground.show_time_s(start_epoch, options.upload_speed)
        if before is not None and before > jump_to:
            # the clock is already past the planned jump (a slow, lossy upload and
            # preparation): the fleet keeps its time and only speeds up, which is fine while
            # the start still has what it needs before liftoff (the fleet never jumps back)
            left_wall = -before / speed
            need_wall = 3.0 + timings["prepare_s"]
            if left_wall < need_wall:
                raise ShowgenError(
                    f"the upload and preparation took {timings['upload_s'] + timings['prepare_s']:.0f} s "
                    f"of the fleet's {options.lead_s:.0f} s lead: {-before:.0f} s of show time "
                    f"({left_wall:.1f} s of wall time at {speed:g}x) are left before liftoff, "
                    f"less than the {need_wall:.0f} s starting the drones takes; nothing was "
                    "flown (rehearse at a lower --speed or --loss)"
                )
            log.setdefault("notes", []).append(
                f"the clock was at {before:.0f} s when the drones were ready, past the planned "
                f"{jump_to:.0f} s: it kept its time and ran at {speed:g}x from there"
            )
            jump_to = before
            log["start_window_s"] = {"wall": round(left_wall, 2), "show": round(before, 2)}
        # skip the wait: the fleet's clock jumps to shortly before liftoff (idle fleet)
        sitl_proc.jump(jump_to)
        t1 = time.monotonic()

        def too_late() -> bool:
            now = ground.show_time_s(start_epoch, speed)
            return now is not None and now > -1.0 * speed  # a wall second of margin

        async def one(drone_id: int) -> tuple[int, bool, str]:
            async with gate:
                ok, why = await start_show(ground.vehicles[drone_id], too_late)
            return drone_id, ok, why

        no_streams = {d: why for d, ok, why in asked if not ok}
        started = await asyncio.gather(*(one(d) for d in ok_ids if d not in no_streams))
        timings["start_s"] = time.monotonic() - t1
        not_started = [{"drone": d, "reason": why} for d, ok, why in started if not ok]
        not_started += [{"drone": d, "reason": why} for d, why in no_streams.items()]
        not_started += [{"drone": r.drone_id, "reason": "upload failed"} for r in failed]
        log["not_started"] = sorted(not_started, key=lambda e: e["drone"])
        now_show = ground.show_time_s(start_epoch, speed)
        log["started_at_show_s"] = None if now_show is None else round(now_show, 2)
        if now_show is not None and now_show > 0:
            log.setdefault("notes", []).append(
                f"starting the fleet ran {now_show:.1f} s past liftoff: the drones not "
                "started in time stayed on the ground (not_started says which)"
            )
        _say(
            opts,
            f"{sum(1 for _, ok, _ in started if ok)} drones armed in AUTO in "
            f"{timings['start_s']:.1f} s; flying at {speed:.3g}x",
        )

        # fly: until every started drone has landed and disarmed, or a bounded timeout
        t_end = float(rehearsed.trajectories.t[-1])
        # landing may run late; and the disarm shows in a heartbeat, 1 Hz of wall time
        # (ArduCopter lands the last 10 m at LAND_SPEED, 0.5 m/s: 20 s)
        grace = max(60.0, 0.25 * t_end, 4.0 * speed)
        flying = [ground.vehicles[d] for d, ok, _ in started if ok]
        t2 = time.monotonic()
        cpu_ground, cpu_fleet = time.process_time(), sitl_proc.cpu_s()
        datagrams = ground.datagrams_in()
        wall_budget = flight_wall_budget_s(
            ground.show_time_s(start_epoch, speed), t_end, grace, speed
        )
        log["flight_wall_budget_s"] = round(wall_budget, 1)
        while True:
            await asyncio.sleep(0.1)
            now_wall = loop.time()
            show_t = ground.show_time_s(start_epoch, speed)
            if all(v.mission_done for v in flying):
                break
            if show_t is not None and show_t > t_end:
                silent = [v for v in flying if not v.mission_done]
                if all(now_wall - v.tel.last_heard_wall_s > 3.0 for v in silent):
                    break  # the rest stopped answering: nothing more will come
            if show_t is not None and show_t > t_end + grace:
                break
            if time.monotonic() - t2 > wall_budget:
                log.setdefault("notes", []).append("stopped at the wall-clock bound")
                break
            if not sitl_proc.alive():
                raise ShowgenError(f"the fake fleet died mid-show: {sitl_proc.log_tail()}")
        timings["flight_s"] = time.monotonic() - t2
        # where the time went in flight: both processes' CPU, one core = 1.0
        fleet_now = sitl_proc.cpu_s()
        log["flight_load"] = {
            "ground_cpu_per_s": round((time.process_time() - cpu_ground) / timings["flight_s"], 3),
            "fleet_cpu_per_s": None
            if fleet_now is None or cpu_fleet is None
            else round((fleet_now - cpu_fleet) / timings["flight_s"], 3),
            "datagrams_per_s": round((ground.datagrams_in() - datagrams) / timings["flight_s"]),
        }
        last = ground.show_time_s(start_epoch, speed)
        log["last_show_time_s"] = None if last is None else round(last, 2)
    except BaseException:
        ground.close()
        raise
    ground.close()
    return ground


def flight_wall_budget_s(
    show_now_s: float | None, t_end_s: float, grace_s: float, speed: float
) -> float:
    """Wall seconds the flight may take from now: the wait before liftoff (the clock is
    ``show_now_s``, negative, when the drones are started), the show, its landing grace,
    at ``speed``; and 30 s of wall time for the last heartbeats. Without a clock reading
    the wait is taken as the longest the start window allows (MAX_START_WAIT_S)."""
    wait = MAX_START_WAIT_S * speed if show_now_s is None else max(0.0, -show_now_s)
    return (wait + t_end_s + grace_s) / speed + 30.0


def _tracks(
    ground: Ground, manifest: Any, rehearsed: RehearsedShow, t_min: float
) -> list[FlownTrack]:
    start_epoch = manifest.start_utc.timestamp()
    o = manifest.origin
    tracks = []
    for d in manifest.drones:
        v = ground.vehicles[d.id]
        tel = v.tel
        t = show_times(tel, start_epoch)
        if len(t):
            lat = np.asarray(tel.lat_e7, dtype=np.float64) / 1e7
            lon = np.asarray(tel.lon_e7, dtype=np.float64) / 1e7
            alt = np.asarray(tel.alt_mm, dtype=np.float64) / 1e3
            e, n, u = pymap3d.geodetic2enu(lat, lon, alt, o.lat_deg, o.lon_deg, o.alt_amsl_m)
            p = np.stack([e, n, u], axis=1)
            keep = np.isfinite(t) & (t >= t_min)
            t, p = t[keep], p[keep]
            t, idx = np.unique(t, return_index=True)  # a duplicate is one sample
            p = p[idx]
        else:
            p = np.zeros((0, 3))
        tracks.append(FlownTrack(d.id, t, p, v.mission_done))
    return tracks


def rehearse(target: str | Path, opts: RehearsalOptions) -> tuple[dict[str, Any], int]:
    """Fly ``target`` on a fake fleet (``python -m sitl``, a child process on 127.0.0.1) and
    compare the telemetry with the plan; write rehearsal.json and rehearsal.png.

    Parameters
    ----------
    target : str or Path
        A show.yaml (built first as ``showgen build --no-report`` does; the plan is its
        choreography) or a built missions/<show> folder (the plan is its missions flown by
        the autopilot model, ``load_rehearsed_show``).
    opts : RehearsalOptions
        The clock ``speed`` (a multiple of real time, (0, 200]; None: as fast as the
        telemetry keeps up), the faults (``loss`` fraction in [0, 1), ``kill`` drones silenced
        mid-show, ``wind``, ``seed``), where to write (``out``; None: the missions folder),
        and who hears the rehearsal as it goes (``listener``, ``on_kept``).

    Returns
    -------
    report : dict
        rehearsal.json's content: ``verdict`` "pass" or "fail" and the ``breaches`` in words,
        the deviation from the plan (metres, show-frame ENU; per drone and per segment), the
        flown minimum separation (m) and where, the arrivals (s late, m off the slot), the
        clock, the faults, the upload, the timings (wall s) and ``written_to``.
    code : int
        ``EXIT_OK`` (0) on a pass, ``EXIT_FAILED`` (1) when the flown show broke a limit.

    Raises
    ------
    ShowgenError
        A bad option or target, a non-ardupilot build, a fleet that cannot start or dies
        mid-show, a start window the upload used up.
    """
    from ..files import read_manifest

    if not 0.0 <= opts.loss < 1.0:
        raise ShowgenError(f"--loss {opts.loss}: give a fraction in [0, 1), e.g. --loss 0.2")
    if opts.speed is not None and not 0.0 < opts.speed <= 200.0:
        raise ShowgenError(f"--speed {opts.speed}: give a multiple of real time in (0, 200]")
    timings: dict[str, float] = {}
    t_all = time.monotonic()
    if opts.out is not None:
        from ..fsio import check_output_folder

        check_output_folder(Path(opts.out), "--out folder")  # before any work
    rehearsed = load_rehearsed_show(target, opts)
    timings["plan_s"] = time.monotonic() - t_all
    manifest = read_manifest(rehearsed.folder)
    if manifest.dialect != "ardupilot":
        raise ShowgenError(
            f"{rehearsed.folder}: {manifest.dialect} missions; the fake fleet is ArduCopter, so "
            "rehearse an ardupilot build (mission.dialect: ardupilot)"
        )
    n = len(manifest.drones)
    if not 0 <= opts.kill < n:
        raise ShowgenError(f"--kill {opts.kill}: give 0..{n - 1} drones (the show has {n})")
    speed, interval_s = choose_clock(n, opts.speed, opts.telemetry_interval_s)
    traj = rehearsed.trajectories
    duration = float(traj.t[-1])
    rng = np.random.default_rng(opts.seed)
    kill = tuple(sorted(int(i) + 1 for i in rng.choice(n, opts.kill, replace=False)))
    # mid-show: the middle of the show's time line, on a whole second
    kill_at = float(round(duration / 2.0))
    # the jump's target is set once the drones are prepared (from how long that took);
    # this is the fleet's fallback, and the upload has lead_s of real time before it
    jump_to = -max(5.0, (3.0 + n / 50.0) * speed)
    nets = len({d.network for d in manifest.drones})
    options = SitlOptions(
        speed=speed,
        loss=opts.loss,
        seed=opts.seed,
        wind_ms2=rehearsed.wind_ms2 if opts.wind else 0.0,
        # real time until the jump: the upload has this long (wall seconds)
        lead_s=max(900.0, 2.0 * n) - jump_to,
        upload_speed=1.0,
        jump_to_s=jump_to,
        kill=kill,
        kill_at_s=kill_at,
        base_port=free_base_port(nets),
    )
    log: dict[str, Any] = {"notes": list(rehearsed.notes)}
    with tempfile.TemporaryDirectory(prefix="showgen-rehearse-") as tmp:
        sitl_proc = SitlProcess(rehearsed.folder / "manifest.json", Path(tmp), options)
        try:
            t0 = time.monotonic()
            sitl_proc.start()
            timings["fleet_start_s"] = time.monotonic() - t0
            _say(opts, f"fake fleet of {n} up on 127.0.0.1:{options.base_port}+k")
            ground = asyncio.run(
                _fly(rehearsed, sitl_proc, manifest, opts, options, interval_s, timings, log)
            )
            log["fleet_log"] = sitl_proc.log_text().strip().splitlines()[-20:]
        finally:
            sitl_proc.close()
    t3 = time.monotonic()
    tracks = _tracks(ground, manifest, rehearsed, t_min=float(traj.t[0]) - 2.0)
    result = compare(
        traj,
        tracks,
        arrival_tolerance_m=rehearsed.arrival_tolerance_m,
        grid_step_s=interval_s,
        gap_s=max(2.0, 6.0 * interval_s),
    )
    if rehearsed.model is not None:
        vs_model = [deviation(rehearsed.model, tr) for tr in tracks]
        flat = [d for d in vs_model if len(d)]
        result["model_max_deviation_m"] = float(max(d.max() for d in flat)) if flat else None
        for entry, d in zip(result["drones"], vs_model, strict=True):
            entry["max_dev_model_m"] = float(d.max()) if len(d) else None
        result["model_deviation_by_segment"] = deviation_by_segment(rehearsed.model, tracks)
    timings["compare_s"] = time.monotonic() - t3
    verdict, breaches = judge(result, rehearsed, log)
    expected = duration / interval_s
    got = [len(tr.t_s[(tr.t_s >= 0) & (tr.t_s <= duration)]) for tr in tracks]
    alive = [g for tr, g in zip(tracks, got, strict=True) if tr.drone_id not in kill]
    report: dict[str, Any] = {
        "version": REHEARSAL_VERSION,
        "show": manifest.show,
        "created_utc": dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "verdict": verdict,
        "breaches": breaches,
        "plan": {"source": rehearsed.source, "duration_s": duration, "drones": n},
        "limits": {
            "max_deviation_m": rehearsed.max_deviation_m,
            "arrival_tolerance_m": rehearsed.arrival_tolerance_m,
            "min_separation_m": rehearsed.min_separation_m,
        },
        "faults": {
            "loss": opts.loss,
            "killed": [{"drone": d, "at_s": kill_at} for d in kill],
            "wind_max_accel_ms2": options.wind_ms2,
            "seed": opts.seed,
        },
        "clock": {
            "speed": speed,
            "speed_default": opts.speed is None,
            "positions_hz_wall": speed / interval_s,
            "telemetry_interval_s": interval_s,
            "positions_expected_per_drone": round(expected, 1),
            "positions_received_per_drone_median": float(np.median(alive)) if alive else 0.0,
            "positions_received_fraction": round(float(np.median(alive)) / expected, 3)
            if alive and expected > 0
            else 0.0,
        },
        **log,
        **result,
        "timings_s": {k: round(v, 2) for k, v in timings.items()},
    }
    out = Path(opts.out) if opts.out is not None else rehearsed.folder
    report["timings_s"]["total_s"] = round(time.monotonic() - t_all, 2)
    _write(out, report, traj, tracks)
    report["written_to"] = str(out)
    return report, (EXIT_OK if verdict == "pass" else EXIT_FAILED)


def judge(
    result: dict[str, Any], rehearsed: RehearsedShow, log: dict[str, Any]
) -> tuple[str, list[str]]:
    """'pass' or 'fail', and each broken limit in words."""
    breaches = []
    dev = result.get("max_deviation_m")
    if dev is not None and dev > rehearsed.max_deviation_m:
        worst = max(
            (d for d in result["drones"] if d["max_dev_m"] is not None),
            key=lambda d: d["max_dev_m"],
        )
        breaches.append(
            f"deviation {dev:.2f} m > {rehearsed.max_deviation_m:g} m "
            f"(drone {worst['drone']} at t = {worst['max_dev_at_s']:.1f} s)"
        )
    sep = result.get("min_separation_m")
    if sep is not None and sep < rehearsed.min_separation_m:
        at = result["min_separation_at"]
        breaches.append(
            f"separation {sep:.2f} m < {rehearsed.min_separation_m:g} m "
            f"(drones {at['drones'][0]} and {at['drones'][1]} at t = {at['t_s']:.1f} s)"
        )
    lost = result.get("separation_unverified_s", 0.0)
    if lost > 0:
        worst = result["separation_unverified"][0]
        breaches.append(
            f"separation unverified for {lost:.0f} s of the show: fewer than 90 % of the drones "
            f"reported positions (longest {worst['from_s']:.0f}..{worst['to_s']:.0f} s); "
            "rehearse at a lower --speed"
        )
    for a in result.get("arrivals", []):
        late = a.get("drones_not_arrived_tracked", [])
        if late:
            breaches.append(
                f"{a['segment']}: {len(late)} drone(s) never within "
                f"{rehearsed.arrival_tolerance_m:g} m of their slot (e.g. {late[:5]})"
            )
        silent = [d for d in a.get("drones_unverified", []) if d not in result["unfinished"]]
        if silent:
            breaches.append(
                f"{a['segment']}: arrival unverified for {len(silent)} drone(s), no telemetry "
                f"in the hold (e.g. {silent[:5]})"
            )
    if result.get("unfinished"):
        u = result["unfinished"]
        breaches.append(f"{len(u)} drone(s) did not land and disarm: {u[:10]}")
    if log.get("not_started"):
        breaches.append(f"{len(log['not_started'])} drone(s) never started")
    if result.get("telemetry_samples", 0) == 0:
        breaches.append("no telemetry arrived")
    return ("pass" if not breaches else "fail"), breaches


def _write(out: Path, report: dict[str, Any], traj: Trajectories, tracks: list[FlownTrack]) -> None:
    from ..fsio import atomic_write_bytes, atomic_write_json
    from .figure import rehearsal_figure

    png = rehearsal_figure(traj, tracks, report)
    report["figure"] = "rehearsal.png"
    atomic_write_bytes(out / "rehearsal.png", png)
    atomic_write_json(out / "rehearsal.json", _jsonable(report))


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def summary_text(report: dict[str, Any], out: Path | None = None) -> str:
    """A few lines for the operator."""
    f = report
    c = f["clock"]
    lines = [
        f"{f['show']}: {f['plan']['drones']} drones, {f['plan']['duration_s']:.0f} s show flown on "
        f"the fake fleet at {c['speed']:.3g}x (loss {f['faults']['loss']:g}, "
        f"{len(f['faults']['killed'])} killed, wind {f['faults']['wind_max_accel_ms2']:g} m/s²)",
    ]

    def m(v: float | None, unit: str = " m") -> str:
        return "n/a" if v is None else f"{v:.2f}{unit}"

    sep_at = f.get("min_separation_at")
    where = (
        f" (drones {sep_at['drones'][0]} and {sep_at['drones'][1]} at t = {sep_at['t_s']:.1f} s)"
        if sep_at
        else ""
    )
    lines.append(
        f"  deviation from the plan: max {m(f['max_deviation_m'])}, RMS {m(f['rms_deviation_m'])}"
        f" (limit {f['limits']['max_deviation_m']:g} m)"
    )
    lines.append(
        f"  flown min separation {m(f['min_separation_m'])}{where} "
        f"(limit {f['limits']['min_separation_m']:g} m; verified over "
        f"{f['separation_coverage'] * 100:.0f}% of the show)"
    )
    for a in f["arrivals"]:
        delay = a["arrival_delay_s"]
        unverified = a.get("drones_unverified", [])
        lines.append(
            f"  {a['segment']}: last drone within {f['limits']['arrival_tolerance_m']:g} m "
            + ("never" if delay is None else f"{delay:+.1f} s vs plan")
            + f", worst final error {m(a['max_error_m'])}"
            + (f"; {len(unverified)} unverified (no telemetry in the hold)" if unverified else "")
        )
    lines.append(
        f"  finished {f['plan']['drones'] - len(f['unfinished'])}/{f['plan']['drones']}"
        + (f"; unfinished {f['unfinished'][:10]}" if f["unfinished"] else "")
        + f"; telemetry {c['positions_received_fraction'] * 100:.0f}% of positions"
    )
    lines.append(
        f"  verdict: {f['verdict'].upper()}"
        + ("" if not f["breaches"] else " — " + "; ".join(f["breaches"]))
    )
    if out is not None:
        lines.append(f"  wrote {out / 'rehearsal.json'} and {out / 'rehearsal.png'}")
    return "\n".join(lines)
