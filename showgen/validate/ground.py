"""Drones on the ground: who stands in (or climbs straight out of) their own slot column.

Exempt from the minimum altitude, and a pair of them from the separation check: they are at
least the launch grid spacing apart and cannot close in.
"""

from __future__ import annotations

import numpy as np

from ..model import Segment, Trajectories

#: A drone this close to z = 0 is on the ground.
GROUND_Z_M = 0.05
#: A drone this close horizontally to its slot is in the slot's column.
COLUMN_TOL_M = 0.01


class Ground:
    """Which drones are in their own launch/landing column, per takeoff/landing segment."""

    def __init__(self, traj: Trajectories) -> None:
        self.p = traj.positions
        k_count = len(traj.t)
        self.seg_of_key = np.full(k_count, -1, dtype=np.int64)
        self.segs: list[tuple[Segment, np.ndarray, np.ndarray]] = []
        for seg in traj.segments:
            if seg.kind not in ("takeoff", "landing"):
                continue
            k_ref = seg.k_start if seg.kind == "takeoff" else seg.k_end
            if not (0 <= seg.k_start <= seg.k_end < k_count):
                continue
            ref = np.asarray(self.p[:, k_ref], dtype=np.float64)
            grounded = np.abs(ref[:, 2]) <= GROUND_Z_M
            self.segs.append((seg, grounded, ref[:, :2]))
        # interval k (keyframes k, k+1) -> index into self.segs, or -1
        self.seg_of_interval = np.full(max(k_count - 1, 0), -1, dtype=np.int64)
        for idx, (seg, _, _) in enumerate(self.segs):
            self.seg_of_interval[seg.k_start : seg.k_end] = idx
            self.seg_of_key[seg.k_start : seg.k_end + 1] = idx

    def in_column(self, idx: int, k: int, rows: slice | np.ndarray = slice(None)) -> np.ndarray:
        _, grounded, xy = self.segs[idx]
        d = np.asarray(self.p[rows, k, :2], dtype=np.float64) - xy[rows]
        return grounded[rows] & ((d**2).sum(axis=-1) <= COLUMN_TOL_M**2)

    def interval_mask(self, k: int) -> np.ndarray | None:
        """(N,) bool: drones exempt over interval k, or None when no drone is."""
        if len(self.seg_of_interval) == 0:
            return None
        idx = int(self.seg_of_interval[k])
        if idx < 0:
            return None
        m = self.in_column(idx, k) & self.in_column(idx, k + 1)
        return m if m.any() else None

    def key_mask(self, k0: int, k1: int, rows: slice) -> np.ndarray:
        """(rows, k1-k0) bool: keyframes where a drone is exempt from the minimum altitude."""
        n = len(range(*rows.indices(self.p.shape[0])))
        out = np.zeros((n, k1 - k0), dtype=bool)
        for idx, (seg, _, _) in enumerate(self.segs):
            lo, hi = max(seg.k_start, k0), min(seg.k_end, k1 - 1)
            for k in range(lo, hi + 1):
                out[:, k - k0] |= self.in_column(idx, k, rows)
        return out
