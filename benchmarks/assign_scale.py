"""Squared-cost assignment at show scale: showgen.assign against dense scipy, N = 1k .. 16k.

Instances like the show's (metres, show frame):

- ``grid_to_vertical``: launch grid on the ground (2 m) -> vertical display plane (hex,
  2 m, centred 100 m up, 60 m north): the exact 1-D sort path;
- ``grid_to_horizontal``: launch grid -> horizontal display (hex disk, 2 m) at 100 m;
- ``plane_to_disk``: 1 m jittered grid -> uniform random disk, same vertical plane;
- ``plane_to_plane``: display -> display in one vertical plane (hex annulus -> jittered
  2:1 rectangle), the typical transition;
- ``layers_to_vertical``: the show's first transition, from the takeoff layers (launch grid
  at 5 and 7 m, a checkerboard) to a vertical display: seen from the plane, each launch
  column's drones on one layer coincide (groups of ~sqrt(N)/2 identical starts);
- ``vertical_to_layers``: the landing approach, a vertical display (2:1 rectangle) to
  above the launch slots on the same two layers (identical goals).

Each solve runs in a fresh process (so its peak RSS is its own; the import baseline is
printed). Dense reference: scipy ``linear_sum_assignment`` on the centred instance (each
set minus its centroid, which keeps the optimum and made scipy 4x faster), only for
N <= 5,000 (``--dense-max``). Printed per row: wall seconds, peak RSS, the cost, whether
it equals dense to 1e-9 relative, the dense/fast ratio, the method and certificate rounds.
The last line is one JSON object with every row. Figures from one run; nothing asserts.

Usage: python benchmarks/assign_scale.py [--sizes 1000 2000 5000 10000 16000]
       [--dense-max 5000] [--dense-cases plane_to_disk plane_to_plane]
(at the largest dense size only ``--dense-cases`` get a dense run: scipy takes minutes on
the lattice cases there; every case gets one below it.)
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

CASES = (
    "grid_to_vertical",
    "grid_to_horizontal",
    "plane_to_disk",
    "plane_to_plane",
    "layers_to_vertical",
    "vertical_to_layers",
)


def launch_grid(n: int, spacing_m: float = 2.0) -> np.ndarray:
    cols = int(np.ceil(np.sqrt(n)))
    i = np.arange(n)
    return np.c_[(i % cols) * spacing_m, (i // cols) * spacing_m, np.zeros(n)]


def hex_points(n: int, spacing_m: float, keep: str = "disk") -> np.ndarray:
    """n points of a hex lattice (u, w), the n closest to the centre (disk) or an annulus."""
    side = int(np.ceil(np.sqrt(n * 3.0))) + 4
    a, b = np.meshgrid(np.arange(-side, side + 1), np.arange(-side, side + 1))
    u = (a + 0.5 * (b % 2)) * spacing_m
    w = b * spacing_m * np.sqrt(3) / 2
    pts = np.c_[u.ravel(), w.ravel()]
    r = np.hypot(pts[:, 0], pts[:, 1])
    if keep == "annulus":  # drop the inner third of the radius
        r_out = np.sort(r)[int(n * 1.12)]
        r = np.where(r < r_out / 3.0, np.inf, r)
    return pts[np.argsort(r, kind="stable")[:n]]


def instance(case: str, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    if case == "grid_to_vertical":
        d = hex_points(n, 2.0)
        return launch_grid(n), np.c_[d[:, 0] + 40.0, np.full(n, 60.0), d[:, 1] + 100.0]
    if case == "grid_to_horizontal":
        d = hex_points(n, 2.0)
        return launch_grid(n), np.c_[d[:, 0] + 40.0, d[:, 1] + 60.0, np.full(n, 100.0)]
    if case == "plane_to_disk":
        cols = int(np.ceil(np.sqrt(n)))
        i = np.arange(n)
        g = np.c_[(i % cols) * 1.0, (i // cols) * 1.0] + rng.uniform(-0.3, 0.3, (n, 2))
        r = np.sqrt(rng.random(n)) * np.sqrt(n / np.pi)
        t = rng.random(n) * 2 * np.pi
        start = np.c_[g[:, 0], np.full(n, 60.0), g[:, 1] + 40.0]
        goal = np.c_[r * np.cos(t) + cols / 2, np.full(n, 60.0), r * np.sin(t) + 40.0 + cols / 2]
        return start, goal
    if case == "plane_to_plane":
        a = hex_points(n, 2.0, keep="annulus")
        w = int(np.ceil(np.sqrt(2 * n)))
        i = np.arange(n)
        b = np.c_[(i % w) * 1.5, (i // w) * 1.5] + rng.uniform(-0.2, 0.2, (n, 2))
        start = np.c_[a[:, 0] + 50.0, np.full(n, 60.0), a[:, 1] + 120.0]
        goal = np.c_[b[:, 0], np.full(n, 60.0), b[:, 1] + 80.0]
        return start, goal
    if case in ("layers_to_vertical", "vertical_to_layers"):
        grid = launch_grid(n)
        cols = int(np.ceil(np.sqrt(n)))
        grid[:, 2] = 5.0 + 2.0 * ((np.arange(n) % cols + np.arange(n) // cols) % 2)
        if case == "layers_to_vertical":
            d = hex_points(n, 1.5)
            return grid, np.c_[d[:, 0] + 40.0, np.full(n, 60.0), d[:, 1] + 100.0]
        w = int(np.ceil(np.sqrt(2 * n)))
        i = np.arange(n)
        return np.c_[(i % w) * 1.5, np.full(n, 60.0), (i // w) * 1.5 + 20.0], grid
    raise ValueError(case)


def _run(job: dict, out: mp.Queue) -> None:
    base_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial.distance import cdist

    from showgen.assign import assign

    start, goal = instance(job["case"], job["n"])
    assign(start[:50], goal[:50], "squared")  # load everything once, outside the timing
    t0 = time.perf_counter()
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    if job["solver"] == "fast":
        res = assign(start, goal, "squared")
        wall = time.perf_counter() - t0
        row = {
            "cost": res.cost,
            "method": res.method.split(" (")[0].split(",")[0],
            "certified": bool(res.certificate.get("optimal")),
            "rounds": res.certificate.get("rounds", 1),
            "gap_bound_m2": res.certificate.get("gap_bound"),
        }
    else:
        c = cdist(start - start.mean(axis=0), goal - goal.mean(axis=0), "sqeuclidean")
        r, k = linear_sum_assignment(c)
        wall = time.perf_counter() - t0
        d = start[r] - goal[k]
        row = {"cost": float(np.einsum("ij,ij->", d, d)), "method": "dense scipy (centred)"}
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    peak_mb = r1.ru_maxrss / 1024
    out.put(
        {
            **job,
            **row,
            "wall_s": wall,
            "cpu_s": cpu,
            "peak_rss_mb": peak_mb,
            "import_rss_mb": base_mb,
        }
    )


def run(job: dict) -> dict:
    ctx = mp.get_context("spawn")
    q: mp.Queue = ctx.Queue()
    p = ctx.Process(target=_run, args=(job, q))
    p.start()
    res = q.get()
    p.join()
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 2000, 5000, 10000, 16000])
    ap.add_argument("--dense-max", type=int, default=5000)
    ap.add_argument(
        "--dense-cases",
        nargs="+",
        default=["plane_to_disk", "plane_to_plane"],
        help="cases given a dense reference at the largest dense size (all get it below it)",
    )
    ap.add_argument("--cases", nargs="+", default=list(CASES))
    args = ap.parse_args()
    print(
        f"machine: {platform.machine()} {os.cpu_count()} cores, {platform.python_version()}, "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    rows = []
    head = (
        f"{'case':20s} {'N':>6s} {'fast s':>8s} {'cpu s':>6s} {'MB':>5s} "
        f"{'dense s':>8s} {'cpu s':>7s} {'MB':>5s} {'ratio':>7s} {'equal':>6s}  method"
    )
    print(head)
    for n in args.sizes:
        for case in args.cases:
            fast = run({"case": case, "n": n, "solver": "fast"})
            dense = None
            big = n == max([s for s in args.sizes if s <= args.dense_max], default=-1)
            if n <= args.dense_max and (not big or case in args.dense_cases):
                dense = run({"case": case, "n": n, "solver": "dense"})
            equal = ratio = None
            if dense is not None:
                equal = abs(fast["cost"] - dense["cost"]) <= 1e-9 * max(dense["cost"], 1.0)
                ratio = dense["wall_s"] / fast["wall_s"]
            rows.append({"fast": fast, "dense": dense, "equal": equal, "ratio": ratio})
            ds = (
                f"{dense['wall_s']:8.2f} {dense['cpu_s']:7.2f} {dense['peak_rss_mb']:5.0f}"
                if dense
                else f"{'-':>8s} {'-':>7s} {'-':>5s}"
            )
            rs = f"{ratio:7.0f}x" if ratio is not None else f"{'-':>8s}"
            eq = {True: "yes", False: "NO", None: "-"}[equal]
            print(
                f"{case:20s} {n:6d} {fast['wall_s']:8.3f} {fast['cpu_s']:6.2f} {fast['peak_rss_mb']:5.0f} "
                f"{ds} {rs} {eq:>6s}  "
                f"{fast['method']}, certified={fast['certified']}, rounds={fast['rounds']}",
                flush=True,
            )
    base = rows[0]["fast"]["import_rss_mb"] if rows else 0.0
    print(f"(peak RSS includes about {base:.0f} MB of imports in each fresh process)")
    top = [r["fast"] for r in rows if r["fast"]["n"] == max(args.sizes)]
    if top:
        print(
            f"N = {top[0]['n']}: slowest fast solve {max(f['wall_s'] for f in top):.2f} s wall, "
            f"{max(f['cpu_s'] for f in top):.2f} s CPU (target < 5 s with certificate); "
            f"peak RSS {max(f['peak_rss_mb'] for f in top):.0f} MB (target < 2,000 MB); "
            f"all certified: {all(f['certified'] for f in top)}"
        )
    dense_n = [r for r in rows if r["dense"] is not None]
    if dense_n:
        m = max(r["fast"]["n"] for r in dense_n)
        big = [r for r in dense_n if r["fast"]["n"] == m]
        wall = min(r["ratio"] for r in big)
        cpu = min(r["dense"]["cpu_s"] / max(r["fast"]["cpu_s"], 1e-9) for r in big)
        print(
            f"N = {m}: dense scipy / fast, smallest ratio {wall:.0f}x wall, {cpu:.0f}x CPU "
            f"(target >= 20x); costs equal to dense everywhere: "
            f"{all(r['equal'] for r in dense_n)}"
        )
    print(f"load average at the end {os.getloadavg()[0]:.2f} (2 cores shared: compare in one run)")
    print(json.dumps({"assign_scale": rows}, default=float))


if __name__ == "__main__":
    main()
