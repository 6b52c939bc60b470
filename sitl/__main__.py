"""python -m sitl: run a fake fleet on loopback until Ctrl-C / SIGTERM (or --duration).

    python -m sitl --count 900 --base-port 14550
    python -m sitl --manifest missions/<show>/manifest.json --fleet-out fleet.yaml \
        [--speed N] [--loss F] [--signing-key FILE] [--processes P]

With ``--processes P`` the vehicles are shared out over P forked worker processes (one
asyncio loop each, the clock forked from one), so a large fleet does not hold one core while
the ground station needs the other. The parent writes the fleet.yaml once every worker's
vehicles are bound, forwards SIGUSR1 (clock jumps), and ends the workers on SIGINT/SIGTERM;
a worker dies with its parent (PR_SET_PDEATHSIG).
"""

from __future__ import annotations

import argparse
import ctypes
import gc
import os
import signal
import sys
import threading
import time
from pathlib import Path

from .autopilot import VehicleParams
from .clock import SimClock, parse_utc
from .endpoint import signing_key_from_hex
from .faults import Faults
from .fleet import (
    Fleet,
    SitlError,
    VehicleSpec,
    grid_specs,
    manifest_specs,
    read_manifest,
    write_fleet_yaml,
)


def _parser() -> argparse.ArgumentParser:
    """``python -m sitl``'s options: the vehicles (a launch grid or a manifest), the ports and
    the fleet.yaml to write, the clock (speed, lead, jump), the faults (loss, latency, kills,
    wind), signing, telemetry streams, and the processes to run them in."""
    p = argparse.ArgumentParser(prog="python -m sitl", description=__doc__.splitlines()[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--count", type=int, help="this many vehicles on a launch grid")
    src.add_argument("--manifest", type=Path, help="one vehicle per drone of this manifest.json")
    p.add_argument("--base-port", type=int, default=14550, help="network k sends to base+k")
    p.add_argument("--fleet-out", type=Path, help="write the fleet.yaml that reaches the fleet")
    p.add_argument("--speed", type=float, default=1.0, help="simulated seconds per second")
    p.add_argument("--loss", type=float, default=0.0, help="datagram loss fraction, each way")
    p.add_argument("--latency-ms", type=float, default=0.0, help="added one-way latency")
    p.add_argument("--seed", type=int, default=0, help="seed of the loss draws and wind")
    p.add_argument("--signing-key", type=Path, help="file with 64 hex digits: sign and require")
    p.add_argument("--duration", type=float, help="stop after this many wall seconds")
    p.add_argument("--telemetry-hz", type=float, default=2.0, help="GLOBAL_POSITION_INT rate")
    p.add_argument(
        "--streams",
        choices=("default", "heartbeat"),
        default="default",
        help="default: position, time, status, battery, mission; heartbeat: heartbeats only "
        "(a ground station can still ask for more)",
    )
    p.add_argument(
        "--processes",
        type=int,
        default=1,
        help="share the vehicles out over this many worker processes (default 1: this one)",
    )
    p.add_argument("--drones-per-network", type=int, default=250, help="with --count")
    p.add_argument(
        "--origin",
        default="30.7503,103.9306,500",
        help="with --count: lat,lon,alt_amsl of the grid's first slot",
    )
    p.add_argument("--spacing-m", type=float, default=3.0, help="with --count: grid spacing")
    p.add_argument(
        "--lead-s",
        type=float,
        default=120.0,
        help="with --manifest: clock starts "
        "this many simulated seconds before the show's start_utc",
    )
    p.add_argument("--wind", type=float, default=0.0, help="max gust acceleration, m/s^2")
    # rehearsal faults and clock control (showgen rehearse)
    p.add_argument(
        "--kill",
        default="",
        help="drone ids (from the manifest, e.g. 3,17) that stop answering at --kill-at-s",
    )
    p.add_argument(
        "--kill-at-s",
        type=float,
        default=0.0,
        help="with --kill: simulated seconds after the show's start_utc",
    )
    p.add_argument(
        "--jump-on-sigusr1",
        type=float,
        default=None,
        metavar="S",
        help="on SIGUSR1 the clock jumps forward to S simulated seconds after start_utc "
        "(e.g. -30): skip the wait after an upload; meant for an idle (disarmed) fleet",
    )
    p.add_argument(
        "--jump-file",
        type=Path,
        default=None,
        help="with --jump-on-sigusr1: on the signal, S is read from this file when it holds "
        "a number (the ground decides how far ahead of liftoff, once it knows)",
    )
    p.add_argument(
        "--jump-speed",
        type=float,
        default=None,
        metavar="N",
        help="with --jump-on-sigusr1: from the jump on the clock runs at N x real time "
        "(e.g. --speed 1 for the upload, then the show at N)",
    )
    return p


def _kill_list(text: str, fleet: Fleet, ids: list[int]) -> list[tuple[int, object]]:
    """The vehicles of ``fleet`` among the --kill drone ids (checked against the whole fleet
    by ``_check_kill_ids``), as (drone id, vehicle)."""
    out = []
    for drone_id in ids:
        try:
            out.append((drone_id, fleet.by_drone(drone_id)))
        except KeyError:
            continue  # another worker's drone
    return out


def _setup(args: argparse.Namespace) -> tuple[list[VehicleSpec], SimClock, dict[str, object]]:
    """The vehicles the arguments describe, their clock, and the Fleet settings."""
    if not 0.0 <= args.loss <= 1.0:
        raise SitlError(f"--loss is a fraction in [0, 1] (got {args.loss}); e.g. --loss 0.05")
    if args.speed <= 0:
        raise SitlError(f"--speed must be > 0 (got {args.speed}); 1 is real time")
    if args.jump_speed is not None and args.jump_speed <= 0:
        raise SitlError(f"--jump-speed must be > 0 (got {args.jump_speed}); 1 is real time")
    if args.processes < 1:
        raise SitlError(f"--processes must be at least 1 (got {args.processes})")
    key = None
    if args.signing_key is not None:
        try:
            key = signing_key_from_hex(args.signing_key.read_text())
        except FileNotFoundError:
            raise SitlError(f"--signing-key {args.signing_key}: no such file") from None
        except ValueError as exc:
            raise SitlError(f"--signing-key {args.signing_key}: {exc}") from None
    params = VehicleParams(wind_max_accel_ms2=args.wind, wind_seed=args.seed)
    common: dict[str, object] = dict(
        base_port=args.base_port,
        signing_key=key,
        telemetry_hz=args.telemetry_hz,
        streams=args.streams,
        params=params,
    )
    if args.manifest is not None:
        manifest = read_manifest(args.manifest)
        clock = SimClock(speed=args.speed)
        if manifest.get("start_utc"):
            try:
                start = parse_utc(str(manifest["start_utc"]))
            except ValueError:
                raise SitlError(
                    f"{args.manifest}: start_utc {manifest['start_utc']!r} is not an ISO UTC time"
                ) from None
            clock = SimClock(start, speed=args.speed)
            clock.jump_to(-args.lead_s)
        return manifest_specs(manifest, args.manifest), clock, common
    try:
        lat, lon, alt = (float(v) for v in args.origin.split(","))
    except ValueError:
        raise SitlError(f"--origin is lat,lon,alt (got {args.origin!r})") from None
    specs = grid_specs(args.count, (lat, lon, alt), args.spacing_m, args.drones_per_network)
    return specs, SimClock(speed=args.speed), common


def _build(
    args: argparse.Namespace,
    setup: tuple[list[VehicleSpec], SimClock, dict[str, object]] | None = None,
    part: tuple[int, int] = (0, 1),
) -> Fleet:
    """The fleet the arguments describe; ``part`` (k, P): only the k-th of P shares of its
    vehicles, each keeping the loss seed of its place in the whole fleet."""
    specs, clock, common = setup if setup is not None else _setup(args)
    index = {(s.network, s.sysid): i for i, s in enumerate(specs)}
    loss, latency_s, seed = args.loss, args.latency_ms / 1000.0, args.seed

    def faults_for(spec: VehicleSpec) -> Faults:
        i = index[(spec.network, spec.sysid)]
        return Faults(loss=loss, latency_s=latency_s, seed=seed * 1_000_003 + i)

    k, parts = part
    share = specs[k * len(specs) // parts : (k + 1) * len(specs) // parts]
    return Fleet(share, clock=clock, faults_for=faults_for, **common)  # type: ignore[arg-type]


def _die_with_parent() -> None:
    """Linux: this process gets SIGTERM when its parent dies (a worker never outlives it)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _serve(
    args: argparse.Namespace, fleet: Fleet, stop: threading.Event, jump: threading.Event
) -> None:
    """Run until stopped: clock jumps on SIGUSR1, --kill at its time (for this fleet's
    drones), --duration."""
    doomed = [(d, v) for d, v in _kill_list(args.kill, fleet, args.kill_ids)]
    deadline = None if args.duration is None else time.monotonic() + args.duration
    while not stop.is_set():
        left = None if deadline is None else deadline - time.monotonic()
        if left is not None and left <= 0:
            break
        if jump.is_set():
            jump.clear()
            to_s = float(args.jump_on_sigusr1)
            if args.jump_file is not None:
                try:
                    to_s = float(args.jump_file.read_text().split()[0])
                except (OSError, ValueError, IndexError):
                    pass  # no usable number: the --jump-on-sigusr1 value stands
            if to_s > fleet.clock.now_s():
                fleet.clock.jump_to(to_s)
            if args.jump_speed is not None:
                fleet.clock.set_speed(args.jump_speed)
            if args.announce:
                print(f"sitl: clock at {fleet.clock.now_s():.1f} s after start_utc", flush=True)
        if doomed and fleet.clock.now_s() >= args.kill_at_s:
            for drone_id, vehicle in doomed:
                vehicle.set_dead(True)  # type: ignore[attr-defined]
                print(f"sitl: drone {drone_id} stopped answering", flush=True)
            doomed = []
        # kills and jumps are polled: 20 ms of wall time is a fraction of a simulated second
        tick = 0.02 if (doomed or args.jump_on_sigusr1 is not None) else 0.5
        stop.wait(tick if left is None else min(tick, left))


def _worker(args: argparse.Namespace, setup: tuple, k: int, ready_fd: int) -> int:
    """A forked worker: its share of the vehicles, until SIGTERM (from the parent)."""
    _die_with_parent()
    stop = threading.Event()
    jump = threading.Event()
    signal.signal(signal.SIGTERM, lambda _s, _f: stop.set())
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent ends the workers
    if args.jump_on_sigusr1 is not None:
        signal.signal(signal.SIGUSR1, lambda _s, _f: jump.set())
    try:
        fleet = _build(args, setup, (k, args.processes))
        fleet.start()
        gc.freeze()
    except SitlError as exc:
        print(f"sitl: worker {k}: {exc}", file=sys.stderr)
        os.write(ready_fd, b"E")
        return 2
    os.write(ready_fd, b"R")
    os.close(ready_fd)
    args.announce = k == 0
    try:
        _serve(args, fleet, stop, jump)
    finally:
        fleet.stop()
    return 0


def _main_processes(args: argparse.Namespace, stop: threading.Event) -> int:
    """--processes P: fork P workers, write the fleet.yaml once all are up, wait for a stop."""
    t0 = time.monotonic()
    try:
        setup = _setup(args)
        _check_kill_ids(args, setup[0])  # the whole fleet's, once, before any fork
    except SitlError as exc:
        print(f"sitl: {exc}", file=sys.stderr)
        return 2
    parts = min(args.processes, len(setup[0]))
    args.processes = parts
    read_fd, write_fd = os.pipe()
    pids: list[int] = []
    for k in range(parts):
        pid = os.fork()
        if pid == 0:  # the worker
            os.close(read_fd)
            code = 1
            try:
                code = _worker(args, setup, k, write_fd)
            finally:
                os._exit(code)
        pids.append(pid)
    os.close(write_fd)
    usr1 = args.jump_on_sigusr1 is not None

    def forward(signum: int, _frame: object) -> None:
        for pid in pids:
            try:
                os.kill(pid, signum)
            except ProcessLookupError:
                pass

    if usr1:
        signal.signal(signal.SIGUSR1, forward)
    code = 0
    try:
        got = b""
        while len(got) < parts and not stop.is_set():
            chunk = os.read(read_fd, parts - len(got))
            if not chunk:
                break
            got += chunk
        if got != b"R" * parts:
            if not stop.is_set():
                print(f"sitl: {parts - got.count(b'R')} worker(s) failed to start", file=sys.stderr)
                code = 2
        else:
            networks = sorted({s.network for s in setup[0]})
            if args.fleet_out is not None:
                write_fleet_yaml(args.fleet_out, setup[0], "127.0.0.1", args.base_port)
            print(
                f"sitl: {len(setup[0])} vehicles on {len(networks)} network(s) in {parts} "
                f"processes up in {time.monotonic() - t0:.2f} s; network k sends to "
                f"127.0.0.1:{args.base_port}+k"
                + (f"; wrote {args.fleet_out}" if args.fleet_out else ""),
                flush=True,
            )
            deadline = None if args.duration is None else time.monotonic() + args.duration
            while not stop.is_set():
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    break
                if any(os.waitpid(pid, os.WNOHANG)[0] for pid in pids):
                    print("sitl: a worker process ended; stopping the fleet", file=sys.stderr)
                    code = 1
                    break
                stop.wait(0.5 if left is None else min(0.5, left))
    finally:
        os.close(read_fd)
        for pid in pids:
            try:
                os.kill(pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        for pid in pids:
            try:
                os.waitpid(pid, 0)
            except ChildProcessError:
                pass
    print("sitl: stopped", flush=True)
    return code


def _check_kill_ids(args: argparse.Namespace, specs: list[VehicleSpec]) -> None:
    ids = {s.drone_id for s in specs}
    args.kill_ids = []
    for part in args.kill.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            drone_id = int(part)
        except ValueError:
            drone_id = None
        if drone_id is None or drone_id not in ids:
            raise SitlError(f"--kill {args.kill!r}: {part!r} is not a drone id of the fleet")
        args.kill_ids.append(drone_id)


def main(argv: list[str] | None = None) -> int:
    """``python -m sitl``: run the fake fleet until SIGINT or SIGTERM (in several processes
    with ``--processes``); 0 when stopped, 2 on a bad option or a fleet that cannot start."""
    args = _parser().parse_args(argv)
    args.announce = True
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    if args.processes > 1:
        return _main_processes(args, stop)
    jump = threading.Event()
    if args.jump_on_sigusr1 is not None:
        signal.signal(signal.SIGUSR1, lambda _s, _f: jump.set())
    try:
        setup = _setup(args)
        _check_kill_ids(args, setup[0])
        fleet = _build(args, setup)
        t0 = time.monotonic()
        fleet.start()
        # the vehicles live as long as the process: keep the cyclic GC from walking them
        # (a full collection over 1,000 vehicles stalls every timer by ~0.2 s)
        gc.freeze()
    except SitlError as exc:
        print(f"sitl: {exc}", file=sys.stderr)
        return 2
    try:
        if args.fleet_out is not None:
            fleet.write_fleet_yaml(args.fleet_out)
        nets = fleet.networks()
        print(
            f"sitl: {len(fleet.vehicles)} vehicles on {len(nets)} network(s) up in "
            f"{time.monotonic() - t0:.2f} s; network k sends to 127.0.0.1:{args.base_port}+k"
            + (f"; wrote {args.fleet_out}" if args.fleet_out else ""),
            flush=True,
        )
        _serve(args, fleet, stop, jump)
    except SitlError as exc:
        print(f"sitl: {exc}", file=sys.stderr)
        return 2
    finally:
        fleet.stop()
    print("sitl: stopped", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
