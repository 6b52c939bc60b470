"""The report's figures, as PNG bytes (matplotlib, Agg; no pyplot state, no files).

Each ``*_figure`` function takes plain data and returns PNG bytes; ``all_figures`` lists them
with the titles and captions the memo shows. Axes are in metres in the show frame (east,
north, up) or in the audience's frame (across, depth, up) where the audience's view matters.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import matplotlib

matplotlib.use("Agg")  # no display: the report is written on servers and in CI

import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from ..model import EDGE_OPERATORS, Choreography, DisplayFormation, Trajectories  # noqa: E402
from .audience import audience_axes, audience_camera  # noqa: E402
from .plotting import (  # noqa: E402
    GROUND,
    LIMIT,
    equal_3d,
    png_bytes,
    rgb_unit,
    segment_keyframes,
    stride,
    style_3d,
    style_sky,
    visible,
)
from .summary import wind_series  # noqa: E402

MAX_TRAILS = 300  # drones drawn per trail figure (evenly over the launch slots)
MAX_TRAIL_POINTS = 60  # keyframes per trail
MAX_TIMELINE_KEYFRAMES = 600  # keyframes the separation-over-time curve samples


@dataclass(frozen=True)
class FigureFile:
    """One figure of the report: its file name, the memo's title and caption, the PNG."""

    name: str  # file name, e.g. "operators_dragon.png"
    title: str
    caption: str
    png: bytes


# ---------------------------------------------------------------- the figures


def _block_max(img: np.ndarray, max_px: int = 400) -> np.ndarray:
    """Shrink an image by whole blocks, keeping each block's maximum (one-pixel edges survive)."""
    f = int(math.ceil(max(img.shape[:2]) / max_px))
    if f <= 1:
        return img
    h, w = (img.shape[0] // f) * f, (img.shape[1] // f) * f
    blocks = img[:h, :w].reshape(h // f, f, w // f, f, *img.shape[2:])
    return blocks.max(axis=(1, 3))


def operators_figure(d: DisplayFormation) -> bytes:
    """The source image and its five edge maps with their pixel counts (paper Figs 2, 5, 8)."""
    fig = Figure(figsize=(12, 7.2), facecolor="white")
    axes = fig.subplots(2, 3)
    ax0 = axes[0, 0]
    f = int(math.ceil(max(d.image_rgb.shape[:2]) / 400))
    ax0.imshow(d.image_rgb[::f, ::f])
    ax0.set_title("source image", fontsize=11)
    for ax, op in zip(axes.flat[1:], EDGE_OPERATORS, strict=True):
        edges = d.edge_maps.get(op)
        if edges is not None:
            small = _block_max(np.asarray(edges, dtype=np.uint8))
            ax.imshow(small, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        chosen = op == d.operator
        label = f"{op.capitalize()}{'  (chosen)' if chosen else ''}"
        ax.set_title(
            f"{label}\n{int(d.edge_pixel_counts.get(op, 0)):,} edge pixels",
            fontsize=11,
            color="#1f6f3f" if chosen else "black",
            fontweight="bold" if chosen else "normal",
        )
        if chosen:
            for spine in ax.spines.values():
                spine.set_edgecolor("#2ca02c")
                spine.set_linewidth(4)
    for ax in axes.flat:
        ax.set_xticks([])
        ax.set_yticks([])
    rule = textwrap.fill(f"chosen: {d.operator} ({d.operator_rule})", 130)
    fig.suptitle(f"Display '{d.formation.name}': the five edge operators\n{rule}", fontsize=12)
    fig.tight_layout()
    return png_bytes(fig)


def launch_figure(launch_positions: np.ndarray, summary: Mapping[str, Any]) -> bytes:
    """The launch grid seen from above, with its size and area."""
    pts = np.asarray(launch_positions, dtype=float)
    fig = Figure(figsize=(7, 6.4), facecolor="white")
    ax = fig.subplots()
    ax.scatter(pts[:, 0], pts[:, 1], s=8, c="#1f77b4", label="launch slot (drone on the ground)")
    lo, hi = pts[:, :2].min(axis=0), pts[:, :2].max(axis=0)
    ax.plot(
        [lo[0], hi[0], hi[0], lo[0], lo[0]],
        [lo[1], lo[1], hi[1], hi[1], lo[1]],
        color="#ff7f0e",
        lw=1.5,
        label=f"launch area {summary['launch_area_m2']:g} m²",
    )
    ax.plot([0], [0], marker="+", color="black", ms=14, mew=2, ls="", label="show origin")
    la = summary["launch"]
    ax.set_title(
        f"Launch grid: {la['rows']} × {la['cols']} slots, {la['spacing_m']:g} m apart, "
        f"{summary['drone_count']} drones"
    )
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3, fontsize=9)
    fig.tight_layout()
    return png_bytes(fig)


def formation_3d_figure(d: DisplayFormation, launch_positions: np.ndarray) -> bytes:
    """The launch grid on the ground and the display's formation in the sky (paper Figs 4, 7, 10)."""
    f = d.formation
    pos = np.asarray(f.positions, dtype=float)
    lit = np.asarray(f.lit, dtype=bool)
    grid = np.asarray(launch_positions, dtype=float)
    fig = Figure(figsize=(9, 7.5), facecolor="white")
    ax = fig.add_subplot(projection="3d")
    ax.scatter(*grid.T, s=3, c=GROUND, depthshade=False, label=f"launch grid ({len(grid)} slots)")
    if lit.any():
        ax.scatter(
            *pos[lit].T,
            s=7,
            c=visible(rgb_unit(f.colors)[lit]),
            depthshade=False,
            label=f"lit drones ({int(lit.sum())})",
        )
    if (~lit).any():
        ax.scatter(
            *pos[~lit].T,
            s=7,
            facecolors="none",
            edgecolors=GROUND,
            linewidths=0.6,
            depthshade=False,
            label=f"spare drones, lights off ({int((~lit).sum())})",
        )
    style_3d(ax)
    equal_3d(ax, np.vstack([pos, grid]))
    ax.view_init(elev=18, azim=-60)
    ax.legend(loc="upper left", fontsize=9)
    where = (
        f"altitude {d.altitude_m:.1f} m"
        if d.altitude_m is not None
        else f"audience at {d.distance_m:.1f} m"
    )
    ax.set_title(
        f"Display '{f.name}' in the show frame: {d.plane} plane, {where}, {d.extent_m:.1f} m across"
    )
    fig.tight_layout()
    return png_bytes(fig)


def views_figure(d: DisplayFormation, heading_deg: float) -> bytes:
    """Top, front (the audience's view) and side views of one display (paper Figs 15–20)."""
    f = d.formation
    pos = np.asarray(f.positions, dtype=float)
    lit = np.asarray(f.lit, dtype=bool)
    rgb = visible(rgb_unit(f.colors))
    across, forward = audience_axes(heading_deg)
    u = pos[:, :2] @ across
    w = pos[:, :2] @ forward
    views = [
        ("from above", pos[:, 0], pos[:, 1], "east (m)", "north (m)"),
        ("from the audience (front)", u, pos[:, 2], "across, audience's right (m)", "up (m)"),
        ("from the side", w, pos[:, 2], "depth, away from the audience (m)", "up (m)"),
    ]
    fig = Figure(figsize=(15, 5.2), facecolor="white")
    axes = fig.subplots(1, 3)
    for ax, (title, x, y, xl, yl) in zip(axes, views, strict=True):
        style_sky(ax)
        if lit.any():
            ax.scatter(x[lit], y[lit], s=6, c=rgb[lit], linewidths=0, label="lit drone")
        if (~lit).any():
            ax.scatter(
                x[~lit],
                y[~lit],
                s=8,
                facecolors="none",
                edgecolors=GROUND,
                linewidths=0.6,
                label="spare drone, lights off",
            )
        ax.set_title(title)
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_aspect("equal", adjustable="datalim")
    axes[0].legend(loc="best", fontsize=8, facecolor="white", framealpha=0.9)
    flat = (
        "\n(a vertical plane: a line from above and from the side)"
        if d.plane == "vertical"
        else "\n(a horizontal plane: a line from the audience and from the side)"
    )
    fig.suptitle(
        f"Display '{f.name}' as planned: {d.point_count} lit drones, "
        f"spacing {d.spacing_m:.2f} m, closest pair {d.min_pairwise_distance_m:.2f} m" + flat
    )
    fig.tight_layout()
    return png_bytes(fig)


def trails_figure(traj: Trajectories, name: str, t0: float, t1: float, heading_deg: float) -> bytes:
    """Drone trails through one transition, in 3-D and as the audience sees them (Figs 12–14)."""
    k0, k1 = segment_keyframes(traj.t, t0, t1)
    n = traj.positions.shape[0]
    drones = stride(n, MAX_TRAILS)
    ks = k0 + stride(k1 - k0 + 1, MAX_TRAIL_POINTS)
    paths = traj.positions[np.ix_(drones, ks)]  # (n', k', 3)
    end_rgb = rgb_unit(traj.colors[drones, k1])
    lit_end = end_rgb.sum(axis=1) > 0
    line_rgb = np.where(lit_end[:, None], visible(end_rgb), np.array([0.55, 0.57, 0.6]))
    fig = Figure(figsize=(15, 6.5), facecolor="white")
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.add_collection3d(Line3DCollection(paths, colors=line_rgb, linewidths=0.6, alpha=0.8))
    ax.scatter(*paths[:, 0].T, s=4, c="white", depthshade=False)
    ax.scatter(*paths[:, -1].T, s=6, c=line_rgb, depthshade=False)
    style_3d(ax)
    equal_3d(ax, paths.reshape(-1, 3))
    ax.view_init(elev=18, azim=-60)
    lit_c = line_rgb[lit_end][0] if lit_end.any() else np.array([0.55, 0.57, 0.6])
    handles = [Line2D([], [], marker="o", ls="", mfc="white", mec="#444", ms=5, label="start")]
    if lit_end.any():
        handles.append(
            Line2D([], [], marker="o", ls="-", color=lit_c, ms=4, label="path, end in its light")
        )
    if (~lit_end).any():
        handles.append(
            Line2D([], [], marker="o", ls="-", color=(0.55, 0.57, 0.6), ms=4, label="lights off")
        )
    ax.legend(handles=handles, loc="upper left", fontsize=9)
    ax.set_title("in the show frame")
    across, _ = audience_axes(heading_deg)
    ax2 = fig.add_subplot(1, 2, 2)
    style_sky(ax2)
    u = paths[..., :2] @ across
    segs = np.stack([u, paths[..., 2]], axis=-1)
    ax2.add_collection(LineCollection(segs, colors=line_rgb, linewidths=0.6, alpha=0.8))
    ax2.scatter(segs[:, 0, 0], segs[:, 0, 1], s=4, c="white")
    ax2.scatter(segs[:, -1, 0], segs[:, -1, 1], s=6, c=line_rgb)
    ax2.autoscale()
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.set_xlabel("across, audience's right (m)")
    ax2.set_ylabel("up (m)")
    ax2.set_title("as the audience sees it")
    ax2.legend(handles=handles, loc="upper right", fontsize=9, facecolor="white", framealpha=0.9)
    shown = f"{len(drones)} of {n} drones" if len(drones) < n else f"all {n} drones"
    fig.suptitle(
        f"Transition '{name}': t = {t0:.0f} s to {t1:.0f} s ({shown}; colour = light at arrival, "
        "grey = lights off)"
    )
    fig.tight_layout()
    return png_bytes(fig)


def _speeds(traj: Trajectories, chunk: int = 2000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per keyframe interval, the largest horizontal and vertical speed and the acceleration."""
    t = traj.t
    dt = np.maximum(np.diff(t), 1e-9)
    vh = np.zeros(len(dt))
    vv = np.zeros(len(dt))
    acc = np.zeros(max(len(dt) - 1, 0))
    mid = 0.5 * (dt[1:] + dt[:-1])
    for i in range(0, traj.positions.shape[0], chunk):
        v = np.diff(traj.positions[i : i + chunk], axis=1) / dt[None, :, None]
        vh = np.maximum(vh, np.hypot(v[..., 0], v[..., 1]).max(axis=0))
        vv = np.maximum(vv, np.abs(v[..., 2]).max(axis=0))
        if len(acc):
            a = np.linalg.norm(np.diff(v, axis=1), axis=2) / mid[None, :]
            acc = np.maximum(acc, a.max(axis=0))
    return vh, vv, acc


def nearest_neighbour_over_time(
    traj: Trajectories, cap: int = MAX_TIMELINE_KEYFRAMES
) -> tuple[np.ndarray, np.ndarray]:
    """(times, the closest pair's distance at each) over at most ``cap`` keyframes."""
    ks = stride(len(traj.t), cap)
    d = np.empty(len(ks))
    for j, k in enumerate(ks):
        p = traj.positions[:, k]
        if len(p) < 2:
            d[j] = np.nan
            continue
        dist, _ = cKDTree(p).query(p, k=2)
        d[j] = dist[:, 1].min()
    return traj.t[ks], d


def safety_figure(traj: Trajectories, summary: Mapping[str, Any]) -> bytes:
    """Speed, acceleration and separation over the show's time, against the limits."""
    lim = summary["limits"]
    vh, vv, acc = _speeds(traj)
    tm = 0.5 * (traj.t[1:] + traj.t[:-1])
    tn, dn = nearest_neighbour_over_time(traj)
    fig = Figure(figsize=(12, 9), facecolor="white")
    axes = fig.subplots(3, 1, sharex=True)
    for ax in axes:
        for g in summary["segments"]:
            if g["kind"] != "hold":
                continue
            ax.axvspan(g["t_start_s"], g["t_end_s"], color="#e8eef7", zorder=0)
            if ax is axes[0]:
                ax.text(
                    0.5 * (g["t_start_s"] + g["t_end_s"]),
                    1.0,
                    g["name"],
                    transform=ax.get_xaxis_transform(),
                    ha="center",
                    va="bottom",
                    fontsize=8,
                    color="#555",
                )
        ax.grid(True, alpha=0.3)
    ax = axes[0]
    ax.step(tm, vh, where="mid", color="#1f77b4", lw=1, label="fastest drone, horizontal")
    ax.step(tm, vv, where="mid", color="#ff7f0e", lw=1, label="fastest drone, vertical")
    ax.axhline(lim["max_speed_h_ms"], color="#1f77b4", ls="--", lw=1, label="horizontal limit")
    ax.axhline(lim["max_speed_v_ms"], color="#ff7f0e", ls="--", lw=1, label="vertical limit")
    ax.set_ylim(0, 1.3 * max(lim["max_speed_h_ms"], lim["max_speed_v_ms"]))
    ax.set_ylabel("speed (m/s)")
    ax.legend(loc="upper right", fontsize=8, ncol=2)
    ax = axes[1]
    if len(acc):
        ax.plot(traj.t[1:-1], acc, color="#9467bd", lw=1, label="largest acceleration")
    ax.axhline(lim["max_accel_ms2"], color=LIMIT, ls="--", lw=1, label="limit")
    ax.set_ylim(0, 1.3 * max(lim["max_accel_ms2"], float(acc.max()) if len(acc) else 0.0))
    ax.set_ylabel("acceleration (m/s²)")
    ax.legend(loc="upper right", fontsize=8)
    ax = axes[2]
    ax.plot(tn, dn, color="#2ca02c", lw=1, label="closest pair at each keyframe")
    ax.axhline(lim["min_separation_m"], color=LIMIT, ls="--", lw=1, label="separation limit")
    at = summary["min_separation_at"]
    ax.plot(
        [at["t_s"]],
        [summary["min_separation_m"]],
        marker="v",
        color=LIMIT,
        ls="",
        label=f"validator's minimum in continuous time: {summary['min_separation_m']:.2f} m",
    )
    fat = summary["flown"]["min_separation_at"]
    if summary["flown"]["min_separation_m"] is not None:
        ax.plot(
            [fat["t_s"]],
            [summary["flown"]["min_separation_m"]],
            marker="^",
            color="#ff7f0e",
            ls="",
            label=f"the same, as the missions fly it: {summary['flown']['min_separation_m']:.2f} m",
        )
    ax.set_ylabel("separation (m)")
    ax.set_xlabel("time after liftoff (s); shaded: displays held")
    ax.set_ylim(0, max(np.nanmax(dn) if len(dn) else 1.0, lim["min_separation_m"]) * 1.1)
    ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(
        f"Safety over time, as planned (keyframes every {summary['choreography']['sample_s']:g} s)"
    )
    fig.tight_layout()
    return png_bytes(fig)


def wind_figure(summary: Mapping[str, Any]) -> bytes | None:
    """Distributions over the wind replays: closest approach, deviation, arrival error."""
    series = wind_series(summary["wind"])
    wf = summary["wind_figures"]
    if not series:
        return None
    panels = [
        ("min_separation_m", "closest approach in the replay (m)", "separation in wind", "#2ca02c"),
        ("max_deviation_m", "largest deviation from the plan (m)", "drift off the plan", "#9467bd"),
        ("arrival_error_m", "largest arrival error in the replay (m)", "arrival error", "#1f77b4"),
    ]
    panels = [p for p in panels if p[0] in series]
    fig = Figure(figsize=(5.2 * len(panels), 4.6), facecolor="white")
    axes = np.atleast_1d(fig.subplots(1, len(panels)))
    for ax, (key, xlabel, title, colour) in zip(axes, panels, strict=True):
        vals = series[key]
        ax.hist(vals, bins=min(30, max(5, len(vals) // 2)), color=colour, edgecolor="white")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        if key == "min_separation_m":
            ax.axvline(
                summary["limits"]["min_separation_m"],
                color=LIMIT,
                ls="--",
                label="separation limit",
            )
            ax.axvline(summary["min_separation_m"], color="black", ls=":", label="without wind")
            ax.legend(fontsize=8)
        else:  # from zero: how large the drift is, not only how it spreads
            ax.set_xlim(0, 1.15 * max(vals))
        ax.set_xlabel(xlabel)
        ax.set_ylabel("wind replays")
        ax.set_title(title)
    fig.suptitle(
        f"Wind sensitivity: {wf['runs']} replays, random wind up to {wf['max_force_ms2']:g} m/s², "
        f"gusts of {wf['gust_s']:g} s, seed {wf['seed']}"
    )
    fig.tight_layout()
    return png_bytes(fig)


def airspace_figure(
    choreo: Choreography, displays: Sequence[DisplayFormation], summary: Mapping[str, Any]
) -> bytes:
    """The air space: the show's footprint, the box asked for, the geofence and the ceiling."""
    air = summary["airspace"]
    pos = choreo.trajectories.positions
    drones = stride(pos.shape[0], 400)
    ks = stride(pos.shape[1], 200)
    sample = pos[np.ix_(drones, ks)].reshape(-1, 3)
    fig = Figure(figsize=(14, 6), facecolor="white")
    axes = fig.subplots(1, 2)
    req = air["requested_m"]
    occ = air["occupied_m"]
    poly = np.asarray(air["geofence"]["polygon_en_m"] + air["geofence"]["polygon_en_m"][:1])
    for ax, (i, j, xl, yl) in zip(
        axes, ((0, 1, "east (m)", "north (m)"), (0, 2, "east (m)", "up (m)")), strict=True
    ):
        keys = ("east_m", "north_m", "up_m")
        ax.scatter(sample[:, i], sample[:, j], s=1, c="#9fb3c8", alpha=0.4, label="drone positions")
        for box, color, label in (
            (occ, "#1f77b4", "space the show occupies"),
            (req, "#ff7f0e", f"air space asked for (+{air['margin_m']:g} m)"),
        ):
            (x0, x1), (y0, y1) = box[keys[i]], box[keys[j]]
            ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color=color, lw=1.5, label=label)
        if j == 1:
            ax.plot(poly[:, 0], poly[:, 1], color=LIMIT, lw=1.5, ls="--", label="geofence")
            lp = np.asarray(choreo.launch_positions)
            ax.scatter(lp[:, 0], lp[:, 1], s=2, c="#333", label="launch grid")
            cam = audience_camera(displays, summary["site"]["heading_deg"])
            ax.plot(*cam.position[:2], marker="*", ms=14, color="#9467bd", ls="", label="audience")
            ax.annotate(
                "",
                xy=cam.position[:2]
                + 0.35
                * cam.distance_m
                * cam.forward[:2]
                / max(np.linalg.norm(cam.forward[:2]), 1e-9),
                xytext=cam.position[:2],
                arrowprops={"arrowstyle": "->", "color": "#9467bd", "lw": 1.5},
            )
        else:
            ax.axhline(
                summary["limits"]["max_altitude_m"], color=LIMIT, ls="--", lw=1.5, label="ceiling"
            )
            ax.axhline(0, color="#333", lw=1)
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8, framealpha=0.9)
    axes[0].set_title("from above")
    axes[1].set_title("from the south, looking north")
    sz = air["size_m"]
    fig.suptitle(
        f"Air space: {sz['east_m']:g} m east–west × {sz['north_m']:g} m north–south, "
        f"up to {req['up_m'][1]:g} m above ground; geofence margin {air['geofence_margin_m']:g} m"
    )
    fig.tight_layout()
    return png_bytes(fig)


# ---------------------------------------------------------------- all of them


def _slug(name: str) -> str:
    name = name.replace("->", "_to_").replace(" ", "_")
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in name)


def all_figures(
    show: Any,
    displays: Sequence[DisplayFormation],
    choreo: Choreography,
    summary: Mapping[str, Any],
) -> list[FigureFile]:
    """Every figure of the report, in the memo's order."""
    heading = show.site.heading_deg
    out: list[FigureFile] = []
    for d in displays:
        out.append(
            FigureFile(
                f"operators_{_slug(d.formation.name)}.png",
                f"Edge operators: {d.formation.name}",
                "The source image and the edge map of each operator, with its edge-pixel count; "
                "the chosen operator is framed in green.",
                operators_figure(d),
            )
        )
    out.append(
        FigureFile(
            "launch_grid.png",
            "Launch grid",
            "Every drone's launch slot seen from above, with the launch area.",
            launch_figure(choreo.launch_positions, summary),
        )
    )
    for d in displays:
        out.append(
            FigureFile(
                f"formation_{_slug(d.formation.name)}.png",
                f"Formation in the sky: {d.formation.name}",
                "The launch grid on the ground and the display's formation, in metres in the "
                "show frame (east, north, up); spare drones are parked with their lights off.",
                formation_3d_figure(d, choreo.launch_positions),
            )
        )
    traj = choreo.trajectories
    for tr in choreo.transitions:
        out.append(
            FigureFile(
                f"trails_{_slug(tr.name)}.png",
                f"Trails: {tr.name}",
                "Each drone's path through the transition, in three dimensions and as the "
                "audience sees it; white dots are where drones start.",
                trails_figure(traj, tr.name, tr.t_start_s, tr.t_start_s + tr.duration_s, heading),
            )
        )
    for d in displays:
        out.append(
            FigureFile(
                f"views_{_slug(d.formation.name)}.png",
                f"Top, front and side views: {d.formation.name}",
                "The display from above, from the audience and from the side, in metres.",
                views_figure(d, heading),
            )
        )
    out.append(
        FigureFile(
            "safety_over_time.png",
            "Speed, acceleration and separation over time",
            "The fastest drone, the hardest acceleration and the closest pair at every moment "
            "of the show, against the limits (dashed).",
            safety_figure(traj, summary),
        )
    )
    out.append(
        FigureFile(
            "airspace.png",
            "Air space",
            "Where the show flies, the air space to ask for (with its margin), the geofence "
            "and the ceiling.",
            airspace_figure(choreo, displays, summary),
        )
    )
    wind_png = wind_figure(summary)
    if wind_png is not None:
        out.append(
            FigureFile(
                "wind_sensitivity.png",
                "Wind sensitivity",
                "How close drones came and how far they missed their marks over the wind replays.",
                wind_png,
            )
        )
    return out
