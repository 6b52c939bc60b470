"""The display in the show frame: the eye-angle formula, placement facing the audience,
spare drones' parking slots, the airspace check and which limit binds the size."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from matplotlib.path import Path as PolygonPath

from ..errors import ShowgenError
from .prepare import Prepared, _where

SPARE_OFFSET_SPACINGS = 2.0  # vertical display: spare plane this many spacings behind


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


def display_geometry(show: Any, d: Any, prepared: Prepared) -> dict[str, Any]:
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


def to_show_frame(xy_m: np.ndarray, geo: dict[str, Any]) -> np.ndarray:
    """Image metres (x right, y down) -> (M, 3) show-frame ENU metres."""
    return (
        geo["origin"][None, :]
        + xy_m[:, 0:1] * geo["across"][None, :]
        + xy_m[:, 1:2] * geo["down"][None, :]
    )


def spare_slots(n: int, d: Any, geo: dict[str, Any], spacing: float) -> np.ndarray:
    """(n, 3) parking slots on a grid at the spacing, out of the picture (package docstring)."""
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


def check_airspace(show: Any, i: int, d: Any, positions: np.ndarray, geo: dict[str, Any]) -> None:
    """Refuse a display above the ceiling, below the geofence floor or outside its polygon."""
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


def binding_limit(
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
