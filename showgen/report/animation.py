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
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont
from scipy.spatial import cKDTree

from ..errors import ShowgenError
from ..model import DisplayFormation, Trajectories
from .audience import audience_camera

MAX_FRAMES = 600  # a cap whatever the settings ask, so the report stays quick
FRAME_PX = (800, 450)
# the fixed part of the palette; drone colours take the other entries
SKY_RGB = (11, 18, 38)  # the night sky
GROUND_RGB = (16, 20, 15)
HORIZON_RGB = (40, 46, 40)
UNLIT_RGB = (56, 61, 77)  # a drone with its lights off: barely there, as in the sky
TEXT_RGB = (208, 214, 230)
NOTE_RGB = (136, 144, 166)
FIXED = (SKY_RGB, GROUND_RGB, HORIZON_RGB, UNLIT_RGB, TEXT_RGB, NOTE_RGB)
SKY_I, GROUND_I, HORIZON_I, UNLIT_I, TEXT_I, NOTE_I = range(len(FIXED))
# a dot: every pixel within 2 px of the drone
_DOT = np.array([(dx, dy) for dx in range(-2, 3) for dy in range(-2, 3) if dx * dx + dy * dy <= 4])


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
            return g.name if g.name.startswith(g.kind) else f"{g.kind}: {g.name}"
    return ""


def light_rgb(colors: np.ndarray) -> np.ndarray:
    """Light colours as drawn: lifted a little so that a dim light still shows."""
    c = np.asarray(colors, dtype=float)
    return np.clip(38.0 + 0.85 * c, 0, 255).round().astype(np.uint8)


class _Palette:
    """A fixed 256-entry palette: the scene's colours, then the drones' lights (median cut)."""

    def __init__(self, lights: np.ndarray) -> None:
        lights = np.unique(np.asarray(lights, np.uint8).reshape(-1, 3), axis=0)
        room = 256 - len(FIXED)
        if len(lights) > room:  # more colours than a GIF holds: Pillow's median cut picks them
            strip = Image.fromarray(lights[None, :, :], "RGB").quantize(
                room, dither=Image.Dither.NONE
            )
            pal = np.array(strip.getpalette()[: 3 * room], np.uint8).reshape(-1, 3)
        else:
            pal = lights
        self.rgb = np.zeros((256, 3), np.uint8)
        self.rgb[: len(FIXED)] = FIXED
        self.rgb[len(FIXED) : len(FIXED) + len(pal)] = pal
        self._tree = cKDTree(pal.astype(float)) if len(pal) else None
        self._keys = np.zeros(0, np.int64)
        self._index = np.zeros(0, np.uint8)

    def index(self, rgb: np.ndarray) -> np.ndarray:
        """(M, 3) uint8 light colours -> (M,) palette indices (nearest entry)."""
        rgb = np.asarray(rgb, np.uint8)
        keys = (rgb[:, 0].astype(np.int64) << 16) | (rgb[:, 1].astype(np.int64) << 8) | rgb[:, 2]
        new = np.setdiff1d(keys, self._keys)
        if len(new) and self._tree is not None:
            cols = np.stack([(new >> 16) & 255, (new >> 8) & 255, new & 255], axis=1)
            _, j = self._tree.query(cols.astype(float))
            keys_all = np.concatenate([self._keys, new])
            idx_all = np.concatenate([self._index, (j + len(FIXED)).astype(np.uint8)])
            order = np.argsort(keys_all)
            self._keys, self._index = keys_all[order], idx_all[order]
        if not len(self._keys):
            return np.full(len(rgb), UNLIT_I, np.uint8)
        return self._index[np.clip(np.searchsorted(self._keys, keys), 0, len(self._keys) - 1)]


class AudienceView:
    """Renders the show's frames as the audience sees them (palette images, numpy raster)."""

    def __init__(
        self,
        traj: Trajectories,
        displays: Sequence[DisplayFormation],
        heading_deg: float,
        times: np.ndarray,
    ) -> None:
        self.traj = traj
        self.times = times
        self.cam = audience_camera(displays, heading_deg)
        self.pos, self.colors = positions_at(traj, times)
        lit = self.colors.reshape(-1, 3)
        lit = lit[lit.any(axis=1)]
        self.palette = _Palette(light_rgb(lit))
        w, h = FRAME_PX
        self.size = (w, h)
        # the view: every lit display point and the horizon, with a margin, at 16:9
        pts = np.concatenate(
            [np.asarray(d.formation.positions)[np.asarray(d.formation.lit, bool)] for d in displays]
        )
        xy, front = self.cam.project(pts)
        xy = xy[front] if front.any() else np.zeros((1, 2))
        horizon = -math.tan(math.radians(self.cam.pitch_deg))
        x0, x1 = xy[:, 0].min(), xy[:, 0].max()
        y0, y1 = min(xy[:, 1].min(), horizon), xy[:, 1].max()
        half_w = max(0.5 * (x1 - x0), 0.5 * (y1 - y0) * w / h) * 1.12
        self.scale = (w / 2) / half_w  # pixels per unit of the image plane
        self.centre = np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1)])
        self.horizon_row = int(round(h / 2 - (horizon - self.centre[1]) * self.scale))
        try:
            self.font = ImageFont.load_default(size=15)
            self.small = ImageFont.load_default(size=11)
        except TypeError:  # Pillow without FreeType sizes
            self.font = self.small = ImageFont.load_default()
        self.background = self._background(heading_deg)

    def _background(self, heading_deg: float) -> np.ndarray:
        w, h = self.size
        bg = np.full((h, w), SKY_I, np.uint8)
        r = min(max(self.horizon_row, 0), h)
        bg[r:] = GROUND_I
        if 0 <= r < h:
            bg[r] = HORIZON_I
        im = Image.fromarray(bg, "P")
        ImageDraw.Draw(im).text(
            (w - 8, h - 6),
            f"seen from the audience, {self.cam.distance_m:.0f} m from the show, "
            f"facing {heading_deg:.0f}° from north",
            fill=NOTE_I,
            font=self.small,
            anchor="rb",
        )
        return np.asarray(im).copy()

    def frame(self, i: int) -> Image.Image:
        """Frame ``i`` as a palette image."""
        w, h = self.size
        p = self.pos[i]
        xy, front = self.cam.project(p)
        depth = (p - self.cam.position) @ self.cam.forward
        px = np.empty_like(xy)
        px[:, 0] = w / 2 + (xy[:, 0] - self.centre[0]) * self.scale
        px[:, 1] = h / 2 - (xy[:, 1] - self.centre[1]) * self.scale
        rgb = self.colors[i]
        lit = rgb.any(axis=1)
        idx = np.full(len(p), UNLIT_I, np.uint8)
        if lit.any():
            idx[lit] = self.palette.index(light_rgb(rgb[lit]))
        order = np.argsort(-depth)  # far first: near drones are drawn over them
        order = order[front[order]]
        cx = px[order, 0].round().astype(np.int64)[:, None] + _DOT[None, :, 0]
        cy = px[order, 1].round().astype(np.int64)[:, None] + _DOT[None, :, 1]
        col = np.broadcast_to(idx[order][:, None], cx.shape)
        keep = (cx >= 0) & (cx < w) & (cy >= 0) & (cy < h)
        img = self.background.copy()
        img[cy[keep], cx[keep]] = col[keep]
        im = Image.fromarray(img, "P")
        im.putpalette(self.palette.rgb.reshape(-1).tolist())
        t = float(self.times[i])
        ImageDraw.Draw(im).text(
            (10, 8),
            f"t = {t:4.0f} s    {_segment_name(self.traj.segments, t)}",
            fill=TEXT_I,
            font=self.font,
        )
        return im


def _atomic(folder: Path, name: str, write: Any) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{Path(name).stem}.", suffix=Path(name).suffix, dir=folder)
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, folder / name)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _write_mp4(ffmpeg: str, path: str, view: AudienceView, fps: int) -> None:
    w, h = view.size
    cmd = [
        ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
        "-s", f"{w}x{h}", "-r", str(fps), "-i", "-",
        "-c:v", "libx264", "-preset", "veryfast", "-pix_fmt", "yuv420p", "-movflags", "+faststart", "-f", "mp4", path,
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdin is not None
    try:
        for i in range(len(view.times)):
            proc.stdin.write(view.frame(i).convert("RGB").tobytes())
        proc.stdin.close()
        err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
        if proc.wait(timeout=120) != 0:
            raise ShowgenError(
                f"ffmpeg could not write the MP4 ({err.strip()}); "
                "set report.animation: false or fix ffmpeg"
            )
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def write_animation(
    folder: Path,
    traj: Trajectories,
    displays: Sequence[DisplayFormation],
    heading_deg: float,
    fps: int,
    seconds: float,
) -> list[str]:
    """Write show.gif (and show.mp4 where ffmpeg is installed) into ``folder``; return names.

    The whole show plays in ``seconds`` at ``fps`` frames a second (at most MAX_FRAMES frames;
    past that the frame rate drops so the length holds).
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    duration = float(traj.t[-1]) if len(traj.t) else 0.0
    times = frame_times(duration, fps, seconds)
    frame_ms = 1000.0 * seconds / len(times)
    view = AudienceView(traj, displays, heading_deg, times)

    def gif(path: str) -> None:
        first = view.frame(0)
        rest = (view.frame(i) for i in range(1, len(times)))
        first.save(
            path, format="GIF", save_all=True, append_images=rest,
            duration=round(frame_ms), loop=0, optimize=False,
        )  # fmt: skip

    _atomic(folder, "show.gif", gif)
    written = ["show.gif"]
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg:
        play_fps = max(1, round(len(times) / seconds))
        _atomic(folder, "show.mp4", lambda path: _write_mp4(ffmpeg, path, view, play_fps))
        written.append("show.mp4")
    return written
