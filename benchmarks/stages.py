"""Build time of each choreography stage for N = 900, 2,000 and 5,000 drones (one run each).

Synthetic show: a square launch grid (3 m) -> layered takeoff -> a vertical grid picture
(2.13 m) -> a vertical hex disk picture (2.13 m) -> landing on the own slots. Stages timed:

- assign: the squared-cost assignment of the two display transitions;
- plan: APF paths of the grid -> disk transition (straight lines need no planning);
- timing: the ArduCopter S-curve timing (``moves.plan_legs``, with its retiming over the
  parameter spread) and keyframe sampling of both transitions (straight) and of the APF
  paths cut into 12 legs;
- validate: the validator over the whole choreography (built by ``choreograph``);
- choreograph: the whole stage as the CLI calls it (planner from show.yaml: auto).

Then one APF step of the KD-tree version against the O(N^2) transcription
(``plan.apf_step_reference``) as a ratio, measured once on the same drones.

Run: /work/venv/bin/python benchmarks/stages.py [--sizes 900,2000,5000] [--reference-max 2000]
Figures are from one run on this machine; nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from showgen import moves, plan  # noqa: E402
from showgen.assign import assign  # noqa: E402
from showgen.choreograph import choreograph, launch_grid, layered_heights  # noqa: E402
from showgen.config import load_show  # noqa: E402
from showgen.model import DisplayFormation, Formation  # noqa: E402
from showgen.validate import describe, validate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SPACING = 2.13
DISTANCE = 200.0  # the pictures' plane, metres north of the launch grid
BASE = 20.0


def vertical_grid(n: int) -> np.ndarray:
    cols = math.ceil(math.sqrt(n))
    r, c = np.divmod(np.arange(n), cols)
    return np.stack([(c - (cols - 1) / 2) * SPACING, np.full(n, DISTANCE), BASE + r * SPACING], 1)


def vertical_hex_disk(n: int) -> np.ndarray:
    """The n hex-lattice points nearest the centre of a vertical disk."""
    k = math.ceil(math.sqrt(n)) + 4
    i, j = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1))
    x = (i + 0.5 * (j % 2)) * SPACING
    z = j * SPACING * math.sqrt(3) / 2
    pts = np.stack([x.ravel(), z.ravel()], 1)
    pts = pts[np.argsort((pts**2).sum(1), kind="stable")[:n]]
    top = BASE - pts[:, 1].min()
    return np.stack([pts[:, 0], np.full(n, DISTANCE + 20.0), top + pts[:, 1]], 1)


def display(name: str, pos: np.ndarray) -> DisplayFormation:
    n = len(pos)
    return DisplayFormation(
        formation=Formation(
            name, pos, np.tile(np.array([255, 200, 0], np.uint8), (n, 1)), np.ones(n, bool)
        ),
        operator="canny",
        operator_rule="benchmark",
        edge_pixel_counts={},
        edge_maps={},
        image_rgb=np.zeros((1, 1, 3), np.uint8),
        point_count=n,
        plane="vertical",
        altitude_m=None,
        distance_m=DISTANCE,
        extent_m=float(np.ptp(pos, 0).max()),
        viewing_angle_deg=25.0,
        spacing_m=SPACING,
        min_pairwise_distance_m=SPACING,
        capacity=n,
        binding_limit="benchmark",
    )


def synthetic_show(n: int):
    base = load_show(ROOT / "show.yaml")
    side = math.ceil(math.sqrt(n))
    half = max(base.limits.geofence.polygon_en_m[1][0], DISTANCE + 100.0, side * 3.0)
    fence = dataclasses.replace(
        base.limits.geofence,
        polygon_en_m=((-half, -half), (half, -half), (half, half), (-half, half)),
    )
    ceiling = BASE + 2 * side * SPACING + 20
    limits = dataclasses.replace(
        base.limits,
        max_altitude_m=max(base.limits.max_altitude_m, ceiling),
        geofence=dataclasses.replace(fence, max_altitude_m=max(fence.max_altitude_m, ceiling)),
    )
    d0 = dataclasses.replace(base.displays[0], name="grid", hold_s=5.0)
    d1 = dataclasses.replace(base.displays[1], name="disk", hold_s=5.0)
    show = dataclasses.replace(
        base,
        fleet=dataclasses.replace(base.fleet, count=n),
        launch=dataclasses.replace(base.launch, rows=side, cols=side),
        limits=limits,
        displays=(d0, d1),
    )
    return show, (display("grid", vertical_grid(n)), display("disk", vertical_hex_disk(n)))


def clock() -> float:
    return time.perf_counter()


def run(n: int, reference_max: int) -> None:
    show, displays = synthetic_show(n)
    lim = show.limits
    launch = launch_grid(show.launch, n)
    lifted = launch.copy()
    lifted[:, 2] = layered_heights(show.launch, n)
    grid = displays[0].formation.positions
    disk = displays[1].formation.positions
    sample = show.choreography.sample_s

    t0 = clock()
    a1 = assign(lifted, grid, "squared")
    g1 = grid[a1.assignment]
    a2 = assign(g1, disk, "squared")
    g2 = disk[a2.assignment]
    t_assign = clock() - t0

    t0 = clock()
    apf = plan.plan_apf(g1, g2, show.choreography.apf, min_separation_m=lim.min_separation_m)
    t_plan = clock() - t0

    t0 = clock()
    for s, g in ((lifted, g1), (g1, g2)):
        legs = moves.plan_legs(np.stack([s, g], axis=1), show)
        legs.positions(moves.keyframe_times(legs.duration_s, sample))
    t_timing_straight = clock() - t0
    t0 = clock()
    idx = np.unique(np.round(np.linspace(0, apf.paths.shape[1] - 1, 13)).astype(int))
    apf_legs = moves.plan_legs(apf.paths[:, idx], show)
    apf_legs.positions(moves.keyframe_times(apf_legs.duration_s, sample))
    t_timing_apf = clock() - t0

    t0 = clock()
    ch = choreograph(show, displays)
    t_choreo = clock() - t0
    tr = ch.trajectories
    t0 = clock()
    res = validate(tr, lim)
    t_validate = clock() - t0

    print(f"N = {n}: {tr.positions.shape[1]} keyframes, show {tr.t[-1]:.0f} s")
    print(f"  assign     {t_assign:8.3f} s  ({a1.method}; {a2.method})")
    print(
        f"  plan (APF) {t_plan:8.3f} s  ({apf.iterations} iterations, "
        f"{int(apf.converged.sum())}/{n} converged)"
    )
    print(f"  timing     {t_timing_straight:8.3f} s  straight (2 transitions, sampled)")
    print(
        f"             {t_timing_apf:8.3f} s  APF paths ({apf_legs.duration_s:.0f} s, "
        f"{apf_legs.leg_count} legs)"
    )
    print(f"  validate   {t_validate:8.3f} s  whole show: {describe(res)}")
    planners = ", ".join(f"{t.name}: {t.planner}" for t in ch.transitions)
    print(f"  choreograph{t_choreo:8.3f} s  whole stage ({planners})")

    # one APF step: KD-tree version vs the O(N^2) transcription, same drones, same rng
    q = g1 + 0.5 * (g2 - g1)  # mid-transition: neighbours inside R
    rng_a, rng_b = np.random.default_rng(0), np.random.default_rng(0)
    ap = show.choreography.apf
    t0 = clock()
    fast = plan.apf_step(q, g2, ap.step_m, ap, rng_a)
    t_fast = clock() - t0
    if n <= reference_max:
        t0 = clock()
        ref = plan.apf_step_reference(q, g2, ap.step_m, ap, rng_b)
        t_ref = clock() - t0
        diff = float(np.abs(fast - ref).max())
        print(
            f"  APF step   {t_fast * 1e3:8.2f} ms KD-tree vs {t_ref * 1e3:.0f} ms O(N^2) reference: "
            f"ratio {t_ref / t_fast:.0f}x, max difference {diff:.1e} m"
        )
    else:
        print(
            f"  APF step   {t_fast * 1e3:8.2f} ms KD-tree (reference skipped above "
            f"N = {reference_max}: --reference-max)"
        )
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"  peak RSS so far {rss:.0f} MB")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="900,2000,5000")
    p.add_argument("--reference-max", type=int, default=2000)
    args = p.parse_args()
    print(f"machine: {os.cpu_count()} cores; numpy {np.__version__}")
    for n in (int(x) for x in args.sizes.split(",")):
        run(n, args.reference_max)


if __name__ == "__main__":
    main()
