"""Show frame (local ENU metres) <-> WGS84, through pymap3d; int32 degrees × 1e7 for the wire.

No rotation: ``site.heading_deg`` only orients displays. Heights are the site's AMSL
altitude plus the ENU up offset (the geoid is taken as flat over a show site).
"""

from __future__ import annotations

import numpy as np
import pymap3d

from ..config import Site


def enu_to_geodetic(site: Site, enu: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, 3) show-frame metres -> (lat_deg, lon_deg, alt_amsl_m), each (M,) float64."""
    enu = np.asarray(enu, dtype=np.float64).reshape(-1, 3)
    lat, lon, alt = pymap3d.enu2geodetic(
        enu[:, 0], enu[:, 1], enu[:, 2], site.lat_deg, site.lon_deg, site.alt_amsl_m
    )
    return np.asarray(lat, float), np.asarray(lon, float), np.asarray(alt, float)


def geodetic_to_enu(
    site: Site, lat_deg: np.ndarray, lon_deg: np.ndarray, alt_amsl_m: np.ndarray
) -> np.ndarray:
    """WGS84 (degrees, AMSL metres) -> (M, 3) show-frame metres."""
    e, n, u = pymap3d.geodetic2enu(
        np.asarray(lat_deg, float),
        np.asarray(lon_deg, float),
        np.asarray(alt_amsl_m, float),
        site.lat_deg,
        site.lon_deg,
        site.alt_amsl_m,
    )
    return np.stack([np.atleast_1d(e), np.atleast_1d(n), np.atleast_1d(u)], axis=-1).astype(float)


def to_e7(deg: np.ndarray) -> np.ndarray:
    """Degrees -> int64 array of degrees × 1e7, rounded to nearest (what MISSION_ITEM_INT carries)."""
    return np.rint(np.asarray(deg, dtype=np.float64) * 1e7).astype(np.int64)


def from_e7(e7: np.ndarray) -> np.ndarray:
    """int degrees × 1e7 -> float64 degrees."""
    return np.asarray(e7, dtype=np.float64) / 1e7


def f32(v: float) -> float:
    """The float32 value of ``v`` as a Python float (the wire carries float32)."""
    return float(np.float32(v))
