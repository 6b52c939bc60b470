"""World-record scale: plan a synthetic three-display show of N drones, stage by stage.

    python benchmarks/scale.py 16000
    python benchmarks/scale.py 1000 16000     # each in turn, and the ratio (issue 17: <= 24x)

Launch grid -> takeoff -> disk -> ring -> rectangle (vertical display planes) -> landing,
through the real stages: choreograph (assignment, paths, timing), validate, missions
(build, reconstruct as flown, validate again) and export to a temporary folder. Prints per
stage the wall time, the CPU time of this process and its workers (user + system: what the
stage costs, whatever else loads the machine), the peak resident memory of this process
so far and the peak of this process and its forked workers together (PSS, sampled every
50 ms: shared pages counted once); the last line is one JSON object with n, total_s,
total_cpu_s, peak_rss_mb, peak_pss_with_workers_mb, per-stage seconds (wall and CPU) and
memory, and the load average before and after.

    python benchmarks/scale.py 16000 --shuffles 10

also solves every assigned transition (takeoff -> each display -> landing approach) again
in K seeded input orders (the design point sets, see ``assignment_instances``; order 0
as given, order k permutes both point sets with seed k), each certified over all pairs,
and prints per transition the min / median / max seconds (wall, and the CPU of this
process), max / median and max against the whole build (issue 17's bounds: max <= 2 x
median and <= a quarter of the build), with the load average; the JSON gets
``assign_shuffles``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import pickle
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from showgen import choreograph, files, mission, parallel, validate  # noqa: E402
from showgen.assign import assign  # noqa: E402
from showgen.config import Display, load_show  # noqa: E402
from showgen.fsio import staged_folder  # noqa: E402
from showgen.model import DisplayFormation, Formation  # noqa: E402


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


_SAMPLER = r"""
import os, select, sys
parent, me = sys.argv[1], str(os.getpid())
def pss_kb(pid):
    try:
        with open(f"/proc/{pid}/smaps_rollup") as f:
            for line in f:
                if line.startswith("Pss:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0
def tree(pid):
    out = [pid]
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{task}/children") as f:
                out += [k for c in f.read().split() if c != me for k in tree(c)]
    except OSError:
        pass
    return out
peak = 0
while True:
    peak = max(peak, sum(pss_kb(p) for p in tree(parent)))
    ready, _, _ = select.select([sys.stdin], [], [], 0.05)
    if ready:
        line = sys.stdin.readline()
        print(peak, flush=True)
        if not line:
            break
"""


class TreeMemory:
    """Peak proportional set size (PSS) of this process and its workers together, sampled
    every 50 ms from /proc by a separate process (a thread here would stop
    ``showgen.parallel`` from forking): workers share their parent's pages, so adding RSS
    figures would count those pages twice. 0 where /proc has no smaps_rollup."""

    def __init__(self) -> None:
        self._proc = subprocess.Popen(
            [sys.executable, "-c", _SAMPLER, str(os.getpid())],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )

    def peak_mb(self) -> float:
        """The peak so far."""
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._proc.stdin.write("\n")
        self._proc.stdin.flush()
        return int(self._proc.stdout.readline()) / 1024.0

    def stop(self) -> float:
        """The peak of the whole run; ends the sampler."""
        out, _ = self._proc.communicate(timeout=10)
        return int(out.split()[-1]) / 1024.0


def peak_rss_workers_mb() -> float:
    """The largest peak of the forked workers (showgen.parallel), 0 without any."""
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0


def hex_disk(n: int, spacing: float) -> np.ndarray:
    """n points of a hexagonal lattice (spacing apart) nearest the centre: (n, 2)."""
    r = math.sqrt(n * spacing * spacing * math.sqrt(3) / 2 / math.pi) * 1.2 + 2 * spacing
    k = int(r / spacing) + 2
    i, j = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1))
    x = (i + 0.5 * (j % 2)) * spacing
    y = j * spacing * math.sqrt(3) / 2
    p = np.stack([x.ravel(), y.ravel()], axis=1)
    order = np.argsort(np.hypot(p[:, 0], p[:, 1]), kind="stable")
    return p[order[:n]]


def rings(n: int, spacing: float) -> np.ndarray:
    """Concentric rings, spacing apart radially and along each ring: (n, 2)."""
    pts: list[np.ndarray] = []
    r = 3 * spacing
    left = n
    while left > 0:
        m = min(left, int(2 * math.pi * r / spacing))
        a = np.linspace(0, 2 * math.pi, m, endpoint=False) + r  # twist each ring
        pts.append(np.stack([r * np.cos(a), r * np.sin(a)], axis=1))
        left -= m
        r += spacing
    return np.concatenate(pts)[:n]


def rectangle(n: int, spacing: float) -> np.ndarray:
    cols = int(math.ceil(math.sqrt(n * 2)))
    rows = int(math.ceil(n / cols))
    i, j = np.meshgrid(np.arange(cols), np.arange(rows))
    p = np.stack([i.ravel() * spacing, j.ravel() * spacing], axis=1)[:n]
    return p - p.mean(axis=0)


def vertical(p2: np.ndarray, base_m: float) -> np.ndarray:
    """(x, up) in the display plane y = 0, lowest point at base_m."""
    out = np.zeros((len(p2), 3))
    out[:, 0] = p2[:, 0]
    out[:, 2] = p2[:, 1] - p2[:, 1].min() + base_m
    return out


def synthetic_show(n: int):
    base = load_show(ROOT / "tests" / "shows" / "small.yaml")
    side = int(math.ceil(math.sqrt(n)))
    min_sep = 1.0
    # 1.6 x min separation, the default show's ratio (2.4 m at 1.5 m): straight moves keep
    # >= 1.13 m (CAPT: spacing / sqrt 2), room for the missions' flown deviation (at
    # sqrt 2 x, 1.42 m, the flown paths came 3 cm under the limit)
    spacing = 1.6
    shapes = {
        "disk": vertical(hex_disk(n, spacing), 20.0),
        "rings": vertical(rings(n, spacing), 20.0),
        "rectangle": vertical(rectangle(n, spacing), 20.0),
    }
    top = max(float(p[:, 2].max()) for p in shapes.values())
    half = max(float(np.abs(p[:, 0]).max()) for p in shapes.values()) + side * 2.0
    limits = dataclasses.replace(
        base.limits,
        min_separation_m=min_sep,
        max_altitude_m=top + 20.0,
        geofence=dataclasses.replace(
            base.limits.geofence,
            polygon_en_m=((-half, -half), (half, -half), (half, half), (-half, half)),
            max_altitude_m=top + 20.0,
        ),
    )
    displays = tuple(
        Display(
            name=name,
            image=base.displays[0].image,
            operator="canny",
            plane="vertical",
            viewing_angle_deg=25.0,
            size_m=float(np.ptp(p[:, [0, 2]], axis=0).max()),
            pixel_scale_m=None,
            base_altitude_m=20.0,
            hold_s=5.0,
            line=0,
        )
        for name, p in shapes.items()
    )
    show = dataclasses.replace(
        base,
        name=f"scale-{n}",
        fleet=dataclasses.replace(base.fleet, count=n),
        launch=dataclasses.replace(
            base.launch, rows=side, cols=side, spacing_m=2.0, landing="nearest_free"
        ),
        limits=limits,
        formation_spacing_m=spacing,
        displays=displays,
        choreography=dataclasses.replace(base.choreography, planner="straight", sample_s=1.0),
    )
    forms = []
    for name, p in shapes.items():
        colors = np.full((n, 3), 255, dtype=np.uint8)
        form = Formation(name=name, positions=p, colors=colors, lit=np.ones(n, dtype=bool))
        forms.append(
            DisplayFormation(
                formation=form,
                operator="canny",
                operator_rule="synthetic",
                edge_pixel_counts={},
                edge_maps={},
                image_rgb=np.zeros((1, 1, 3), dtype=np.uint8),
                point_count=n,
                plane="vertical",
                altitude_m=None,
                distance_m=None,
                extent_m=float(np.ptp(p[:, [0, 2]], axis=0).max()),
                viewing_angle_deg=25.0,
                spacing_m=spacing,
                min_pairwise_distance_m=spacing,
                capacity=n,
                binding_limit="synthetic",
            )
        )
    return show, tuple(forms)


def assignment_instances(show, displays, n: int) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Each assigned transition's two point sets by design: the takeoff layers, the
    displays in order, the approach above the landing slots (layered). These are the sets
    before the choreography snaps them to the wire's grid (1e-7 degrees, whole cm): since
    it assigns the snapped points, the build's own solves (printed under "choreography")
    see millimetre-jittered sets with no exactly coinciding points and no exact plane."""
    lifted = choreograph.launch_grid(show.launch, n)
    lifted[:, 2] = choreograph.layered_heights(show.launch, n)
    names = ["takeoff", *(d.formation.name for d in displays), "approach"]
    sets = [lifted, *(np.asarray(d.formation.positions, float) for d in displays), lifted]
    return [(f"{names[k]}->{names[k + 1]}", sets[k], sets[k + 1]) for k in range(len(sets) - 1)]


def assignment_shuffles(show, displays, n: int, k: int) -> dict:
    """Every assigned transition solved in k input orders: seconds, certificate, cost."""
    out: dict = {}
    for name, a, b in assignment_instances(show, displays, n):
        runs, cpus, costs, certified, loads = [], [], [], [], []
        for seed in range(k):
            if seed == 0:
                ps, pg = np.arange(n), np.arange(n)
            else:
                rng = np.random.default_rng(seed)
                ps, pg = rng.permutation(n), rng.permutation(n)
            t0, c0 = time.perf_counter(), time.process_time()
            res = assign(a[ps], b[pg], show.choreography.objective)
            runs.append(round(time.perf_counter() - t0, 3))
            cpus.append(round(time.process_time() - c0, 3))
            costs.append(res.cost)
            certified.append(bool(res.certificate.get("optimal")))
            loads.append(round(os.getloadavg()[0], 2))
            print(
                f"{'':>22}  {name} order {seed}: {runs[-1]:.2f} s (CPU {cpus[-1]:.2f} s), "
                f"certified {certified[-1]}, "
                f"load {loads[-1]:.2f}; {res.method.split(',')[0]}",
                flush=True,
            )
        med = float(np.median(runs))
        out[name] = {
            "min_s": min(runs),
            "median_s": round(med, 3),
            "max_s": max(runs),
            "runs_s": runs,
            "cpu_s": cpus,
            "cpu_median_s": round(float(np.median(cpus)), 3),
            "cpu_max_s": max(cpus),
            "load_avg": loads,
            "all_certified": all(certified),
            "costs_equal": bool(np.ptp(costs) <= 1e-9 * max(abs(costs[0]), 1.0)),
            "method": res.method,
        }
    return out


def print_shuffles(shuffles: dict, k: int, build_s: float | None) -> None:
    against = f", against the whole build ({build_s:.1f} s)" if build_s else ""
    print(f"assignment in {k} input orders{against}:")
    for name, r in shuffles.items():
        vs_build = (
            f"max/build {r['max_s'] / max(build_s, 1e-9):5.3f} (<= 0.25)  " if build_s else ""
        )
        print(
            f"{name:>24}: min {r['min_s']:6.2f}  median {r['median_s']:6.2f}  max "
            f"{r['max_s']:6.2f} s   max/median {r['max_s'] / max(r['median_s'], 1e-9):4.2f} "
            f"(<= 2)  {vs_build}"
            f"CPU median {r['cpu_median_s']:.2f} max {r['cpu_max_s']:.2f} s, "
            f"certified {r['all_certified']}, one cost {r['costs_equal']}, "
            f"load {min(r['load_avg']):.1f}..{max(r['load_avg']):.1f}"
        )


def assign_only(n: int, k: int) -> None:
    """The assignment stage alone, in k input orders (no build: nothing to compare with)."""
    show, displays = synthetic_show(n)
    load_before = os.getloadavg()[0]
    shuffles = assignment_shuffles(show, displays, n, k)
    print_shuffles(shuffles, k, None)
    print(
        json.dumps(
            {
                "n": n,
                "assign_only": True,
                "load_avg": [round(load_before, 2), round(os.getloadavg()[0], 2)],
                "cores": os.cpu_count(),
                "assign_shuffles": {
                    name: {key: v for key, v in r.items() if key != "method"}
                    for name, r in shuffles.items()
                },
            }
        )
    )


def compare(sizes: list[int], shuffles: int) -> None:
    """Build each fleet size in a fresh process, one after the other (the same run: the
    same machine load, give or take), and print each build's time against the first's;
    ``--shuffles`` goes to the largest only."""
    results = []
    for n in sizes:
        extra = ["--shuffles", str(shuffles)] if shuffles and n == max(sizes) else []
        print(f"--- n = {n}", flush=True)
        proc = subprocess.run(
            [sys.executable, __file__, str(n), *extra],
            stdout=subprocess.PIPE,
            text=True,
            check=True,
        )
        print(proc.stdout, end="", flush=True)
        results.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    base = results[0]
    rows = []
    for r in results[1:]:
        wall, cpu = r["total_s"] / base["total_s"], r["total_cpu_s"] / base["total_cpu_s"]
        rows.append({"n": r["n"], "of_n": base["n"], "wall_ratio": wall, "cpu_ratio": cpu})
        print(
            f"n={r['n']} against n={base['n']}: {r['total_s']:.1f} s / {base['total_s']:.1f} s "
            f"= {wall:.1f}x wall, {cpu:.1f}x CPU ({r['n'] / base['n']:.0f}x the drones; "
            f"issue 17: <= 24x); peak with workers {r['peak_pss_with_workers_mb']:.0f} MB PSS "
            "(< 2,000 MB)"
        )
    print(json.dumps({"compare": rows, "runs": results}))


def main() -> None:
    ap = argparse.ArgumentParser(description="plan a synthetic N-drone show, stage by stage")
    ap.add_argument(
        "n",
        type=int,
        nargs="*",
        default=[1000],
        help="fleet sizes; several: each built in its own process in turn, then the ratio "
        "of each build to the first (e.g. 1000 16000: issue 17's <= 24x)",
    )
    ap.add_argument(
        "--save-choreography", metavar="PICKLE", help="keep the planned choreography in a file"
    )
    ap.add_argument(
        "--choreography",
        metavar="PICKLE",
        help="load the choreography a --save-choreography run kept, instead of planning it "
        "(to time the later stages alone; the JSON says so)",
    )
    ap.add_argument(
        "--shuffles",
        type=int,
        default=0,
        metavar="K",
        help="solve each assigned transition again in K seeded input orders (min/median/max)",
    )
    ap.add_argument(
        "--assign-only",
        action="store_true",
        help="with --shuffles: time the assignments alone, without building the show",
    )
    args = ap.parse_args()
    if len(args.n) > 1:
        compare(args.n, args.shuffles)
        return
    n = args.n[0]
    if args.assign_only:
        assign_only(n, max(args.shuffles, 1))
        return
    stages: dict[str, float] = {}
    cpu: dict[str, float] = {}
    memory: dict[str, float] = {}
    load_before = os.getloadavg()[0]
    tree = TreeMemory()
    tree_memory: dict[str, float] = {}

    def cpu_s() -> float:
        # this process and the workers it waited for (a stage may fork)
        me, kids = (
            resource.getrusage(resource.RUSAGE_SELF),
            resource.getrusage(resource.RUSAGE_CHILDREN),
        )
        return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime

    def timed(name, fn, *args):
        t0, c0 = time.perf_counter(), cpu_s()
        out = fn(*args)
        stages[name] = round(time.perf_counter() - t0, 3)
        cpu[name] = round(cpu_s() - c0, 3)
        memory[name] = round(peak_rss_mb(), 1)
        tree_memory[name] = round(tree.peak_mb(), 1)
        print(
            f"{name:>22}: {stages[name]:8.2f} s  (CPU {cpu[name]:7.2f} s)   "
            f"peak RSS {memory[name]:8.1f} MB, with workers (PSS) {tree_memory[name]:8.1f} MB",
            flush=True,
        )
        return out

    show, displays = timed("synthetic formations", synthetic_show, n)
    if args.choreography:
        with open(args.choreography, "rb") as f:
            choreo = timed("choreography (loaded)", pickle.load, f)
        if choreo.trajectories.positions.shape[0] != n:
            raise SystemExit(f"{args.choreography} holds another fleet size; plan it again")
    else:
        choreo = timed("choreography", choreograph.choreograph, show, displays)
    if args.save_choreography:
        with open(args.save_choreography, "wb") as f:
            pickle.dump(choreo, f, protocol=pickle.HIGHEST_PROTOCOL)
    for tr in choreo.transitions:
        cert = tr.details.get("assignment_certificate", {})
        print(
            f"{'':>22}  {tr.name}: assign {tr.solve_s:.2f} s "
            f"({tr.details.get('assignment_method', '?')}, certificate "
            f"{'checked' if cert.get('checked') else 'none'}), {tr.duration_s:.0f} s flight"
        )
    check = timed("validate", validate.validate, choreo.trajectories, show.limits)
    missions = timed("missions", mission.build_missions, show, choreo)
    flown = timed("reconstruct as flown", mission.reconstruct_trajectories, show, missions, choreo)
    check_flown = timed("validate as flown", validate.validate, flown, show.limits)

    tmp = tempfile.TemporaryDirectory(prefix="showgen-scale-")

    def export() -> None:
        # what `showgen build` does: write into a staging folder, sync it, swap it in
        with staged_folder(Path(tmp.name) / show.name) as stage:
            files.write_mission_set(stage, show, missions)

    timed("export", export)
    written_mb = sum(f.stat().st_size for f in (Path(tmp.name) / show.name).iterdir()) / 1e6
    tmp.cleanup()  # deleting thousands of files is not part of a build
    print(f"{'':>22}  {written_mb:.0f} MB written", flush=True)
    total = round(sum(v for k, v in stages.items() if k != "synthetic formations"), 3)
    total_cpu = round(sum(v for k, v in cpu.items() if k != "synthetic formations"), 3)
    assign_s = {tr.name: round(tr.solve_s, 3) for tr in choreo.transitions}
    tree_peak_mb = tree.stop()
    shuffles = assignment_shuffles(show, displays, n, args.shuffles) if args.shuffles else {}
    if shuffles:
        print_shuffles(shuffles, args.shuffles, total)
    print(
        f"n={n}: total {total:.1f} s, CPU {total_cpu:.1f} s (formations excluded), peak RSS "
        f"{peak_rss_mb():.0f} MB (workers {peak_rss_workers_mb():.0f} MB each at most, "
        f"{parallel.workers()} of them; all together at most {tree_peak_mb:.0f} MB PSS), "
        f"load average {load_before:.1f} -> "
        f"{os.getloadavg()[0]:.1f} "
        f"on {os.cpu_count()} cores, "
        f"min separation planned {check.min_separation_m:.2f} m, as flown "
        f"{check_flown.min_separation_m:.2f} m, violations {len(check.violations)} / "
        f"{len(check_flown.violations)}"
    )
    print(
        json.dumps(
            {
                "n": n,
                "choreography_from": args.choreography or "planned",
                "total_s": total,
                "total_cpu_s": total_cpu,
                "peak_rss_mb": round(peak_rss_mb(), 1),
                "peak_rss_workers_mb": round(peak_rss_workers_mb(), 1),
                "peak_pss_with_workers_mb": round(tree_peak_mb, 1),
                "stages_peak_rss_mb": memory,
                "stages_peak_pss_with_workers_mb": tree_memory,
                "workers": parallel.workers(),
                "export_mb": round(written_mb, 1),
                "stages_s": stages,
                "stages_cpu_s": cpu,
                "load_avg": [round(load_before, 2), round(os.getloadavg()[0], 2)],
                "cores": os.cpu_count(),
                "assign_s": assign_s,
                "assign_shuffles": {
                    name: {k: v for k, v in r.items() if k != "method"}
                    for name, r in shuffles.items()
                },
                "min_separation_m": round(check.min_separation_m, 3),
                "min_separation_flown_m": round(check_flown.min_separation_m, 3),
            }
        )
    )


if __name__ == "__main__":
    main()
