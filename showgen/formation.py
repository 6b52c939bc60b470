"""Images -> formations: edge maps, an evenly spaced sampler, placement in the show frame.

The stage reads the display images (its only I/O) and returns plain data
(:class:`showgen.model.DisplayFormation`). ``write_formations`` / ``read_formation`` are the
exporter and reader of ``formation_<name>.json``.

Rules stated once, here:

- Edge operators run on the grey image (OpenCV ``COLOR_BGR2GRAY``). Sobel, Prewitt and
  Roberts mark a pixel whose gradient, normalised to the response of a unit step, is at
  least ``GRADIENT_STEP_GREY`` = 20 grey levels (pure blue on black is a step of 29).
  Laplacian of Gaussian (sigma 1.5 px) marks its zero crossings whose 3x3 swing is at least
  ``LOG_SWING`` = 2.5 grey levels/px^2 (a 20-level step swings 3.1, a 10-level one 1.6). Canny:
  ``cv2.Canny(grey, 25, 75, L2gradient=True)`` on OpenCV's unnormalised 3x3 Sobel (a step
  of 19 grey levels reaches 75).
- ``auto`` operator: of the operators whose edges lie within 2 px of at least 97 % of the
  consensus outline (pixels that 3 or more of the 5 operators mark), the one with the
  fewest edge pixels (the thinnest, least doubled lines); if none reaches 97 %, the one
  with the best coverage.
- Sampler: walk each contour of the edge map (longest first) and keep a point when it is
  at least the spacing (Euclidean, metres) from every point kept so far; a rejected
  candidate skips ahead by the arc length it is short by. At the formation spacing this
  gives the display's capacity; for fewer points the spacing is raised until the walk
  yields just enough, and the surplus with the closest neighbours is dropped.
- ``fleet.count: auto``: N = the smallest capacity over the displays that light the whole
  fleet (no ``displays[].points``), capped at launch.rows * launch.cols; when every display
  gives ``points``, N = the largest of them (same cap). The rule, with its numbers, is
  recorded in ``DisplayFormation.fleet_rule``.
- Placement: a vertical display stands in the plane through the origin perpendicular to
  ``site.heading_deg``, facing the audience; image right is the audience's right, image up
  is +z, the image's bottom edge at ``base_altitude_m``, the image centred on the origin
  horizontally; the audience stands h = AB / (2 tan(theta/2)) in front of it. A horizontal
  display lies at altitude h centred over the origin, seen from below by an audience that
  faces ``site.heading_deg``: image up points along the heading (away from the audience),
  image right to the audience's right.
- Spare drones (a display lighting fewer points than the fleet has drones) park lights off
  on a grid at the formation spacing: for a vertical display in a plane two spacings behind
  the picture (away from the audience) from the base altitude up; for a horizontal display
  in rows beyond the picture's far edge, in its plane.
"""

from __future__ import annotations

import bisect
import math
import os
import sys
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from matplotlib.path import Path as PolygonPath
from scipy.spatial import cKDTree

from .errors import ShowgenError
from .model import EDGE_OPERATORS, DisplayFormation, Formation

FORMATION_FORMAT_VERSION = 1

GRADIENT_STEP_GREY = 20.0  # Sobel/Prewitt/Roberts: minimum step, grey levels (of 255)
LOG_SIGMA_PX = 1.5
LOG_SWING = 2.5  # LoG zero crossing: minimum 3x3 swing, grey levels / px^2
CANNY_LOW, CANNY_HIGH = 25, 75
AUTO_COVERAGE = 0.97  # auto operator: fraction of the consensus outline to cover
AUTO_TOLERANCE_PX = 2.0
COLOR_RADIUS_PX = 4  # colour sampling neighbourhood (half side, pixels)
SPARE_OFFSET_SPACINGS = 2.0  # vertical display: spare plane this many spacings behind


# ---------------------------------------------------------------- geometry helpers


def viewing_distance_m(extent_m: float, viewing_angle_deg: float) -> float:
    """The eye-angle formula h = AB / (2 tan(theta/2)): distance at which AB fills theta."""
    return extent_m / (2.0 * math.tan(math.radians(viewing_angle_deg) / 2.0))


def max_extent_m(distance_m: float, viewing_angle_deg: float) -> float:
    """Inverse of :func:`viewing_distance_m`: the extent AB that distance h allows."""
    return 2.0 * distance_m * math.tan(math.radians(viewing_angle_deg) / 2.0)


def audience_axes(heading_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """(forward, right) unit vectors in ENU for an audience facing ``heading_deg``."""
    h = math.radians(heading_deg)
    forward = np.array([math.sin(h), math.cos(h), 0.0])
    right = np.array([math.cos(h), -math.sin(h), 0.0])
    return forward, right


# ---------------------------------------------------------------- edge operators


def _gradient_edges(grey: np.ndarray, kx: np.ndarray, ky: np.ndarray, gain: float) -> np.ndarray:
    gx = cv2.filter2D(grey, cv2.CV_32F, kx, borderType=cv2.BORDER_REPLICATE)
    gy = cv2.filter2D(grey, cv2.CV_32F, ky, borderType=cv2.BORDER_REPLICATE)
    return np.hypot(gx, gy) / gain >= GRADIENT_STEP_GREY


def edge_maps(grey: np.ndarray) -> dict[str, np.ndarray]:
    """All five operators on a (H, W) uint8 grey image: operator -> (H, W) bool edge map."""
    g = grey.astype(np.float32)
    sob_x = np.array([[-1, 0, 1], [-2, 0, 2], [-1, 0, 1]], np.float32)
    pre_x = np.array([[-1, 0, 1], [-1, 0, 1], [-1, 0, 1]], np.float32)
    rob_a = np.array([[1, 0], [0, -1]], np.float32)
    rob_b = np.array([[0, 1], [-1, 0]], np.float32)
    out = {
        "sobel": _gradient_edges(g, sob_x, sob_x.T.copy(), 4.0),
        # a unit vertical step gives |a| = |b| = 1 on the 2x2 cross, so a norm of sqrt(2)
        "roberts": _gradient_edges(g, rob_a, rob_b, math.sqrt(2.0)),
        "prewitt": _gradient_edges(g, pre_x, pre_x.T.copy(), 3.0),
    }
    blur = cv2.GaussianBlur(g, (0, 0), LOG_SIGMA_PX, borderType=cv2.BORDER_REPLICATE)
    log = cv2.Laplacian(blur, cv2.CV_32F, ksize=1, borderType=cv2.BORDER_REPLICATE)
    kernel = np.ones((3, 3), np.uint8)
    lo = cv2.erode(log, kernel)
    hi = cv2.dilate(log, kernel)
    out["laplacian"] = (log >= 0) & (lo < 0) & (hi - lo >= LOG_SWING)
    out["canny"] = cv2.Canny(grey, CANNY_LOW, CANNY_HIGH, L2gradient=True) > 0
    return {name: out[name] for name in EDGE_OPERATORS}


def choose_operator(maps: dict[str, np.ndarray]) -> tuple[str, str]:
    """The ``auto`` rule (module docstring): returns (operator, the rule in words with numbers)."""
    counts = {k: int(v.sum()) for k, v in maps.items()}
    votes = np.sum([v.astype(np.uint8) for v in maps.values()], axis=0)
    consensus = votes >= 3
    n_cons = int(consensus.sum())
    if n_cons == 0:
        best = max(counts, key=lambda k: counts[k])
        return best, f"auto: no consensus outline; the operator with the most edge pixels ({best})"
    cover: dict[str, float] = {}
    for name, m in maps.items():
        if not m.any():
            cover[name] = 0.0
            continue
        dist = cv2.distanceTransform((~m).astype(np.uint8), cv2.DIST_L2, 3)
        cover[name] = float((dist[consensus] <= AUTO_TOLERANCE_PX).mean())
    ok = [k for k in EDGE_OPERATORS if cover[k] >= AUTO_COVERAGE]
    figures = ", ".join(f"{k} {100 * cover[k]:.1f}%/{counts[k]} px" for k in EDGE_OPERATORS)
    if ok:
        best = min(ok, key=lambda k: counts[k])
        rule = (
            f"auto: fewest edge pixels among operators within {AUTO_TOLERANCE_PX:g} px of "
            f">= {100 * AUTO_COVERAGE:g}% of the consensus outline ({n_cons} px marked by >= 3 "
            f"of 5): {figures}"
        )
    else:
        best = max(EDGE_OPERATORS, key=lambda k: cover[k])
        rule = (
            f"auto: no operator covers {100 * AUTO_COVERAGE:g}% of the consensus outline; "
            f"best coverage: {figures}"
        )
    return best, rule


# ---------------------------------------------------------------- the sampler


def edge_contours_px(edge: np.ndarray) -> list[np.ndarray]:
    """Ordered pixel paths (x, y) along the edge map's contours, longest first."""
    contours, _ = cv2.findContours(edge.astype(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    paths = [c.reshape(-1, 2).astype(np.float64) + 0.5 for c in contours]
    paths.sort(key=len, reverse=True)
    return paths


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


# ---------------------------------------------------------------- colours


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


# ---------------------------------------------------------------- the stage


@dataclass(frozen=True)
class _Prepared:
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
    d = show.displays[i]
    src = getattr(show, "source", None)
    line = f"{src}:{d.line}: " if src is not None and d.line else ""
    return f"{line}displays[{i}] ({d.name!r})"


#: The largest picture decoded (width x height): 25 Mpx (5000 x 5000, ~1.3 GB of edge maps
#: at IMAGE_BYTES_PER_PIXEL) is the most a show laptop should spend on one display; a
#: show's outline needs ~1000 px across (the default show's pictures).
MAX_IMAGE_PIXELS = 25_000_000
#: Peak memory of the formation stage per image pixel (the colour image, grey, five edge
#: maps, gradients): measured 38 B on a 4000 x 4000 picture (625 MB); 50 leaves a margin.
IMAGE_BYTES_PER_PIXEL = 50


def check_image_size(path: Path, where: str) -> int:
    """The picture's pixels from its header, refused over MAX_IMAGE_PIXELS (one line)."""
    w, h = image_size_px(path, where)
    if w < 1 or h < 1 or w * h > MAX_IMAGE_PIXELS:
        raise ShowgenError(
            f"{where}: image {path} is {w} x {h} px ({w * h / 1e6:.1f} Mpx), over the "
            f"{MAX_IMAGE_PIXELS / 1e6:.0f} Mpx showgen decodes; scale it down (about 1000 px "
            "across is plenty for an outline)"
        )
    return w * h


def image_size_px(path: Path, where: str) -> tuple[int, int]:
    """(width, height) from the image file's header alone (nothing decoded), or one line."""
    from PIL import Image

    limit = Image.MAX_IMAGE_PIXELS
    Image.MAX_IMAGE_PIXELS = None  # the header only: MAX_IMAGE_PIXELS is ours to apply
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with Image.open(path) as im:
                w, h = im.size
                fmt = im.format
    except Exception as exc:  # PIL raises many kinds on a bad header; each is one line here
        raise ShowgenError(
            f"{where}: image {path} cannot be read as an image ({_one_line(exc)}); "
            "give a PNG or JPEG file"
        ) from None
    finally:
        Image.MAX_IMAGE_PIXELS = limit
    if fmt not in ("PNG", "JPEG", "BMP", "TIFF", "WEBP"):
        raise ShowgenError(
            f"{where}: image {path} is {fmt}, not a picture format showgen reads; "
            "give a PNG or JPEG file"
        )
    return int(w), int(h)


def _one_line(exc: BaseException | str) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= 160 else text[:157] + "..."


def _decode_quietly(path: Path) -> tuple[np.ndarray | None, str]:
    """cv2.imread with the C libraries' messages (libpng's "libpng error: ...", libjpeg's
    warnings) caught from file descriptor 2 instead of printed: (image or None, messages)."""
    import tempfile

    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as cap:
        os.dup2(cap.fileno(), 2)
        try:
            bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        except cv2.error as exc:
            bgr, extra = None, str(exc)
        else:
            extra = ""
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        cap.seek(0)
        said = cap.read(4000).decode("utf-8", "replace")
    return bgr, _one_line(" ".join(x for x in (said, extra) if x.strip()))


def read_image_rgb(path: Path, where: str) -> np.ndarray:
    """(H, W, 3) uint8 RGB, or ShowgenError naming the display and the path.

    The size is read from the header first: a picture over MAX_IMAGE_PIXELS is refused
    before any decoding. A decoder's own complaint (libpng's) is folded into the one line."""
    try:
        ok = path.is_file()
    except (OSError, ValueError) as exc:
        raise ShowgenError(
            f"{where}: image {path!s:.200} cannot be opened ({_one_line(exc)})"
        ) from None
    if not ok:
        raise ShowgenError(
            f"{where}: image {path} does not exist or is not a file; fix displays[].image"
        )
    check_image_size(path, where)
    bgr, said = _decode_quietly(path)
    if bgr is None or bgr.size == 0:
        why = f" ({said})" if said else ""
        raise ShowgenError(
            f"{where}: image {path} cannot be decoded{why}; give an intact PNG or JPEG file"
        )
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _prepare(show: Any, i: int) -> _Prepared:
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
    return _Prepared(i, rgb, maps, counts, op, rule, paths_m, edge_xy, scale, len(full), full)


def _fleet_size(show: Any, prepared: Sequence[_Prepared]) -> tuple[int, str]:
    """N and the rule in words."""
    grid = show.launch.rows * show.launch.cols
    if show.fleet.count is not None:
        return show.fleet.count, f"configured: fleet.count {show.fleet.count}"
    fixed = [show.displays[p.index].points for p in prepared]
    free = [p for p, f in zip(prepared, fixed, strict=True) if f is None]
    if free:
        low = min(free, key=lambda p: p.capacity)
        n = min(low.capacity, grid)
        why = (
            f"auto: display {show.displays[low.index].name!r} holds {low.capacity} points at "
            f"{show.formation_spacing_m:g} m, the fewest"
        )
    else:
        n = min(max(f for f in fixed if f is not None), grid)
        why = "auto: the most points any display lights"
    if n == grid and (not free or low.capacity > grid):
        why += f"; capped at the launch grid's {grid} slots"
    return n, why


def _placement(show: Any, d: Any, prepared: _Prepared) -> dict[str, Any]:
    """Map image metres (x right, y down) to the show frame; the display's geometry."""
    h_px, w_px = prepared.image_rgb.shape[:2]
    s = prepared.scale_m
    width, height = w_px * s, h_px * s
    extent = max(width, height)
    h = viewing_distance_m(extent, d.viewing_angle_deg)
    forward, right = audience_axes(show.site.heading_deg)
    up = np.array([0.0, 0.0, 1.0])
    if d.plane == "vertical":
        origin = -0.5 * width * right + (d.base_altitude_m + height) * up
        across, down = right, -up
    else:
        origin = -0.5 * width * right + 0.5 * height * forward + h * up
        across, down = right, -forward
    return {
        "origin": origin,
        "across": across,
        "down": down,
        "forward": forward,
        "width": width,
        "height": height,
        "extent": extent,
        "h": h,
    }


def _to_show_frame(xy_m: np.ndarray, geo: dict[str, Any]) -> np.ndarray:
    return (
        geo["origin"][None, :]
        + xy_m[:, 0:1] * geo["across"][None, :]
        + xy_m[:, 1:2] * geo["down"][None, :]
    )


def _spare_slots(n: int, d: Any, geo: dict[str, Any], spacing: float) -> np.ndarray:
    """(n, 3) parking slots on a grid at the spacing, out of the picture (module docstring)."""
    if n <= 0:
        return np.zeros((0, 3))
    cols = max(1, int(math.floor(geo["width"] / spacing + 1e-9)) + 1)
    k = np.arange(n)
    c, r = k % cols, k // cols
    along = (c - (min(n, cols) - 1) / 2.0) * spacing  # centred across the picture
    right, forward = geo["across"], geo["forward"]
    if d.plane == "vertical":
        base = SPARE_OFFSET_SPACINGS * spacing * forward + d.base_altitude_m * np.array([0, 0, 1.0])
        return (
            base[None, :]
            + along[:, None] * right[None, :]
            + (r * spacing)[:, None] * np.array([[0.0, 0.0, 1.0]])
        )
    far = 0.5 * geo["height"] + spacing  # first row one spacing beyond the picture's far edge
    base = far * forward + geo["h"] * np.array([0, 0, 1.0])
    return (
        base[None, :]
        + along[:, None] * right[None, :]
        + ((r * spacing)[:, None] * forward[None, :])
    )


def _check_airspace(show: Any, i: int, d: Any, positions: np.ndarray, geo: dict[str, Any]) -> None:
    where = _where(show, i)
    lim = show.limits
    ceiling = lim.max_altitude_m
    top = float(positions[:, 2].max())
    if d.plane == "horizontal" and geo["h"] > ceiling + 1e-9:
        ab_max = max_extent_m(ceiling, d.viewing_angle_deg)
        raise ShowgenError(
            f"{where}: a horizontal display {geo['extent']:.1f} m across at a "
            f"{d.viewing_angle_deg:g} deg viewing angle flies at h = AB / (2 tan(theta/2)) = "
            f"{geo['h']:.1f} m, above limits.max_altitude_m {ceiling:g} m; at most "
            f"{ab_max:.1f} m across fits: lower size_m (or pixel_scale_m), widen "
            "viewing_angle_deg, or make it vertical"
        )
    if d.plane == "vertical" and d.base_altitude_m + geo["height"] > ceiling + 1e-9:
        frame_top = d.base_altitude_m + geo["height"]
        raise ShowgenError(
            f"{where}: a vertical display's top at base_altitude_m + height = "
            f"{d.base_altitude_m:g} + {geo['height']:.1f} = {frame_top:.1f} m breaks "
            f"limits.max_altitude_m {ceiling:g} m; lower size_m (or pixel_scale_m) or "
            f"base_altitude_m (at most {ceiling - d.base_altitude_m:.1f} m of height fits)"
        )
    if top > ceiling + 1e-9:
        raise ShowgenError(
            f"{where}: its parked spare drones reach {top:.1f} m, above limits.max_altitude_m "
            f"{ceiling:g} m; light more points (displays[].points) or lower base_altitude_m"
        )
    gf = lim.geofence
    low = float(positions[:, 2].min())
    if low < gf.min_altitude_m - 1e-9:
        raise ShowgenError(
            f"{where}: slots down to {low:.1f} m, below the geofence's min_altitude_m "
            f"{gf.min_altitude_m:g} m; raise base_altitude_m"
        )
    inside = PolygonPath(np.asarray(gf.polygon_en_m)).contains_points(positions[:, :2], radius=1e-9)
    if not inside.all():
        worst = positions[~inside][0]
        raise ShowgenError(
            f"{where}: {int((~inside).sum())} slots lie outside the geofence (e.g. at east "
            f"{worst[0]:.1f} m, north {worst[1]:.1f} m); lower size_m (or pixel_scale_m) or "
            "widen limits.geofence"
        )


def _fence_headroom(positions_en: np.ndarray, anchor_en: np.ndarray, polygon: np.ndarray) -> float:
    """Largest factor the picture can grow about anchor and stay inside the fence (<= 10)."""
    path = PolygonPath(polygon)
    lo, hi = 0.0, 10.0
    rel = positions_en - anchor_en[None, :]
    if path.contains_points(anchor_en[None, :] + hi * rel).all():
        return hi
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if path.contains_points(anchor_en[None, :] + mid * rel).all():
            lo = mid
        else:
            hi = mid
    return lo


def _binding_limit(
    show: Any, d: Any, geo: dict[str, Any], lit_positions: np.ndarray, capacity: int, n_lit: int
) -> str:
    """Which limit bounds this display's size, in words with numbers; the others after it."""
    lim = show.limits
    ceiling = lim.max_altitude_m
    theta = d.viewing_angle_deg
    items: list[tuple[float, str]] = []  # (used fraction, words)
    if d.plane == "horizontal":
        ab_max = max_extent_m(ceiling, theta)
        items.append(
            (
                geo["extent"] / ab_max,
                f"ceiling {ceiling:g} m at {theta:g}° holds a horizontal display of at most "
                f"{ab_max:.1f} m; this one is {geo['extent']:.1f} m",
            )
        )
        anchor = np.zeros(2)
    else:
        room = ceiling - d.base_altitude_m
        items.append(
            (
                geo["height"] / room if room > 0 else math.inf,
                f"ceiling {ceiling:g} m from {d.base_altitude_m:g} m up holds a vertical display "
                f"at most {room:.1f} m tall; this one is {geo['height']:.1f} m",
            )
        )
        anchor = np.zeros(2)
    grow = _fence_headroom(lit_positions[:, :2], anchor, np.asarray(lim.geofence.polygon_en_m))
    items.append(
        (
            1.0 / grow if grow > 0 else math.inf,
            f"geofence lets it grow {grow:.2f}x" if grow < 10 else "geofence: ample room",
        )
    )
    items.append(
        (
            n_lit / capacity,
            f"spacing {show.formation_spacing_m:g} m: its edges hold {capacity} points, "
            f"{n_lit} lit",
        )
    )
    items.sort(key=lambda t: -t[0])
    head = f"{items[0][1]} ({100 * items[0][0]:.0f}% used)"
    rest = "; ".join(f"{w} ({100 * u:.0f}%)" for u, w in items[1:])
    return f"{head}; then {rest}"


def build_displays(show: Any) -> tuple[DisplayFormation, ...]:
    """Every display's formation with exactly N slots (N = fleet.count or auto)."""
    spacing = show.formation_spacing_m
    prepared = [_prepare(show, i) for i in range(len(show.displays))]
    n, why_n = _fleet_size(show, prepared)
    out: list[DisplayFormation] = []
    for p in prepared:
        i, d = p.index, show.displays[p.index]
        where = _where(show, i)
        points = d.points
        n_lit = n if points is None else points
        if n_lit > n:
            raise ShowgenError(
                f"{where}: points {n_lit} is more than the fleet's {n} drones; lower "
                "displays[].points or raise fleet.count"
            )
        if p.capacity < n_lit:
            need = "points" if points is not None else "fleet.count"
            size = (
                f"size_m {d.size_m:g}"
                if d.size_m is not None
                else f"pixel_scale_m {d.pixel_scale_m:g}"
            )
            raise ShowgenError(
                f"{where}: its edges hold only {p.capacity} points at formation.spacing_m "
                f"{spacing:g} m, fewer than the {n_lit} drones it must place; raise {size} "
                f"(capacity grows with it), lower formation.spacing_m (not below "
                f"limits.min_separation_m {show.limits.min_separation_m:g}), or lower {need} "
                "(or set fleet.count: auto)"
            )
        if n_lit == p.capacity:
            lit_xy, used = p.full_points, spacing
        else:
            lit_xy, used = sample_points(p.paths_m, n_lit, spacing)
        geo = _placement(show, d, p)
        lit_pos = _to_show_frame(lit_xy, geo)
        spare_pos = _spare_slots(n - n_lit, d, geo, spacing)
        positions = np.concatenate([lit_pos, spare_pos], axis=0)
        _check_airspace(show, i, d, positions, geo)
        colors = np.zeros((n, 3), np.uint8)
        colors[:n_lit] = sample_colors(p.image_rgb, lit_xy / p.scale_m)
        lit = np.zeros(n, bool)
        lit[:n_lit] = True
        if n >= 2:
            dmin = float(cKDTree(positions).query(positions, k=2)[0][:, 1].min())
        else:
            dmin = math.inf
        spread = nn_stats(lit_xy, p.edge_xy_m)
        spread["spacing_used_m"] = float(used)
        base_lin = linspace_sample(p.maps[p.operator], n_lit) * p.scale_m
        lin = nn_stats(base_lin, p.edge_xy_m)
        spread.update({f"linspace_{k}": v for k, v in lin.items()})
        out.append(
            DisplayFormation(
                formation=Formation(name=d.name, positions=positions, colors=colors, lit=lit),
                operator=p.operator,
                operator_rule=p.rule,
                edge_pixel_counts=dict(p.counts),
                edge_maps=p.maps,
                image_rgb=p.image_rgb,
                point_count=n_lit,
                plane=d.plane,
                altitude_m=geo["h"] if d.plane == "horizontal" else None,
                distance_m=geo["h"] if d.plane == "vertical" else None,
                extent_m=geo["extent"],
                viewing_angle_deg=d.viewing_angle_deg,
                spacing_m=spacing,
                min_pairwise_distance_m=dmin,
                capacity=p.capacity,
                binding_limit=_binding_limit(show, d, geo, lit_pos, p.capacity, n_lit),
                nn_spread=spread,
                fleet_rule=why_n,
            )
        )
    return tuple(out)


# ---------------------------------------------------------------- exporter and reader


def formation_document(df: DisplayFormation) -> dict[str, Any]:
    """The JSON document of one display's formation (``version`` first)."""
    f = df.formation
    return {
        "version": FORMATION_FORMAT_VERSION,
        "name": f.name,
        "frame": "show ENU, metres, origin on the ground at the show origin",
        "plane": df.plane,
        "operator": df.operator,
        "operator_rule": df.operator_rule,
        "edge_pixel_counts": dict(df.edge_pixel_counts),
        "point_count": int(df.point_count),
        "slot_count": int(len(f.positions)),
        "altitude_m": df.altitude_m,
        "distance_m": df.distance_m,
        "extent_m": float(df.extent_m),
        "viewing_angle_deg": float(df.viewing_angle_deg),
        "spacing_m": float(df.spacing_m),
        "min_pairwise_distance_m": (
            float(df.min_pairwise_distance_m) if math.isfinite(df.min_pairwise_distance_m) else None
        ),
        "capacity": int(df.capacity),
        "binding_limit": df.binding_limit,
        "nn_spread": {k: float(v) for k, v in df.nn_spread.items()},
        "fleet_rule": df.fleet_rule,
        "positions_m": [[round(float(c), 6) for c in p] for p in f.positions],
        "colors_rgb": [[int(c) for c in rgb] for rgb in f.colors],
        "lit": [bool(v) for v in f.lit],
    }


def write_formations(folder: Path, displays: Iterable[DisplayFormation]) -> None:
    """One ``formation_<name>.json`` per display in ``folder`` (atomic writes)."""
    from .fsio import atomic_write_json  # the exporter's I/O, kept out of the stage

    folder = Path(folder)
    for df in displays:
        atomic_write_json(folder / f"formation_{df.formation.name}.json", formation_document(df))


def read_formation(path: Path) -> Formation:
    """Read a ``formation_<name>.json``; ShowgenError on a wrong version or shape."""
    import json

    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ShowgenError(f"{path}: no such formation file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ShowgenError(f"{path}: not a readable formation JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("version") != FORMATION_FORMAT_VERSION:
        got = doc.get("version") if isinstance(doc, dict) else None
        raise ShowgenError(
            f"{path}: formation version {got!r}, this showgen reads version "
            f"{FORMATION_FORMAT_VERSION}; rebuild with showgen build"
        )
    try:
        pos = np.asarray(doc["positions_m"], dtype=np.float64).reshape(-1, 3)
        col = np.asarray(doc["colors_rgb"], dtype=np.int64).reshape(-1, 3)
        lit = np.asarray(doc["lit"], dtype=bool).reshape(-1)
        name = str(doc["name"])
    except (KeyError, ValueError, TypeError) as exc:
        raise ShowgenError(f"{path}: formation file is malformed ({exc})") from None
    if (
        not (len(pos) == len(col) == len(lit))
        or not np.isfinite(pos).all()
        or col.min(initial=0) < 0
        or col.max(initial=0) > 255
    ):
        raise ShowgenError(
            f"{path}: positions_m (finite metres), colors_rgb (0..255) and lit must have one "
            "entry per slot"
        )
    return Formation(name=name, positions=pos, colors=col.astype(np.uint8), lit=lit)
