"""The evenly spaced sampler along the edge contours, the colour at each point, and the
spread figures (nearest-neighbour statistics, the paper's linspace sampler to compare)."""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

COLOR_RADIUS_PX = 4  # colour sampling neighbourhood (half side, pixels)


class _Grid:
    """Points kept so far, hashed in cells of the spacing: who is within ``r`` of a point."""

    def __init__(self, r: float) -> None:
        self.r = r
        self.cells: dict[tuple[int, int], list[tuple[float, float]]] = {}
        self.points: list[tuple[float, float]] = []

    def nearest(self, x: float, y: float) -> float:
        """Distance to the nearest kept point, or r when none is closer than r."""
        r = self.r
        cx, cy = int(math.floor(x / r)), int(math.floor(y / r))
        best = r * r
        cells = self.cells
        for i in (cx - 1, cx, cx + 1):
            for j in (cy - 1, cy, cy + 1):
                pts = cells.get((i, j))
                if pts:
                    for px, py in pts:
                        d = (px - x) ** 2 + (py - y) ** 2
                        if d < best:
                            best = d
        return math.sqrt(best)

    def add(self, x: float, y: float) -> None:
        key = (int(math.floor(x / self.r)), int(math.floor(y / self.r)))
        self.cells.setdefault(key, []).append((x, y))
        self.points.append((x, y))


def walk_sample(paths_m: Sequence[np.ndarray], spacing_m: float) -> np.ndarray:
    """Greedy walk along ordered paths: (M, 2) points, pairwise >= ``spacing_m`` apart."""
    grid = _Grid(spacing_m)
    for path in paths_m:
        if len(path) == 0:
            continue
        seg = np.hypot(*np.diff(path, axis=0).T) if len(path) > 1 else np.zeros(0)
        arc = np.concatenate([[0.0], np.cumsum(seg)]).tolist()
        xs, ys = path[:, 0].tolist(), path[:, 1].tolist()
        n = len(xs)
        i = 0
        while i < n:
            x, y = xs[i], ys[i]
            d = grid.nearest(x, y)
            if d >= spacing_m:
                grid.add(x, y)
                short = spacing_m  # the next keeper on this path is >= spacing further on
            else:
                short = spacing_m - d  # moving less than this along the arc cannot clear it
            j = bisect.bisect_left(arc, arc[i] + short, i + 1)
            i = j
    return np.array(grid.points, dtype=np.float64).reshape(-1, 2)


def _trim_to(points: np.ndarray, n: int) -> np.ndarray:
    """Drop points with the closest neighbours until ``n`` are left."""
    pts = points
    while len(pts) > n:
        d, idx = cKDTree(pts).query(pts, k=3)
        # of the closest pair, drop the one whose second neighbour is nearer too
        pair = np.flatnonzero(d[:, 1] == d[:, 1].min())
        drop = int(pair[np.argmin(d[pair, 2])])
        pts = np.delete(pts, drop, axis=0)
    return pts


def sample_points(
    paths_m: Sequence[np.ndarray], n: int, spacing_m: float
) -> tuple[np.ndarray, float]:
    """n points spread evenly along the paths, pairwise >= spacing_m; (points, spacing used).

    The walk's count falls with the spacing about as length / spacing; a secant on
    log(count) against log(spacing) finds a spacing that yields n plus a small surplus
    (at most 1 %), and the surplus with the closest neighbours is dropped.
    Raises ValueError when the paths do not hold n points at spacing_m.
    """
    full = walk_sample(paths_m, spacing_m)
    if len(full) < n:
        raise ValueError(f"the paths hold {len(full)} points at {spacing_m} m, not {n}")
    if n <= 0:
        return np.zeros((0, 2)), spacing_m
    best, best_r = full, spacing_m
    tol = max(2, n // 100)
    if len(full) - n <= tol:
        return _trim_to(full, n), spacing_m
    target = n + tol / 2.0
    lo, hi = spacing_m, math.inf  # walks at lo yield >= n; at hi fewer
    r_prev, c_prev = spacing_m, len(full)
    r = spacing_m * len(full) / target
    for _ in range(12):
        pts = walk_sample(paths_m, r)
        c = len(pts)
        if c >= n:
            if r > best_r:
                best, best_r = pts, r
            if c - n <= tol:
                break
            lo = max(lo, r)
        else:
            hi = min(hi, r)
        slope = 1.0
        if c != c_prev and c > 0 and c_prev > 0 and r != r_prev:
            slope = min(max(math.log(c_prev / c) / math.log(r / r_prev), 0.3), 3.0)
        r_next = r * (max(c, 1) / target) ** (1.0 / slope)
        if not lo < r_next < hi:
            r_next = 0.5 * (lo + hi) if math.isfinite(hi) else 2.0 * lo
        r_prev, c_prev, r = r, c, r_next
        if hi - lo < 1e-4 * spacing_m:
            break
    return _trim_to(best, n), best_r


def nn_stats(points: np.ndarray, edge_points: np.ndarray | None = None) -> dict[str, float]:
    """Nearest-neighbour spread of points (metres) and, given edge points, their coverage.

    ``coverage``: fraction of edge points within one mean NN distance of a point;
    ``cover_max_m``: the farthest any edge point is from its nearest point.
    """
    if len(points) < 2:
        return {"nn_min_m": 0.0, "nn_mean_m": 0.0, "nn_max_m": 0.0, "nn_cv": 0.0}
    tree = cKDTree(points)
    d, _ = tree.query(points, k=2)
    nn = d[:, 1]
    out = {
        "nn_min_m": float(nn.min()),
        "nn_mean_m": float(nn.mean()),
        "nn_max_m": float(nn.max()),
        "nn_cv": float(nn.std() / nn.mean()) if nn.mean() > 0 else 0.0,
    }
    if edge_points is not None and len(edge_points):
        de, _ = tree.query(edge_points, k=1)
        out["coverage"] = float((de <= out["nn_mean_m"]).mean())
        out["cover_max_m"] = float(de.max())
    return out


def linspace_sample(edge: np.ndarray, n: int) -> np.ndarray:
    """The paper's sampler, for comparison: n edge pixels by linspace over their indices (x, y)."""
    rows, cols = np.nonzero(edge)
    idx = np.linspace(0, len(rows) - 1, n).round().astype(int)
    return np.stack([cols[idx] + 0.5, rows[idx] + 0.5], axis=1).astype(np.float64)


def sample_colors(
    image_rgb: np.ndarray, xy_px: np.ndarray, radius_px: int = COLOR_RADIUS_PX
) -> np.ndarray:
    """(N, 3) uint8: per point, the brightest, most saturated pixel within ``radius_px``."""
    img = image_rgb.astype(np.int32)
    mx, mn = img.max(axis=2), img.min(axis=2)
    score = mx * 2 + (mx - mn)  # brightness first, saturation breaks ties (never the black)
    h, w = score.shape
    off = np.arange(-radius_px, radius_px + 1)
    oy, ox = np.meshgrid(off, off, indexing="ij")
    cx = np.clip(np.floor(xy_px[:, 0]).astype(int)[:, None] + ox.ravel()[None, :], 0, w - 1)
    cy = np.clip(np.floor(xy_px[:, 1]).astype(int)[:, None] + oy.ravel()[None, :], 0, h - 1)
    pick = np.argmax(score[cy, cx], axis=1)
    rows = np.arange(len(xy_px))
    colors = image_rgb[cy[rows, pick], cx[rows, pick]].astype(np.uint8)
    dark = colors.max(axis=1) < 16
    colors[dark] = 255  # an edge with no colour near it (grey-level art): show it white
    return colors
