"""The show from the audience's seat: drones as dots in their colours on a dark sky.

The camera stands on the ground at the display's audience distance, in front of the show,
looking along ``site.heading_deg`` and pitched up to the middle of the displays. The whole
show (liftoff to landing) is played in ``report.animation_seconds`` at
``report.animation_fps``, written as a GIF (Pillow) and, when ffmpeg is installed, an MP4.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.animation import FFMpegWriter, PillowWriter  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from ..model import DisplayFormation, Trajectories  # noqa: E402
from .figures import SKY, audience_axes  # noqa: E402

EYE_HEIGHT_M = 1.7
MAX_FRAMES = 600  # a cap whatever the settings ask, so the report stays quick
FRAME_PX = (640, 360)
UNLIT_RGB = (0.22, 0.24, 0.3)  # a drone with its lights off: barely there, as in the sky
GROUND_RGB = "#10140f"


@dataclass(frozen=True)
class Camera:
    """A pinhole camera in the show frame (metres)."""

    position: np.ndarray  # (3,)
    forward: np.ndarray  # (3,) unit, the optical axis
    right: np.ndarray  # (3,) unit
    up: np.ndarray  # (3,) unit
    distance_m: float  # horizontal distance to the middle of the displays
    pitch_deg: float

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M, 3) points -> ((M, 2) image-plane coordinates, (M,) in front of the camera)."""
        q = points - self.position
        depth = q @ self.forward
        front = depth > 0.5
        safe = np.where(front, depth, 1.0)
        xy = np.stack([(q @ self.right) / safe, (q @ self.up) / safe], axis=-1)
        return xy, front


def audience_camera(displays: Sequence[DisplayFormation], heading_deg: float) -> Camera:
    """Where the audience stands: the display's distance in front of the show, facing it."""
    lit = [np.asarray(d.formation.positions)[np.asarray(d.formation.lit, bool)] for d in displays]
    pts = np.concatenate([p for p in lit if len(p)] or [np.zeros((1, 3))])
    centre = pts.mean(axis=0)
    distances = [d.distance_m for d in displays if d.distance_m is not None]
    if distances:
        dist = float(max(distances))
    else:  # horizontal displays only: stand as far off as they are high
        dist = float(max([d.altitude_m or 0.0 for d in displays] + [50.0]))
    across, fwd = audience_axes(heading_deg)
    position = np.array([centre[0] - fwd[0] * dist, centre[1] - fwd[1] * dist, EYE_HEIGHT_M])
    # depth of the show along the heading, so the camera is in front of all of it
    depth = (pts[:, :2] - position[:2]) @ fwd
    if depth.min() < 0.25 * dist:
        position[:2] -= fwd * (0.25 * dist - depth.min())
        dist = float((centre[:2] - position[:2]) @ fwd)
    pitch = math.atan2(centre[2] - EYE_HEIGHT_M, dist)
    f = np.array([fwd[0] * math.cos(pitch), fwd[1] * math.cos(pitch), math.sin(pitch)])
    r = np.array([across[0], across[1], 0.0])
    u = np.cross(r, f)
    return Camera(position, f, r, u, dist, math.degrees(pitch))


def frame_times(duration_s: float, fps: int, seconds: float) -> np.ndarray:
    """Show times of the animation's frames: the whole show in ``seconds`` at ``fps``."""
    n = int(min(MAX_FRAMES, max(2, round(fps * seconds))))
    return np.linspace(0.0, max(duration_s, 0.0), n)


def positions_at(traj: Trajectories, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F, N, 3) positions (linear between keyframes) and (F, N, 3) uint8 colours at ``times``."""
    t = traj.t
    k = np.clip(np.searchsorted(t, times, side="right") - 1, 0, len(t) - 1)
    k1 = np.minimum(k + 1, len(t) - 1)
    span = np.where(k1 > k, t[k1] - t[k], 1.0)
    a = np.clip((times - t[k]) / span, 0.0, 1.0)[:, None, None]
    p0 = np.moveaxis(traj.positions[:, k], 1, 0)
    p1 = np.moveaxis(traj.positions[:, k1], 1, 0)
    colors = np.moveaxis(traj.colors[:, k], 1, 0)
    return p0 * (1 - a) + p1 * a, colors


def _segment_name(segments: Sequence[Any], t: float) -> str:
    for g in segments:
        if g.t_start_s - 1e-9 <= t <= g.t_end_s + 1e-9:
            return f"{g.kind}: {g.name}" if g.kind != g.name else g.name
    return ""


def write_animation(
    folder: Path,
    traj: Trajectories,
    displays: Sequence[DisplayFormation],
    heading_deg: float,
    fps: int,
    seconds: float,
) -> list[str]:
    """Write show.gif (and show.mp4 where ffmpeg is installed) into ``folder``; return names."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cam = audience_camera(displays, heading_deg)
    duration = float(traj.t[-1]) if len(traj.t) else 0.0
    times = frame_times(duration, fps, seconds)
    # playback rate: the frames span `seconds` even when MAX_FRAMES thinned them
    play_fps = max(1, round(len(times) / seconds)) if seconds > 0 else fps
    pos, colors = positions_at(traj, times)

    # the view: every lit display point and the horizon, with a margin, at 16:9
    lit_pts = np.concatenate(
        [np.asarray(d.formation.positions)[np.asarray(d.formation.lit, bool)] for d in displays]
    )
    xy, front = cam.project(lit_pts)
    xy = xy[front] if front.any() else np.zeros((1, 2))
    horizon_y = -math.tan(math.radians(cam.pitch_deg))
    x0, x1 = xy[:, 0].min(), xy[:, 0].max()
    y0, y1 = min(xy[:, 1].min(), horizon_y), xy[:, 1].max()
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    half_w = max(0.5 * (x1 - x0), 0.5 * (y1 - y0) * 16 / 9) * 1.12
    half_h = half_w * 9 / 16

    w_px, h_px = FRAME_PX
    dpi = 80
    fig = Figure(figsize=(w_px / dpi, h_px / dpi), dpi=dpi, facecolor=SKY)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_facecolor(SKY)
    ax.set_xlim(cx - half_w, cx + half_w)
    ax.set_ylim(cy - half_h, cy + half_h)
    ax.axis("off")
    ax.axhspan(cy - 2 * half_h, horizon_y, color=GROUND_RGB, zorder=0)
    dots = ax.scatter([], [], s=5, linewidths=0, zorder=2)
    clock = ax.text(0.015, 0.97, "", transform=ax.transAxes, color="#d0d6e6", fontsize=11, va="top")
    ax.text(
        0.985,
        0.03,
        f"seen from the audience, {cam.distance_m:.0f} m away, facing {heading_deg:.0f}°",
        transform=ax.transAxes,
        color="#8890a6",
        fontsize=8,
        ha="right",
        va="bottom",
    )
    unlit = np.array(UNLIT_RGB)

    def draw(i: int) -> None:
        p2, ok = cam.project(pos[i])
        rgb = colors[i].astype(float) / 255.0
        dark = rgb.sum(axis=1) == 0
        face = np.where(dark[:, None], unlit, np.clip(0.15 + 0.85 * rgb, 0, 1))
        # far drones first, so near ones draw on top
        order = np.argsort(-((pos[i] - cam.position) @ cam.forward))
        order = order[ok[order]]
        dots.set_offsets(p2[order])
        dots.set_facecolors(face[order])
        clock.set_text(f"t = {times[i]:5.0f} s   {_segment_name(traj.segments, times[i])}")

    written = []
    writers: list[tuple[str, Any]] = [("show.gif", PillowWriter(fps=play_fps))]
    if FFMpegWriter.isAvailable():
        writers.append(("show.mp4", FFMpegWriter(fps=play_fps, bitrate=2000)))
    for name, writer in writers:
        fd, tmp = tempfile.mkstemp(prefix=".show.", suffix=Path(name).suffix, dir=folder)
        os.close(fd)
        try:
            with writer.saving(fig, tmp, dpi):
                for i in range(len(times)):
                    draw(i)
                    writer.grab_frame(facecolor=SKY)
            os.replace(tmp, folder / name)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise
        written.append(name)
    return written
