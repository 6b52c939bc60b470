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


def wire_altitude_cm(alt_rel_m: np.ndarray) -> np.ndarray:
    """Whole centimetres nearest to relative altitudes (ArduPilot stores whole cm)."""
    return np.rint(np.asarray(alt_rel_m, dtype=np.float64) * 100.0).astype(np.int64)


def wire_altitude_param(cm: np.ndarray) -> np.ndarray:
    """The z to send so ArduPilot stores exactly ``cm``: it keeps int(float32(z) * 100)
    (truncated), so half a centimetre more keeps float32 from landing a hair below."""
    return (np.asarray(cm, dtype=np.float64) + 0.5) / 100.0


def quantize_to_wire(site: Site, homes: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N, P, 3) show-frame points moved to where the wire puts them: latitude and
    longitude on whole 1e-7 degrees, altitude above drone i's home ``homes[i]`` on whole
    centimetres, as ArduPilot stores a mission item (AP_Mission: int32 e7, 24-bit cm).
    Timing a plan on these points times exactly what the autopilot will fly."""
    pts = np.asarray(points, dtype=np.float64)
    n, p = pts.shape[:2]
    lat, lon, alt = enu_to_geodetic(site, pts.reshape(-1, 3))
    _, _, home_alt = enu_to_geodetic(site, np.asarray(homes, dtype=np.float64).reshape(-1, 3))
    rel = alt.reshape(n, p) - home_alt[:, None]
    alt_q = home_alt[:, None] + wire_altitude_cm(rel) / 100.0
    enu = geodetic_to_enu(site, from_e7(to_e7(lat)), from_e7(to_e7(lon)), alt_q.reshape(-1))
    return enu.reshape(n, p, 3)


def ardupilot_frame_scale(site: Site, homes: np.ndarray) -> np.ndarray:
    """(N, 3) show-frame metres per metre of ArduPilot's own local frame (east, north, up)
    around each home (``autopilot.location``): legs are built and timed in ArduPilot's
    metres, the drones fly the same points; over a show site the map between the two is a
    per-drone scaling to better than a millimetre."""
    from ..autopilot.location import LATLON_TO_M

    h = np.asarray(homes, dtype=np.float64).reshape(-1, 3)
    probe = 100.0  # m
    lat0, lon0, _ = enu_to_geodetic(site, h)
    out = np.ones((len(h), 3))
    for axis in (0, 1):
        p = h.copy()
        p[:, axis] += probe
        lat1, lon1, _ = enu_to_geodetic(site, p)
        if axis == 0:  # ArduPilot east: dlon x LATLON_TO_M x cos(mean latitude)
            ap = (lon1 - lon0) * 1e7 * LATLON_TO_M * np.cos(np.radians(0.5 * (lat0 + lat1)))
        else:  # ArduPilot north: dlat x LATLON_TO_M
            ap = (lat1 - lat0) * 1e7 * LATLON_TO_M
        out[:, axis] = probe / ap
    return out
