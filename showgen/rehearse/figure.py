"""rehearsal.png: planned vs flown tracks of a few drones, deviation and separation over time."""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from ..model import Trajectories
from ..rehearsal_compare import FlownTrack, deviation, flown_on_grid, nearest_series


def _picked(tracks: list[FlownTrack], report: dict[str, Any], count: int = 4) -> list[int]:
    """Indices into ``tracks``: the worst deviation, and others spread over the fleet."""
    devs = [
        (d["max_dev_m"] if d["max_dev_m"] is not None else -1.0, i)
        for i, d in enumerate(report["drones"])
    ]
    worst = max(devs)[1]
    spread = np.linspace(0, len(tracks) - 1, count).round().astype(int).tolist()
    out = [worst] + [i for i in spread if i != worst]
    return out[:count]


def rehearsal_figure(plan: Trajectories, tracks: list[FlownTrack], report: dict[str, Any]) -> bytes:
    """The figure as PNG bytes (matplotlib Agg; nothing shown, nothing written here)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lim = report["limits"]
    fig = plt.figure(figsize=(13, 9), dpi=100)
    gs = fig.add_gridspec(2, 2, height_ratios=[1.1, 1.0])
    ax_track = fig.add_subplot(gs[0, 0])
    ax_top = fig.add_subplot(gs[0, 1])
    ax_dev = fig.add_subplot(gs[1, 0])
    ax_sep = fig.add_subplot(gs[1, 1])
    colors = plt.get_cmap("tab10").colors

    for c, i in enumerate(_picked(tracks, report)):
        tr = tracks[i]
        p = plan.positions[tr.drone_id - 1]
        col = colors[c % len(colors)]
        for ax, (a, b) in ((ax_track, (0, 2)), (ax_top, (0, 1))):
            ax.plot(p[:, a], p[:, b], "-", color=col, lw=1.2, alpha=0.6)
            if len(tr.t_s):
                ax.plot(
                    tr.positions[:, a],
                    tr.positions[:, b],
                    ".",
                    color=col,
                    ms=2.5,
                    label=f"drone {tr.drone_id}" if ax is ax_track else None,
                )
    ax_track.set_title("planned (lines) vs flown (dots): east–up")
    ax_track.set_xlabel("east (m)")
    ax_track.set_ylabel("up (m)")
    ax_track.legend(loc="best", fontsize=8)
    ax_top.set_title("east–north")
    ax_top.set_xlabel("east (m)")
    ax_top.set_ylabel("north (m)")
    for ax in (ax_track, ax_top):
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)

    # deviation over time, every drone
    t_end = float(plan.t[-1])
    for tr in tracks:
        if len(tr.t_s):
            ax_dev.plot(tr.t_s, deviation(plan, tr), "-", color="0.3", lw=0.5, alpha=0.35)
    ax_dev.axhline(lim["max_deviation_m"], color="crimson", ls="--", lw=1, label="limit")
    for seg in plan.segments:
        if seg.kind == "hold":
            ax_dev.axvspan(seg.t_start_s, seg.t_end_s, color="tab:blue", alpha=0.07)
            ax_sep.axvspan(seg.t_start_s, seg.t_end_s, color="tab:blue", alpha=0.07)
    ax_dev.set_xlim(min(0.0, float(plan.t[0])), t_end + 5)
    ax_dev.set_title(
        f"deviation from the plan, all {len(tracks)} drones "
        f"(max {_fmt(report['max_deviation_m'])} m; holds shaded)"
    )
    ax_dev.set_xlabel("show time (s)")
    ax_dev.set_ylabel("m")
    ax_dev.legend(loc="upper right", fontsize=8)
    ax_dev.grid(alpha=0.3)

    step = float(report["clock"]["telemetry_interval_s"])
    grid, flown = flown_on_grid(plan, tracks, step, max(2.0, 6 * step))
    dist, _, _ = nearest_series(flown)
    ax_sep.plot(grid, dist, "-", color="tab:green", lw=1, label="flown")
    ax_sep.axhline(lim["min_separation_m"], color="crimson", ls="--", lw=1, label="limit")
    for k in report["faults"]["killed"]:
        ax_sep.axvline(k["at_s"], color="k", ls=":", lw=1)
    ax_sep.set_title(
        f"closest pair in the air (min {_fmt(report['min_separation_m'])} m)"
        + (
            f"; {len(report['faults']['killed'])} drone(s) silenced (dotted)"
            if report["faults"]["killed"]
            else ""
        )
    )
    ax_sep.set_xlabel("show time (s)")
    ax_sep.set_ylabel("m")
    ax_sep.legend(loc="upper right", fontsize=8)
    ax_sep.grid(alpha=0.3)

    fig.suptitle(
        f"{report['show']} rehearsal: {report['verdict'].upper()} "
        f"({report['plan']['drones']} drones at {report['clock']['speed']:.3g}x, "
        f"loss {report['faults']['loss']:g})"
    )
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()


def _fmt(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.2f}"
