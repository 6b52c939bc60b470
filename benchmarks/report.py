"""How long the report takes on a show: summary, figures, animation, memo (one run).

    python benchmarks/report.py [show.yaml]

Prints wall and CPU seconds per part. The stages before the report run first
(``pipeline.build_show``, not timed here).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from showgen import report
from showgen.cli.console import Console
from showgen.config import load_show
from showgen.pipeline import build_show, summary_of
from showgen.report import animation, figures
from showgen.report.memo import FigureRef, memo_blocks, to_html, to_markdown


def cpu() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("show", nargs="?", default="show.yaml")
    args = ap.parse_args()
    show = load_show(args.show)
    built = build_show(show, Console(total=6), force=True)
    choreo, displays = built.choreography, built.displays
    n, k = choreo.trajectories.positions.shape[:2]
    print(
        f"\n{show.name}: {n} drones, {k} keyframes, {len(displays)} displays, "
        f"{len(choreo.transitions)} transitions; {os.cpu_count()} cores"
    )
    rows = []

    def timed(name, fn):
        w0, c0 = time.perf_counter(), cpu()
        out = fn()
        rows.append((name, time.perf_counter() - w0, cpu() - c0))
        return out

    summary = timed("summarize", lambda: summary_of(show, built))
    figs = timed("figures", lambda: figures.all_figures(show, displays, choreo, summary))
    tmp = Path(tempfile.mkdtemp(prefix="report-bench-"))
    try:
        which = shutil.which
        animation.shutil.which = lambda name: None  # the GIF alone first
        timed(
            "animation gif",
            lambda: animation.write_animation(
                tmp,
                choreo.trajectories,
                displays,
                show.site.heading_deg,
                show.report.animation_fps,
                show.report.animation_seconds,
            ),
        )
        animation.shutil.which = which
        if which("ffmpeg"):
            timed(
                "animation gif+mp4",
                lambda: animation.write_animation(
                    tmp,
                    choreo.trajectories,
                    displays,
                    show.site.heading_deg,
                    show.report.animation_fps,
                    show.report.animation_seconds,
                ),
            )
        refs = [FigureRef(f.name, f.title, f.caption) for f in figs]
        files = {f.name: f.png for f in figs}
        timed(
            "memo md+html",
            lambda: (
                to_markdown(memo_blocks(summary, refs)),
                to_html(memo_blocks(summary, refs), files, "memo"),
            ),
        )
        timed(
            "write_report (all)",
            lambda: report.write_report(tmp / "all", show, displays, choreo, summary),
        )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"{'part':22s} {'wall s':>8s} {'cpu s':>8s}")
    for name, w, c in rows:
        print(f"{name:22s} {w:8.2f} {c:8.2f}")
    load = os.getloadavg()[0]
    print(f"load average during the run: {load:.1f} (wall grows with other work on the machine)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
