"""How fast a rehearsal can run while telemetry keeps up, and where its time goes.

For each clock speed: rehearse a built mission set (the fake fleet on loopback, the real
uploader) and print, from that one run:
- wall seconds of each phase (upload, prepare (streams, GUIDED), start (arm, MISSION_START), flight, compare) and in all,
- the flight's datagrams a second at the ground, and both processes' CPU (one core = 1.0),
- positions received per drone as a fraction of those asked for (1.0 = telemetry kept up),
- the figures (max deviation, min separation), to see what sparse telemetry does to them.

    python benchmarks/rehearse.py missions/<show> [--speeds 2,5,10] [--interval 1.0]

``DATAGRAMS_PER_WALL_S`` in showgen/rehearse/run.py (the default speed's budget) comes from
the datagrams a second at which the fraction stays near 1. Loopback only; each run ends by
itself.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

from showgen.rehearse import RehearsalOptions, rehearse


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("missions", type=Path, help="a built missions/<show> folder")
    p.add_argument("--speeds", default="2,5,10", help="clock speeds to try")
    p.add_argument("--interval", type=float, default=None, help="simulated s between positions")
    p.add_argument("--loss", type=float, default=0.0)
    args = p.parse_args()
    print(
        f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} "
        "(other work on the machine slows both processes)"
    )
    head = (
        f"{'speed':>6} {'interval':>8} {'upload':>7} {'prepare':>7} {'start':>6} {'flight':>7} "
        f"{'total':>7} {'dgram/s':>8} {'gnd CPU':>7} {'fleet CPU':>9} {'pos frac':>8} "
        f"{'max dev':>8} {'min sep':>8}"
    )
    print(head)
    for speed in (float(s) for s in args.speeds.split(",")):
        with tempfile.TemporaryDirectory() as out:
            report, _ = rehearse(
                args.missions,
                RehearsalOptions(
                    speed=speed,
                    loss=args.loss,
                    telemetry_interval_s=args.interval,
                    quiet=True,
                    out=Path(out),
                ),
            )
        t = report["timings_s"]
        load = report.get("flight_load", {})
        c = report["clock"]
        print(
            f"{speed:6.1f} {c['telemetry_interval_s']:8.2f} {t['upload_s']:7.1f} "
            f"{t.get('prepare_s', 0):7.1f} {t['start_s']:6.1f} {t['flight_s']:7.1f} "
            f"{t['total_s']:7.1f} {load.get('datagrams_per_s', 0):8.0f} "
            f"{load.get('ground_cpu_per_s', 0):7.2f} {load.get('fleet_cpu_per_s') or 0:9.2f} "
            f"{c['positions_received_fraction']:8.2f} {report['max_deviation_m'] or 0:8.2f} "
            f"{report['min_separation_m'] or 0:8.2f}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
