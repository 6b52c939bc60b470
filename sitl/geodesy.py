"""ENU -> WGS84 near a vehicle's home, fast enough for 1,000 vehicles' telemetry.

pymap3d does the geodesy; a scalar ``enu2geodetic`` call costs ~1 ms (numpy on scalars),
too slow at thousands of positions a second. So for each home we tabulate pymap3d's own
conversion as its second-order Taylor model (gradient and Hessian by central differences
of ``pymap3d.enu2geodetic``, all homes in one vectorised call per stencil point) and
evaluate that in plain Python. The third-order remainder is below 0.1 mm within 2 km of
home (tests check it against pymap3d).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d

_STEP_M = 50.0


@dataclass(frozen=True, slots=True)
class LocalGeodetic:
    """(lat deg, lon deg, alt m) = f0 + J.x + x'Hx/2 for ENU x near ``home``."""

    home: tuple[float, float, float]
    f0: tuple[float, float, float]
    jac: tuple[tuple[float, float, float], ...]  # [output][axis]
    hess: tuple[tuple[tuple[float, float, float], ...], ...]  # [output][axis][axis]

    def to_geodetic(self, e: float, n: float, u: float) -> tuple[float, float, float]:
        x = (e, n, u)
        out = []
        for k in range(3):
            j, h = self.jac[k], self.hess[k]
            lin = j[0] * e + j[1] * n + j[2] * u
            quad = 0.0
            for a in range(3):
                ha = h[a]
                quad += x[a] * (ha[0] * e + ha[1] * n + ha[2] * u)
            out.append(self.f0[k] + lin + 0.5 * quad)
        return out[0], out[1], out[2]


def local_models(homes: np.ndarray) -> list[LocalGeodetic]:
    """One LocalGeodetic per row (lat deg, lon deg, alt AMSL m) of ``homes``."""
    homes = np.atleast_2d(np.asarray(homes, dtype=float))
    lat0, lon0, h0 = homes[:, 0], homes[:, 1], homes[:, 2]
    n = len(homes)
    s = _STEP_M

    def f(e: float, nn: float, u: float) -> np.ndarray:
        lat, lon, alt = pymap3d.enu2geodetic(
            np.full(n, e), np.full(n, nn), np.full(n, u), lat0, lon0, h0
        )
        return np.stack([np.asarray(lat), np.asarray(lon), np.asarray(alt)], axis=1)  # (n, 3)

    f0 = f(0.0, 0.0, 0.0)
    unit = np.eye(3) * s
    plus = [f(*unit[a]) for a in range(3)]
    minus = [f(*(-unit[a])) for a in range(3)]
    jac = np.stack([(plus[a] - minus[a]) / (2 * s) for a in range(3)], axis=2)  # (n, 3, 3)
    hess = np.zeros((n, 3, 3, 3))
    for a in range(3):
        hess[:, :, a, a] = (plus[a] - 2 * f0 + minus[a]) / (s * s)
        for b in range(a + 1, 3):
            pp = f(*(unit[a] + unit[b]))
            pm = f(*(unit[a] - unit[b]))
            mp = f(*(-unit[a] + unit[b]))
            mm = f(*(-unit[a] - unit[b]))
            hab = (pp - pm - mp + mm) / (4 * s * s)
            hess[:, :, a, b] = hab
            hess[:, :, b, a] = hab
    models = []
    for i in range(n):
        models.append(
            LocalGeodetic(
                home=(float(lat0[i]), float(lon0[i]), float(h0[i])),
                f0=tuple(float(v) for v in f0[i]),  # type: ignore[arg-type]
                jac=tuple(tuple(float(v) for v in row) for row in jac[i]),
                hess=tuple(tuple(tuple(float(v) for v in row) for row in mat) for mat in hess[i]),
            )
        )
    return models


def to_enu(
    home: tuple[float, float, float], lat_deg: np.ndarray, lon_deg: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(east, north) metres from ``home`` (lat deg, lon deg, alt AMSL m) of points on
    home's altitude: one vectorised ``pymap3d.geodetic2enu`` call."""
    lat = np.asarray(lat_deg, dtype=float)
    lon = np.asarray(lon_deg, dtype=float)
    e, n, _ = pymap3d.geodetic2enu(lat, lon, np.full(lat.shape, home[2]), *home)
    return np.asarray(e, dtype=float), np.asarray(n, dtype=float)
