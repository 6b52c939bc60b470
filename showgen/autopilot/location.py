"""ArduPilot's own local frame: how a vehicle turns a mission item's latitude and longitude
into metres from its EKF origin (the frame its legs are built and flown in).

``libraries/AP_Common/Location.cpp`` ``Location::get_vector_xy_from_origin_NE``: north =
Δlat (1e-7 deg) x LATLON_TO_CM, east = Δlon x LATLON_TO_CM x ``longitude_scale`` of the
mean latitude (cos, at least 0.01), with ``diff_longitude`` wrapping across the antimeridian;
``AP_Math/definitions.h`` LATLON_TO_M = 0.011131884502145034 (1e-7 degree on a sphere of
RADIUS_OF_EARTH 6378100 m). This is a spherical, flat-projected frame, not WGS84: at 30.75°
north its metre is 0.4 % longer northwards and 0.1 % shorter eastwards than a geodesic
one, so a leg lasts as long as its length *in this frame* says. Altitudes are centimetres
above the origin (the origin is taken as the vehicle's home, where it armed).
Our code, written from reading those functions (GPLv3: nothing copied).
"""

from __future__ import annotations

import numpy as np

#: AP_Math/definitions.h: metres per 1e-7 degree of latitude.
LATLON_TO_M = 0.011131884502145034


def longitude_scale(lat_e7: np.ndarray) -> np.ndarray:
    """``Location::longitude_scale``: cos(latitude), at least 0.01 (float32 cosf)."""
    lat = np.asarray(lat_e7, dtype=np.float64) * 1e-7
    scale = np.cos(np.radians(lat).astype(np.float32)).astype(np.float64)
    return np.maximum(scale, 0.01)


def diff_longitude(lon1_e7: np.ndarray, lon2_e7: np.ndarray) -> np.ndarray:
    """``Location::diff_longitude``: lon1 - lon2 in 1e-7 degrees, wrapped to +-180°."""
    d = np.asarray(lon1_e7, dtype=np.int64) - np.asarray(lon2_e7, dtype=np.int64)
    return np.where(
        d > 1_800_000_000, d - 3_600_000_000, np.where(d < -1_800_000_000, d + 3_600_000_000, d)
    )


def en_from_origin(
    lat_e7: np.ndarray, lon_e7: np.ndarray, origin_lat_e7: np.ndarray, origin_lon_e7: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(east, north) metres of points from an origin, as ArduPilot computes them
    (``Location::get_vector_xy_from_origin_NE``); arguments broadcast."""
    lat = np.asarray(lat_e7, dtype=np.int64)
    olat = np.asarray(origin_lat_e7, dtype=np.int64)
    north = (lat - olat) * LATLON_TO_M
    east = diff_longitude(lon_e7, origin_lon_e7) * LATLON_TO_M * longitude_scale((lat + olat) // 2)
    return east.astype(np.float64), north.astype(np.float64)


def offset_latlng(
    lat_e7: float, lon_e7: float, north_m: float, east_m: float
) -> tuple[float, float]:
    """``Location::offset_latlng``: the latitude and longitude (1e-7 degrees) ``north_m`` and
    ``east_m`` from a point, as ArduPilot reports where it is (its position is kept in the
    local frame; GLOBAL_POSITION_INT is the origin offset by it). Integer 1e-7 degrees there;
    kept fractional here so a fake vehicle's reported position is not quantised twice."""
    dlat = north_m / LATLON_TO_M
    scale = float(longitude_scale(np.asarray(lat_e7 + dlat / 2.0)))
    dlon = east_m / LATLON_TO_M / scale
    return lat_e7 + dlat, lon_e7 + dlon
