"""Upload 200-item missions to 100, 500 and 1,000 fake vehicles on loopback; print throughput.

    /work/venv/bin/python benchmarks/upload.py [--sizes 100,500,1000] [--items 200]
        [--concurrency 32] [--profile]

For each size: writes a mission set (showgen.files' writers) to a temporary folder, starts
the sitl fleet in a subprocess (`python -m sitl --manifest ... --fleet-out ...`), waits for
its fleet.yaml, uploads and verifies every mission with showgen.link, then ends the fleet by
its pid. Prints items/s, total time, and where the time goes: the ground process's CPU
(and, with --profile, its top functions by own time), the fleet process's CPU, and the
per-message cost of pymavlink encoding and decoding.
"""

from __future__ import annotations

import argparse
import asyncio
import cProfile
import datetime as dt
import hashlib
import os
import pstats
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from showgen.files.manifest import (  # noqa: E402
    MANIFEST_NAME,
    MANIFEST_VERSION,
    DroneEntry,
    GeoPoint,
    Manifest,
    manifest_to_dict,
    network_of,
    networks_of,
)
from showgen.files.qgcplan import format_plan, plan_to_dict  # noqa: E402
from showgen.files.wpl import MissionIdentity, format_waypoints  # noqa: E402
from showgen.fsio import atomic_write_json, atomic_write_text  # noqa: E402
from showgen.link import UploadTimings, prepare_upload, upload_jobs_async  # noqa: E402
from showgen.link.wire import Codec, item_to_message  # noqa: E402
from showgen.model import MissionItem  # noqa: E402

ORIGIN = GeoPoint(30.7503, 103.9306, 500.0)


def mission(drone_id: int, n: int) -> tuple[MissionItem, ...]:
    lat0, lon0 = 307503000 + 17 * drone_id, 1039306000 + 13 * drone_id
    items = [MissionItem(0, 0, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, lat0, lon0, 500.0)]
    items.append(MissionItem(1, 3, 22, 0, 1, 0.0, 0.0, 0.0, float("nan"), lat0, lon0, 10.0))
    for k in range(2, n - 1):
        items.append(
            MissionItem(
                k, 3, 16, 0, 1, 0.0, 0.0, 0.0, float("nan"), lat0 + 100 * k, lon0, 10.0 + k * 0.25
            )
        )
    items.append(MissionItem(n - 1, 3, 21, 0, 1, 0.0, 0.0, 0.0, float("nan"), lat0, lon0, 0.0))
    return tuple(items)


def write_set(folder: Path, drones: int, n: int) -> None:
    entries = []
    for did in range(1, drones + 1):
        items = mission(did, n)
        stem = f"drone_{did:04d}"
        ident = MissionIdentity(did, *network_of(did, 250))
        texts = {
            f"{stem}.waypoints": format_waypoints(items, ident),
            f"{stem}.plan": format_plan(
                plan_to_dict(
                    items,
                    dialect="ardupilot",
                    home=ORIGIN,
                    cruise_speed_ms=5.0,
                    hover_speed_ms=5.0,
                    identity=ident,
                )
            ),
        }
        sha = {}
        for name, text in texts.items():
            atomic_write_text(folder / name, text)
            sha[name] = hashlib.sha256(text.encode()).hexdigest()
        net, sysid = network_of(did, 250)
        launch = GeoPoint(items[0].x / 1e7, items[0].y / 1e7, 500.0)
        entries.append(
            DroneEntry(
                did,
                net,
                sysid,
                launch,
                {"waypoints": f"{stem}.waypoints", "plan": f"{stem}.plan"},
                n,
                sha,
            )
        )
    m = Manifest(
        MANIFEST_VERSION,
        "bench",
        dt.datetime(2026, 12, 31, 20, tzinfo=dt.UTC),
        "ardupilot",
        250,
        ORIGIN,
        networks_of(drones, 250),
        tuple(entries),
        None,
    )
    atomic_write_json(folder / MANIFEST_NAME, manifest_to_dict(m))


def proc_cpu(pid: int) -> tuple[float, float]:
    """(user, system) CPU seconds of a process and its live children (the fleet's worker
    processes with --processes), from Linux /proc."""
    ticks = os.sysconf("SC_CLK_TCK")
    user = system = 0.0
    pids = [pid]
    try:
        pids += [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        pass
    for p in pids:
        try:
            fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        user += int(fields[11]) / ticks
        system += int(fields[12]) / ticks
    return user, system


def codec_costs(samples: int = 20000) -> tuple[float, float]:
    """Microseconds to encode one MISSION_ITEM_INT, and to decode one."""
    items = mission(1, 200)
    tx, rx = Codec(), Codec(src_system=1, src_component=1)
    t0 = time.perf_counter()
    data = [tx.encode(item_to_message(items[i % 200], 1, 1)) for i in range(samples)]
    t1 = time.perf_counter()
    for d in data:
        rx.decode(d)
    t2 = time.perf_counter()
    return (t1 - t0) / samples * 1e6, (t2 - t1) / samples * 1e6


def run_size(
    drones: int,
    n: int,
    concurrency: int,
    profile: bool,
    base_port: int,
    streams: str,
    processes: int = 1,
) -> dict[str, float]:
    with tempfile.TemporaryDirectory(prefix="showgen-bench-") as tmp:
        folder = Path(tmp) / "missions"
        folder.mkdir()
        write_set(folder, drones, n)
        fleet_path = Path(tmp) / "fleet.yaml"
        t_spawn = time.perf_counter()
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "sitl",
                "--manifest",
                str(folder / MANIFEST_NAME),
                "--fleet-out",
                str(fleet_path),
                "--base-port",
                str(base_port),
                "--streams",
                streams,
                "--processes",
                str(processes),
            ],
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        try:
            deadline = time.monotonic() + 120
            while not fleet_path.exists():
                if proc.poll() is not None:
                    raise SystemExit(f"sitl exited: {proc.stderr.read().decode()[-2000:]}")  # type: ignore[union-attr]
                if time.monotonic() > deadline:
                    raise SystemExit("sitl fleet did not write its fleet.yaml within 120 s")
                time.sleep(0.1)
            fleet_up_s = time.perf_counter() - t_spawn
            prepared = prepare_upload(folder, fleet_path)
            timings = UploadTimings()
            sitl_cpu0 = proc_cpu(proc.pid)
            cpu0 = os.times()
            prof = cProfile.Profile() if profile else None
            if prof:
                prof.enable()
            results = asyncio.run(
                upload_jobs_async(
                    list(prepared.jobs), prepared.fleet, concurrency=concurrency, timings=timings
                )
            )
            if prof:
                prof.disable()
            cpu1 = os.times()
            ground_user, ground_sys = cpu1.user - cpu0.user, cpu1.system - cpu0.system
            sitl_cpu1 = proc_cpu(proc.pid)
            sitl_user, sitl_sys = sitl_cpu1[0] - sitl_cpu0[0], sitl_cpu1[1] - sitl_cpu0[1]
        finally:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    verified = sum(r.verified for r in results)
    items = sum(r.items for r in results if r.verified)
    wall = timings.wall_s
    transfer = [r.time_s for r in results if r.verified]
    out = {
        "drones": drones,
        "verified": verified,
        "items": items,
        "wall_s": wall,
        "items_per_s": items / wall if wall else 0.0,
        "fleet_up_s": fleet_up_s,
        "ground_cpu_s": ground_user + ground_sys,
        "ground_sys_s": ground_sys,
        "sitl_sys_s": sitl_sys,
        "sitl_cpu_s": sitl_user + sitl_sys,
        "retries": sum(r.retries for r in results),
        "median_drone_s": sorted(transfer)[len(transfer) // 2] if transfer else float("nan"),
        "datagrams": timings.datagrams_in + timings.datagrams_out,
    }
    by_step: dict[str, int] = {}
    for r in results:
        for step, k in r.retries_by_step.items():
            by_step[step] = by_step.get(step, 0) + k
    out["retries_by_step"] = by_step  # type: ignore[assignment]
    failed = [r for r in results if not r.verified]
    for r in failed[:5]:
        print(f"  drone {r.drone_id}: {r.reason}")
    if prof:
        print(f"  ground-process profile, {drones} drones (top 12 by own time):")
        stats = pstats.Stats(prof)
        stats.sort_stats("tottime")
        rows = sorted(stats.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:12]  # type: ignore[attr-defined]
        for (file, line, func), (_cc, nc, tt, _ct, _callers) in rows:
            print(f"    {tt:7.2f} s  {nc:>9} calls  {Path(file).name}:{line} {func}")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="100,500,1000")
    ap.add_argument("--items", type=int, default=200)
    ap.add_argument("--concurrency", type=int, default=32)
    ap.add_argument("--profile", action="store_true", help="cProfile the ground side (slower)")
    ap.add_argument("--base-port", type=int, default=24550)
    ap.add_argument(
        "--streams",
        default="default",
        help="the fleet's telemetry: default streams, heartbeat (heartbeats only: the upload "
        "alone), or both in one run (default,heartbeat)",
    )
    ap.add_argument(
        "--processes",
        type=int,
        default=1,
        help="the fake fleet's worker processes (python -m sitl --processes P)",
    )
    args = ap.parse_args()
    enc_us, dec_us = codec_costs()
    print(
        f"machine: {os.cpu_count()} cores (load average {os.getloadavg()[0]:.1f} at start: "
        f"other work shares them); python {sys.version.split()[0]}; pymavlink codec: "
        f"encode {enc_us:.1f} us, decode {dec_us:.1f} us per MISSION_ITEM_INT"
    )
    print(
        f"fleet streams: {args.streams}; fleet in {args.processes} process(es); "
        f"missions of {args.items} items, concurrency {args.concurrency} per network, "
        "spec timeouts (1.5 s / 0.25 s, 5 retries), no loss"
    )
    rows = []
    variants = [v.strip() for v in args.streams.split(",") if v.strip()]
    for v in variants:
        if v not in ("default", "heartbeat"):
            ap.error(f"--streams {v!r}: use default, heartbeat or default,heartbeat")
    for streams, size in ((v, int(s)) for v in variants for s in args.sizes.split(",")):
        r = run_size(
            size,
            args.items,
            args.concurrency,
            args.profile,
            args.base_port,
            streams,
            args.processes,
        )
        rows.append(r)
        per_item_ground_us = r["ground_cpu_s"] / max(r["items"], 1) * 1e6
        per_item_fleet_us = r["sitl_cpu_s"] / max(r["items"], 1) * 1e6
        print(
            f"[{streams} streams, load average {os.getloadavg()[0]:.1f}] "
            f"ground CPU {per_item_ground_us:.0f} us/item, fleet CPU {per_item_fleet_us:.0f} "
            "us/item"
        )
        print(
            f"{r['drones']:>5} drones: {r['verified']:>5} verified, {r['items']:>7} items in "
            f"{r['wall_s']:6.1f} s = {r['items_per_s']:7.0f} items/s (upload + read-back); "
            f"fleet start {r['fleet_up_s']:.1f} s; ground CPU {r['ground_cpu_s']:.1f} s "
            f"({r['ground_sys_s']:.1f} s kernel) "
            f"({per_item_ground_us:.0f} us/item), fleet CPU {r['sitl_cpu_s']:.1f} s ({r['sitl_sys_s']:.1f} s kernel); "
            f"median drone {r['median_drone_s']:.2f} s; {r['retries']} retries; "
            f"{r['datagrams']:.0f} datagrams"
        )
        if r["retries_by_step"]:
            print(f"        retries by step: {r['retries_by_step']}")
    if len(rows) > 1:
        a, b = rows[0], rows[-1]
        print(
            f"scaling {a['drones']} -> {b['drones']} drones: time x{b['wall_s'] / a['wall_s']:.2f} "
            f"for x{b['drones'] / a['drones']:.0f} the work; throughput x"
            f"{b['items_per_s'] / a['items_per_s']:.2f}"
        )
        cpu = b["ground_cpu_s"] + b["sitl_cpu_s"]
        print(
            f"where the time goes at {b['drones']}: ground {b['ground_cpu_s'] / cpu:.0%} and fleet "
            f"{b['sitl_cpu_s'] / cpu:.0%} of {cpu:.1f} CPU s over {b['wall_s']:.1f} s wall on "
            f"{os.cpu_count()} cores; each item costs 4 datagrams (request, item; up and back), "
            "framed and read by showgen.link.wire's fast path on an unsigned link (pymavlink "
            f"would take ~{2 * (enc_us + dec_us):.0f} us of them on the ground side alone)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
