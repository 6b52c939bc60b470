"""python -m sitl: run a fake fleet on loopback until Ctrl-C / SIGTERM (or --duration).

    python -m sitl --count 900 --base-port 14550
    python -m sitl --manifest missions/<show>/manifest.json --fleet-out fleet.yaml \
        [--speed N] [--loss F] [--signing-key FILE]
"""

from __future__ import annotations

import argparse
import gc
import signal
import sys
import threading
import time
from pathlib import Path

from .autopilot import VehicleParams
from .clock import SimClock
from .fleet import Fleet, SitlError, grid_specs
from .vehicle import signing_key_from_hex


def _parser() -> argparse.ArgumentParser:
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


def _kill_list(text: str, fleet: Fleet) -> list[tuple[int, object]]:
    """The vehicles --kill names, as (drone id, vehicle)."""
    out = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            drone_id = int(part)
            out.append((drone_id, fleet.by_drone(drone_id)))
        except (ValueError, KeyError):
            raise SitlError(f"--kill {text!r}: {part!r} is not a drone id of the fleet") from None
    return out


def _build(args: argparse.Namespace) -> Fleet:
    if not 0.0 <= args.loss <= 1.0:
        raise SitlError(f"--loss is a fraction in [0, 1] (got {args.loss}); e.g. --loss 0.05")
    if args.speed <= 0:
        raise SitlError(f"--speed must be > 0 (got {args.speed}); 1 is real time")
    if args.jump_speed is not None and args.jump_speed <= 0:
        raise SitlError(f"--jump-speed must be > 0 (got {args.jump_speed}); 1 is real time")
    key = None
    if args.signing_key is not None:
        try:
            key = signing_key_from_hex(args.signing_key.read_text())
        except FileNotFoundError:
            raise SitlError(f"--signing-key {args.signing_key}: no such file") from None
        except ValueError as exc:
            raise SitlError(f"--signing-key {args.signing_key}: {exc}") from None
    params = VehicleParams(wind_max_accel_ms2=args.wind, wind_seed=args.seed)
    common = dict(
        base_port=args.base_port,
        loss=args.loss,
        latency_s=args.latency_ms / 1000.0,
        seed=args.seed,
        signing_key=key,
        telemetry_hz=args.telemetry_hz,
        streams=args.streams,
        params=params,
    )
    if args.manifest is not None:
        return Fleet.from_manifest(args.manifest, lead_s=args.lead_s, speed=args.speed, **common)
    try:
        lat, lon, alt = (float(v) for v in args.origin.split(","))
    except ValueError:
        raise SitlError(f"--origin is lat,lon,alt (got {args.origin!r})") from None
    specs = grid_specs(args.count, (lat, lon, alt), args.spacing_m, args.drones_per_network)
    return Fleet(specs, clock=SimClock(speed=args.speed), **common)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    jump = threading.Event()
    if args.jump_on_sigusr1 is not None:
        signal.signal(signal.SIGUSR1, lambda _s, _f: jump.set())
    try:
        fleet = _build(args)
        t0 = time.monotonic()
        fleet.start()
        # the vehicles live as long as the process: keep the cyclic GC from walking them
        # (a full collection over 1,000 vehicles stalls every timer by ~0.2 s)
        gc.freeze()
    except SitlError as exc:
        print(f"sitl: {exc}", file=sys.stderr)
        return 2
    try:
        doomed = _kill_list(args.kill, fleet)
        if args.fleet_out is not None:
            fleet.write_fleet_yaml(args.fleet_out)
        nets = fleet.networks()
        print(
            f"sitl: {len(fleet.vehicles)} vehicles on {len(nets)} network(s) up in "
            f"{time.monotonic() - t0:.2f} s; network k sends to 127.0.0.1:{args.base_port}+k"
            + (f"; wrote {args.fleet_out}" if args.fleet_out else ""),
            flush=True,
        )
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
                print(f"sitl: clock at {fleet.clock.now_s():.1f} s after start_utc", flush=True)
            if doomed and fleet.clock.now_s() >= args.kill_at_s:
                for drone_id, vehicle in doomed:
                    vehicle.set_dead(True)  # type: ignore[attr-defined]
                    print(f"sitl: drone {drone_id} stopped answering", flush=True)
                doomed = []
            # kills and jumps are polled: 20 ms of wall time is a fraction of a simulated second
            tick = 0.02 if (doomed or args.jump_on_sigusr1 is not None) else 0.5
            stop.wait(tick if left is None else min(tick, left))
    except SitlError as exc:
        print(f"sitl: {exc}", file=sys.stderr)
        return 2
    finally:
        fleet.stop()
    print("sitl: stopped", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
