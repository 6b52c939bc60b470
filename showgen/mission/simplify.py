"""Ramer–Douglas–Peucker simplification of 3-D polylines (show-frame metres)."""

from __future__ import annotations

import numpy as np


def segment_distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (m) of each point to the segment a–b (not the infinite line)."""
    ab = b - a
    n2 = float(ab @ ab)
    if n2 == 0.0:
        return np.linalg.norm(points - a, axis=1)
    s = np.clip((points - a) @ ab / n2, 0.0, 1.0)
    return np.linalg.norm(points - (a + np.outer(s, ab)), axis=1)


def rdp(points: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Indices (sorted, first and last included) of the points RDP keeps.

    Every dropped point lies within ``tolerance_m`` of the simplified polyline.
    """
    pts = np.asarray(points, dtype=np.float64)
    n = len(pts)
    if n <= 2:
        return np.arange(n)
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        d = segment_distances(pts[i + 1 : j], pts[i], pts[j])
        k = int(np.argmax(d))
        if d[k] > tolerance_m:
            m = i + 1 + k
            keep[m] = True
            stack.append((i, m))
            stack.append((m, j))
    return np.flatnonzero(keep)


def rdp_timed(points: np.ndarray, times: np.ndarray, tolerance_m: float) -> np.ndarray:
    """RDP on the synchronized distance: each dropped point lies within ``tolerance_m`` of
    where constant-speed motion between the kept points puts the drone at that point's time.

    Keeps the points where the planned speed changes, so that speed changes between
    waypoints can follow the planned timing, not only the planned shape.
    """
    pts = np.asarray(points, dtype=np.float64)
    ts = np.asarray(times, dtype=np.float64)
    n = len(pts)
    if n <= 2:
        return np.arange(n)
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        span = ts[j] - ts[i]
        f = (ts[i + 1 : j] - ts[i]) / span if span > 0 else np.zeros(j - i - 1)
        interp = pts[i] + np.outer(f, pts[j] - pts[i])
        d = np.linalg.norm(pts[i + 1 : j] - interp, axis=1)
        k = int(np.argmax(d))
        if d[k] > tolerance_m:
            m = i + 1 + k
            keep[m] = True
            stack.append((i, m))
            stack.append((m, j))
    return np.flatnonzero(keep)
