"""What every figure of the report shares: the palette, PNG bytes, axes styled for the night
sky and in equal metres, and the drones and keyframes a figure samples (matplotlib, no pyplot).
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

SKY = "#0b1226"  # the night sky behind lit drones
GROUND = "#8a8f98"  # launch slots and spare drones
LIMIT = "#d62728"  # every limit line
DPI = 100


def png_bytes(fig: Figure) -> bytes:
    """The figure as PNG bytes, at DPI, on its own face colour."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, facecolor=fig.get_facecolor())
    return buf.getvalue()


def rgb_unit(colors: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 colours as (N, 3) floats in 0..1, as matplotlib takes them."""
    return np.asarray(colors, dtype=float).reshape(-1, 3) / 255.0


def visible(rgb: np.ndarray) -> np.ndarray:
    """Colours lifted so that a dark light still shows on the night sky."""
    return np.clip(0.25 + 0.75 * rgb, 0.0, 1.0)


def style_sky(ax: Any) -> None:
    """A 2-D axes on the night sky, with a faint grid."""
    ax.set_facecolor(SKY)
    ax.grid(True, color="#2b3550", lw=0.5)


def equal_3d(ax: Any, pts: np.ndarray) -> None:
    """Equal metres on every axis; a flat axis (a vertical display's depth) keeps a tenth of
    the largest span, so it neither vanishes nor crowds its ticks."""
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = hi - lo
    span = np.maximum(span, max(0.1 * span.max(), 1.0))
    mid = 0.5 * (lo + hi)
    ax.set_xlim(mid[0] - span[0] / 2, mid[0] + span[0] / 2)
    ax.set_ylim(mid[1] - span[1] / 2, mid[1] + span[1] / 2)
    ax.set_zlim(mid[2] - span[2] / 2, mid[2] + span[2] / 2)
    ax.set_box_aspect(tuple(span))
    for axis, sp in zip((ax.xaxis, ax.yaxis, ax.zaxis), span, strict=True):
        if sp < 0.2 * span.max():  # a thin axis: two or three ticks are all it has room for
            axis.set_major_locator(MaxNLocator(2))


def style_3d(ax: Any) -> None:
    """A 3-D axes in the show frame: labelled in metres, panes of the night sky."""
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_zlabel("up (m)")
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(5))
        axis.set_pane_color((0.043, 0.071, 0.149, 1.0))
        axis._axinfo["grid"]["color"] = (0.25, 0.3, 0.42, 1.0)


def segment_keyframes(t: np.ndarray, t0: float, t1: float) -> tuple[int, int]:
    """The first and last keyframe indices of ``t`` within [t0, t1] s (clipped, ordered)."""
    k0 = int(np.searchsorted(t, t0 - 1e-9, side="left"))
    k1 = int(np.searchsorted(t, t1 + 1e-9, side="right")) - 1
    k0 = min(max(k0, 0), len(t) - 1)
    return k0, max(k0, min(k1, len(t) - 1))


def stride(n: int, cap: int) -> np.ndarray:
    """At most ``cap`` indices spread evenly over ``range(n)`` (all of them when n <= cap)."""
    if n <= cap:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, cap).round().astype(int))
