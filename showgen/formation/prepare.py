"""One display read and traced before the fleet size is known: picture, edge maps, the
operator, contours in metres and the capacity at the formation spacing."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..errors import ShowgenError
from ..model import EDGE_OPERATORS
from .edges import choose_operator, edge_contours_px, edge_maps
from .images import read_image_rgb
from .sampling import walk_sample


@dataclass(frozen=True)
class Prepared:
    """One display after reading and edge detection, before N is known."""

    index: int
    image_rgb: np.ndarray
    maps: dict[str, np.ndarray]
    counts: dict[str, int]
    operator: str
    rule: str
    paths_m: list[np.ndarray]
    edge_xy_m: np.ndarray  # (M, 2) every edge pixel centre, image metres (x right, y down)
    scale_m: float  # metres per pixel
    capacity: int
    full_points: np.ndarray  # the capacity walk at the formation spacing


def _where(show: Any, i: int) -> str:
    """A display as messages name it: show.yaml's file and line, index and name."""
    d = show.displays[i]
    src = getattr(show, "source", None)
    line = f"{src}:{d.line}: " if src is not None and d.line else ""
    return f"{line}displays[{i}] ({d.name!r})"


def prepare_display(show: Any, i: int) -> Prepared:
    """Read display i, run the operators, pick one, trace its contours and walk them at
    the formation spacing (the capacity)."""
    d = show.displays[i]
    where = _where(show, i)
    rgb = read_image_rgb(Path(d.image), where)
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    maps = edge_maps(grey)
    counts = {k: int(v.sum()) for k, v in maps.items()}
    if not any(counts.values()):
        raise ShowgenError(
            f"{where}: image {d.image} has no edges (all five operators found 0 edge pixels); "
            "draw the picture as bright lines or shapes on a dark background"
        )
    if d.operator == "auto":
        op, rule = choose_operator(maps)
    else:
        op, rule = d.operator, "configured"
    if counts[op] == 0:
        others = ", ".join(f"{k} {counts[k]}" for k in EDGE_OPERATORS)
        raise ShowgenError(
            f"{where}: image {d.image} has no edges under operator {op!r} ({others} edge "
            "pixels); choose another operator or auto"
        )
    h_px, w_px = grey.shape
    scale = d.size_m / max(h_px, w_px) if d.size_m is not None else d.pixel_scale_m
    paths_m = [p * scale for p in edge_contours_px(maps[op])]
    rows, cols = np.nonzero(maps[op])
    edge_xy = (np.stack([cols, rows], axis=1).astype(np.float64) + 0.5) * scale
    full = walk_sample(paths_m, show.formation_spacing_m)
    return Prepared(i, rgb, maps, counts, op, rule, paths_m, edge_xy, scale, len(full), full)
