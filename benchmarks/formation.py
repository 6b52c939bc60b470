"""The formation stage on the default show: time per step, and the walk against linspace.

For each display of show.yaml (900 drones, 2.13 m spacing, 120 m vertical pictures):
reading and edge maps (five operators), the auto operator rule, the capacity walk, the
sampling of N points, and the whole ``build_displays``; wall and CPU seconds. Then the
nearest-neighbour spread of the sampler against the paper's linspace over pixel indices
(the same N, the same edge map): min / mean / max NN distance, its coefficient of
variation, the coverage (edge pixels within one mean NN distance of a point) and the
farthest edge pixel from any point.

Run: /work/venv/bin/python benchmarks/formation.py [show.yaml]
Figures are from one run on this machine; nothing here asserts a time.
"""

from __future__ import annotations

import os
import resource
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from showgen import formation as F  # noqa: E402
from showgen.config import load_show  # noqa: E402


def clock() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def since(t: tuple[float, float]) -> str:
    w, c = clock()
    return f"{w - t[0]:6.2f} s wall {c - t[1]:6.2f} s cpu"


def main() -> None:
    path = (
        Path(sys.argv[1])
        if len(sys.argv) > 1
        else Path(__file__).resolve().parents[1] / "show.yaml"
    )
    show = load_show(path)
    n = show.fleet.count or 0
    print(
        f"show {path} · {os.cpu_count()} cores · N = {n or 'auto'} · spacing {show.formation_spacing_m:g} m"
    )
    for d in show.displays:
        t = clock()
        rgb = F.read_image_rgb(d.image, d.name)
        maps = F.edge_maps(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))
        t_edges = since(t)
        t = clock()
        op, _rule = F.choose_operator(maps) if d.operator == "auto" else (d.operator, "")
        t_auto = since(t)
        scale = d.size_m / max(rgb.shape[:2]) if d.size_m else d.pixel_scale_m
        paths = [p * scale for p in F.edge_contours_px(maps[op])]
        t = clock()
        cap = len(F.walk_sample(paths, show.formation_spacing_m))
        t_cap = since(t)
        k = min(n or cap, cap)
        t = clock()
        ours, used = F.sample_points(paths, k, show.formation_spacing_m)
        t_sample = since(t)
        counts = " ".join(f"{name} {int(m.sum())}" for name, m in maps.items())
        print(
            f"\n{d.name}: {rgb.shape[1]}x{rgb.shape[0]} px at {scale:.3f} m/px; edge pixels: {counts}"
        )
        print(f"  edge maps   {t_edges}\n  auto rule   {t_auto}  -> {op}")
        print(f"  capacity    {t_cap}  -> {cap} points at {show.formation_spacing_m:g} m")
        print(f"  sample {k:4d} {t_sample}  -> spacing used {used:.3f} m")
        rows, cols = np.nonzero(maps[op])
        edge_xy = (np.stack([cols, rows], axis=1) + 0.5) * scale
        lin = F.linspace_sample(maps[op], k) * scale
        for name, pts in (("walk", ours), ("linspace", lin)):
            s = F.nn_stats(pts, edge_xy)
            print(
                f"  {name:9s} NN min {s['nn_min_m']:5.2f} mean {s['nn_mean_m']:5.2f} "
                f"max {s['nn_max_m']:5.2f} m, cv {s['nn_cv']:.3f}, coverage "
                f"{100 * s['coverage']:5.1f}%, farthest edge pixel {s['cover_max_m']:5.2f} m"
            )
    t = clock()
    dfs = F.build_displays(show)
    print(f"\nbuild_displays, all {len(dfs)} displays: {since(t)}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory of this process: {peak:.0f} MB")


if __name__ == "__main__":
    main()
