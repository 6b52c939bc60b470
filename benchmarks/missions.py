"""The mission stage alone, fleet-wide against drone by drone, from one run.

    python benchmarks/missions.py 5000 [--sample 100]

Plans the synthetic show of ``scale.py`` (N drones), then builds the missions with
``build_missions`` (the fleet builder, in one process and with the machine's workers) and
with the per-drone reference builder (``items._build_refined``) for the first ``--sample``
drones, flies them back (``reconstruct_trajectories`` against ``fly_mission`` drone by drone)
and writes them (``write_mission_set`` into a staging folder). Prints wall and CPU seconds,
the per-drone figures extrapolated to N, the ratios, and checks that both builders made the
same items for the sampled drones. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from scale import synthetic_show  # noqa: E402

from showgen import choreograph, mission, parallel  # noqa: E402
from showgen.fsio import staged_folder  # noqa: E402
from showgen.mission import items as mi  # noqa: E402
from showgen.mission.reconstruct import fly_mission  # noqa: E402


def cpu_s() -> float:
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def timed(label: str, out: dict, fn, *args):
    t0, c0 = time.perf_counter(), cpu_s()
    res = fn(*args)
    out[label] = (round(time.perf_counter() - t0, 3), round(cpu_s() - c0, 3))
    print(f"{label:>34}: {out[label][0]:8.2f} s  (CPU {out[label][1]:7.2f} s)", flush=True)
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n", type=int, nargs="?", default=2000)
    ap.add_argument("--sample", type=int, default=100, help="drones built one by one")
    args = ap.parse_args()
    n = args.n
    sample = max(1, min(args.sample, n))
    fig: dict[str, tuple[float, float]] = {}
    show, displays = synthetic_show(n)
    choreo = timed("choreography", fig, choreograph.choreograph, show, displays)

    os.environ["SHOWGEN_WORKERS"] = "1"
    missions = timed("build_missions (1 process)", fig, mission.build_missions, show, choreo)
    del os.environ["SHOWGEN_WORKERS"]
    timed(
        f"build_missions ({parallel.workers()} workers)", fig, mission.build_missions, show, choreo
    )

    tol = mi.simplify_tolerance(show, choreo)
    geo = mi._quantize(show, choreo)

    def per_drone() -> list:
        return [mi._build_refined(show, choreo, i, tol, geo) for i in range(sample)]

    ref = timed(f"per-drone builder ({sample} drones)", fig, per_drone)
    same = all(
        repr(tuple(b.items)) == repr(m.items)
        and np.array_equal(np.asarray(b.path_t), m.waypoints_t)
        and np.array_equal(np.asarray(b.path_p), m.waypoints)
        for b, m in zip(ref, missions[:sample], strict=True)
    )

    flown = timed(
        "reconstruct_trajectories", fig, mission.reconstruct_trajectories, show, missions, choreo
    )
    t = choreo.trajectories.t

    def fly_one_by_one() -> list:
        return [fly_mission(show, m.items).positions(t) for m in missions[:sample]]

    one = timed(f"fly_mission ({sample} drones)", fig, fly_one_by_one)
    same_flight = all(np.array_equal(a, flown.positions[i]) for i, a in enumerate(one))

    with tempfile.TemporaryDirectory(prefix="showgen-missions-") as tmp:

        def export() -> None:
            with staged_folder(Path(tmp) / show.name) as stage:
                mission.write_mission_set(stage, show, missions)

        timed("write_mission_set", fig, export)

    scale = n / sample
    build_ref = fig[f"per-drone builder ({sample} drones)"][1] * scale
    fly_ref = fig[f"fly_mission ({sample} drones)"][1] * scale
    build_fleet = fig["build_missions (1 process)"][1]
    fly_fleet = fig["reconstruct_trajectories"][1]
    print(
        f"n={n}: per drone {build_ref:.0f} s CPU to build (extrapolated from {sample}), fleet "
        f"{build_fleet:.1f} s: x{build_ref / build_fleet:.0f}; fly back per drone {fly_ref:.0f} s, "
        f"fleet {fly_fleet:.1f} s: x{fly_ref / fly_fleet:.0f}; same items {same}, same flight "
        f"{same_flight}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )
    print(
        json.dumps(
            {
                "n": n,
                "sample": sample,
                "figures_s": {k: {"wall": w, "cpu": c} for k, (w, c) in fig.items()},
                "build_per_drone_cpu_s_extrapolated": round(build_ref, 1),
                "build_fleet_cpu_s": build_fleet,
                "build_ratio": round(build_ref / build_fleet, 1),
                "fly_per_drone_cpu_s_extrapolated": round(fly_ref, 1),
                "fly_fleet_cpu_s": fly_fleet,
                "fly_ratio": round(fly_ref / fly_fleet, 1),
                "same_items": same,
                "same_flight": same_flight,
                "load_avg": round(os.getloadavg()[0], 2),
                "cores": os.cpu_count(),
            }
        )
    )


if __name__ == "__main__":
    main()
