"""How many fake vehicles one sitl process holds at 1 Hz heartbeats, and at what CPU.

For each fleet size: start ``python -m sitl --count N`` (250 per network, so N/250 ground
ports), listen on those ports from this process, and report
- start: wall seconds from spawn until every vehicle's first heartbeat was heard,
- the fleet's own "up in" figure (binding N sockets),
- CPU % of the sitl process (of one core) over the measuring window,
- heartbeats per vehicle per second heard by the listener (1.0 = all held), and the
  fraction of vehicles whose rate stayed within 10 % of 1 Hz,
- all datagrams per second (telemetry included).

    python benchmarks/sitl_fleet.py [--sizes 1000,2000,3000] [--window 10] [--telemetry-hz 2]
        [--streams default,heartbeat]

Loopback only; every run stops by itself.
"""

from __future__ import annotations

import argparse
import os
import selectors
import socket
import subprocess
import sys
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PER_NET = 250
HEARTBEAT_ID = mavlink.MAVLINK_MSG_ID_HEARTBEAT


def proc_cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    ticks = os.sysconf("SC_CLK_TCK")
    return (int(fields[11]) + int(fields[12])) / ticks


def free_port_block(n: int) -> int:
    for base in range(24000, 60000, 97):
        socks = []
        try:
            for k in range(n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                s.bind(("127.0.0.1", base + k))
                socks.append(s)
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise SystemExit("no free block of UDP ports on 127.0.0.1")


def msg_id(buf: bytes) -> tuple[int, int] | None:
    """(sysid, msgid) from a MAVLink 2 header without a full decode (the listener must keep up)."""
    if len(buf) < 10 or buf[0] != 0xFD:
        return None
    return buf[5], buf[7] | (buf[8] << 8) | (buf[9] << 16)


def run(n: int, window_s: float, telemetry_hz: float, streams: str) -> dict[str, float]:
    nets = (n - 1) // PER_NET + 1
    base = free_port_block(nets)
    sel = selectors.DefaultSelector()
    socks = []
    for k in range(nets):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
        s.bind(("127.0.0.1", base + k))
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ, k)
        socks.append(s)
    t_spawn = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl", "--count", str(n), "--base-port", str(base),
         "--telemetry-hz", str(telemetry_hz), "--streams", streams,
         "--duration", str(window_s + 120)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    first: dict[tuple[int, int], float] = {}
    counts: dict[tuple[int, int], int] = {}
    datagrams = 0
    up_line = ""
    try:
        # phase 1: until every vehicle was heard once (bounded)
        deadline = t_spawn + 120
        while len(first) < n and time.monotonic() < deadline:
            for key, _ in sel.select(0.2):
                net = key.data
                while True:
                    try:
                        buf = key.fileobj.recv(2048)  # type: ignore[union-attr]
                    except BlockingIOError:
                        break
                    ident = msg_id(buf)
                    if ident and ident[1] == HEARTBEAT_ID:
                        first.setdefault((net, ident[0]), time.monotonic())
            if proc.poll() is not None:
                raise SystemExit(f"sitl exited: {proc.stderr.read()[-2000:]}")  # type: ignore[union-attr]
        start_s = (max(first.values()) if len(first) == n else float("nan")) - t_spawn
        # phase 2: the measuring window
        cpu0, t0 = proc_cpu_s(proc.pid), time.monotonic()
        while (now := time.monotonic()) < t0 + window_s:
            for key, _ in sel.select(max(0.0, min(0.2, t0 + window_s - now))):
                net = key.data
                while True:
                    try:
                        buf = key.fileobj.recv(2048)  # type: ignore[union-attr]
                    except BlockingIOError:
                        break
                    datagrams += 1
                    ident = msg_id(buf)
                    if ident and ident[1] == HEARTBEAT_ID:
                        k = (net, ident[0])
                        counts[k] = counts.get(k, 0) + 1
        elapsed = time.monotonic() - t0
        cpu = (proc_cpu_s(proc.pid) - cpu0) / elapsed
    finally:
        proc.terminate()
        try:
            out, _ = proc.communicate(timeout=30)
            up_line = next((ln for ln in out.splitlines() if "up in" in ln), "")
        except subprocess.TimeoutExpired:
            proc.kill()
        for s in socks:
            s.close()
    rates = [counts.get(k, 0) / elapsed for k in first]
    held = sum(1 for r in rates if abs(r - 1.0) <= 0.1) / n
    up_s = float("nan")
    if "up in" in up_line:
        up_s = float(up_line.split("up in")[1].split("s")[0])
    return {
        "n": n,
        "streams": streams,
        "start_s": start_s,
        "up_s": up_s,
        "heard": len(first),
        "cpu_pct": 100.0 * cpu,
        "hb_per_vehicle_hz": sum(counts.values()) / elapsed / n,
        "held_frac": held,
        "datagrams_hz": datagrams / elapsed,
        "cpu_ms_per_1k": 1000.0 * cpu / max(1.0, datagrams / elapsed) * 1000.0,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1000,2000,3000")
    ap.add_argument("--window", type=float, default=10.0)
    ap.add_argument("--telemetry-hz", type=float, default=2.0)
    ap.add_argument("--streams", default="default,heartbeat")
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores (the listener runs beside the fleet); streams "
          f"'default' = heartbeat 1 Hz + position {args.telemetry_hz:g} Hz + time/status/"
          f"mission/landed 0.5 Hz + battery 0.2 Hz, 'heartbeat' = heartbeats only; "
          f"window {args.window:.0f} s; load average {os.getloadavg()[0]:.1f} "
          f"(other work on the machine delays the fleet's timers)")  # fmt: skip
    print(f"{'streams':>9} {'vehicles':>8} {'start s':>8} {'bind s':>7} {'CPU %':>6} "
          f"{'HB/veh/s':>9} {'held 1Hz':>9} {'dgrams/s':>9} {'CPU ms/1k dg':>12}")  # fmt: skip
    rows = []
    for streams in args.streams.split(","):
        for n in (int(x) for x in args.sizes.split(",")):
            r = run(n, args.window, args.telemetry_hz, streams)
            rows.append(r)
            print(f"{streams:>9} {r['n']:>8} {r['start_s']:>8.2f} {r['up_s']:>7.2f} "
                  f"{r['cpu_pct']:>6.0f} {r['hb_per_vehicle_hz']:>9.3f} {r['held_frac']:>9.1%} "
                  f"{r['datagrams_hz']:>9.0f} {r['cpu_ms_per_1k']:>12.0f}", flush=True)  # fmt: skip
    for streams in args.streams.split(","):
        mine = [r for r in rows if r["streams"] == streams]
        ok = [r for r in mine if r["held_frac"] >= 0.99 and r["heard"] == r["n"]]
        if not ok:
            print(f"{streams}: no size held 1 Hz heartbeats for 99 % of its vehicles")
            continue
        best = max(ok, key=lambda r: r["n"])
        per_core = best["n"] / (best["cpu_pct"] / 100.0) if best["cpu_pct"] > 0 else float("inf")
        print(f"{streams}: largest fleet holding 1 Hz heartbeats (>= 99 % of vehicles within "
              f"10 %): {best['n']} at {best['cpu_pct']:.0f} % of one core, so about "
              f"{per_core:.0f} vehicles per core at these rates")  # fmt: skip


if __name__ == "__main__":
    main()
