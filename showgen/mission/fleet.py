"""Every drone's mission at once: the per-drone builder of ``items`` run on the whole fleet.

``build_fleet`` makes, for every drone, the very items, timed path and refinement the
per-drone ``items._build_refined`` makes (``tests/test_mission_lanes.py`` compares them item
for item, field for field): the same rules in the same order, each applied to all the drones
it concerns at once. A drone's state (its autopilot clock, the speeds in force, its colour,
its last waypoint) is a row of an array; a branch of the per-drone code is a mask; a loop over
a drone's legs becomes a loop over leg positions shared by the fleet. The arithmetic is the
per-drone builder's, operation for operation (``lanes`` for the speed solves; ``math.hypot``
through ``map`` where the per-drone code calls it), so the floats are the same.

Items are recorded as columns (one row per item, drones interleaved in the order they were
made) and turned into ``MissionItem`` tuples once, for the best build of each drone.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import math
from dataclasses import dataclass, field

import numpy as np

from ..config import Show
from ..model import Choreography, MissionItem
from . import geodesy
from . import lanes as L
from .fleetfly import ItemColumns, _hypot2, _hypot3, _ranges, fly_missions, track_limit
from .kinematics import AXIS_EPS, CORNER_S, MIN_SPEED_MS, MIN_SPEED_Z_MS
from .simplify import rdp

# MAVLink numbers, as in items.py
FRAME_GLOBAL, FRAME_MISSION, FRAME_REL = 0, 2, 6
WP, RTL, LAND, TAKEOFF, DELAY = 16, 20, 21, 22, 93
SPEED, SERVO, SCRIPT = 178, 183, 217
G, CLIMB, DESC = 1, 2, 3
SCRIPT_MESSAGE_COLOR = 1
STILL_M = 1e-4
VERTICAL_M = 0.01
TIMING_TOLERANCE_FACTOR = 2.0
MIN_DELAY_SLACK_S = 0.5
HOP_S = {"ardupilot": 2.0, "px4": 1.0}
PX4_MIN_HOLD_S = 0.05
MAX_REFINE_ROUNDS = 8
REFINE_GAIN = 0.8
#: Run kinds.
TAKEOFF_RUN, FLY_RUN, LAND_RUN, SLOW_RUN = 0, 1, 2, 3


def f32(v: np.ndarray | float) -> np.ndarray:
    return np.asarray(v, dtype=np.float64).astype(np.float32).astype(np.float64)


# ---------------------------------------------------------------- runs of every drone


@dataclass
class Runs:
    """Every drone's rest-to-rest motions, section by section (rows sorted by drone, then
    section, then time): keyframes k0..k1 and kind (TAKEOFF_RUN, FLY_RUN, LAND_RUN, SLOW_RUN)."""

    drone: np.ndarray
    section: np.ndarray
    k0: np.ndarray
    k1: np.ndarray
    kind: np.ndarray
    sync_k: list[int]  # keyframe each section starts at (its NAV_DELAY)
    hops: dict[int, list[int]] = field(default_factory=dict)  # slow row -> hop keyframes


def _exact_hypot2_le(dx: np.ndarray, dy: np.ndarray, limit: float) -> np.ndarray:
    """math.hypot(dx, dy) <= limit, computed fast and exactly where it is close."""
    h = np.hypot(dx, dy)
    out = h <= limit
    near = np.abs(h - limit) <= 1e-12 * max(limit, 1e-300) + 1e-300
    if near.any():
        out[near] = _hypot2(dx[near], dy[near]) <= limit
    return out


def fleet_runs(show: Show, choreo: Choreography, sync_k: list[int]) -> Runs:
    """``items._runs`` and ``items._split_takeoff_landing`` for every drone and section."""
    traj = choreo.trajectories
    p = traj.positions
    t = traj.t
    n, k_count = p.shape[0], p.shape[1]
    bounds = [*sync_k, k_count - 1]
    if k_count > 1:
        step_m = np.linalg.norm(np.diff(p, axis=1), axis=2)  # (N, K-1)
        step = step_m > STILL_M
    else:
        step_m = np.zeros((n, 0))
        step = np.zeros((n, 0), dtype=bool)
    rows: list[tuple[np.ndarray, ...]] = []
    n_sec = len(sync_k)
    for m in range(n_sec):
        ka, kb = bounds[m], bounds[m + 1]
        if kb <= ka:
            d, r0, r1 = (np.zeros(0, np.int64),) * 3
        else:
            s = step[:, ka:kb]
            pad = np.zeros((n, 1), dtype=bool)
            edge = np.diff(np.concatenate([pad, s, pad], axis=1).astype(np.int8), axis=1)
            d0, c0 = np.nonzero(edge == 1)
            d1, c1 = np.nonzero(edge == -1)
            d, r0, r1 = d0, ka + c0, ka + c1
        kind = np.full(len(d), FLY_RUN)
        d, r0, r1, kind = _split_first(p, d, r0, r1, kind) if m == 0 else (d, r0, r1, kind)
        if m == n_sec - 1:
            landing_z = np.asarray(choreo.landing_positions, dtype=np.float64)[:, 2]
            d, r0, r1, kind = _split_last(p, d, r0, r1, kind, landing_z, k_count)
        rows.append((d, np.full(len(d), m), r0, r1, kind))
    drone, section, k0, k1, kind = (np.concatenate([r[c] for r in rows]) for c in range(5))
    order = np.lexsort((k0, section, drone))
    runs = Runs(drone[order], section[order], k0[order], k1[order], kind[order], list(sync_k))
    _mark_slow(show, t, p, runs, step_m)
    return runs


def _split_first(p, d, r0, r1, kind):
    """Takeoff: the vertical climb at the start of each drone's first run of section 0."""
    if len(d) == 0:
        return d, r0, r1, kind
    first = np.ones(len(d), dtype=bool)
    first[1:] = d[1:] != d[:-1]
    fi = np.flatnonzero(first)
    k_end = r0[fi].copy()
    alive = np.ones(len(fi), dtype=bool)
    xy0 = p[d[fi], r0[fi], :2]
    # walk up while the drone stays in its column and does not descend
    while alive.any():
        a = np.flatnonzero(alive)
        k = k_end[a]
        can = k < r1[fi[a]]
        a, k = a[can], k[can]
        alive[:] = False
        if len(a) == 0:
            break
        dd = d[fi[a]]
        nxt = p[dd, k + 1]
        ok = _exact_hypot2_le(nxt[:, 0] - xy0[a, 0], nxt[:, 1] - xy0[a, 1], VERTICAL_M) & (
            nxt[:, 2] >= p[dd, k, 2]
        )
        k_end[a[ok]] += 1
        alive[a[ok]] = True
    out_d, out0, out1, outk = [d], [r0.copy()], [r1.copy()], [kind.copy()]
    split = k_end > r0[fi]
    rows = fi[split]
    ke = k_end[split]
    # the takeoff run r0..ke; the rest (ke..r1) stays a fly run if it is not empty
    out0[0][rows] = ke
    keep = np.ones(len(d), dtype=bool)
    keep[rows[ke >= r1[rows]]] = False
    out_d.append(d[rows])
    out0.append(r0[rows])
    out1.append(ke)
    outk.append(np.full(len(rows), TAKEOFF_RUN))
    d2 = np.concatenate([out_d[0][keep], out_d[1]])
    a2 = np.concatenate([out0[0][keep], out0[1]])
    b2 = np.concatenate([out1[0][keep], out1[1]])
    k2 = np.concatenate([outk[0][keep], outk[1]])
    order = np.lexsort((a2, d2))
    return d2[order], a2[order], b2[order], k2[order]


def _split_last(p, d, r0, r1, kind, ground_z, k_count):
    """Landing: the vertical descent at the end of each drone's last run of the last section
    (or a landing where the plan ends, for a drone that ends in the air)."""
    n = p.shape[0]
    last = np.ones(len(d), dtype=bool)
    if len(d):
        last[:-1] = d[1:] != d[:-1]
    li = np.flatnonzero(last)
    has = np.zeros(n, dtype=bool)
    has[d[li]] = True
    keep = np.ones(len(d), dtype=bool)
    add_d, add0, add1, addk = [], [], [], []
    if len(li):
        dd, a, b, kk = d[li], r0[li], r1[li], kind[li]
        on_ground = (kk == FLY_RUN) & (np.abs(p[dd, b, 2] - ground_z[dd]) <= 0.05)
        g = np.flatnonzero(on_ground)
        k = b[g].copy()
        alive = np.ones(len(g), dtype=bool)
        end_xy = p[dd[g], b[g], :2]
        while alive.any():
            ai = np.flatnonzero(alive)
            kc = k[ai]
            can = kc > a[g[ai]]
            ai, kc = ai[can], kc[can]
            alive[:] = False
            if len(ai) == 0:
                break
            prv = p[dd[g[ai]], kc - 1]
            ok = _exact_hypot2_le(
                prv[:, 0] - end_xy[ai, 0], prv[:, 1] - end_xy[ai, 1], VERTICAL_M
            ) & (prv[:, 2] >= p[dd[g[ai]], kc, 2])
            k[ai[ok]] -= 1
            alive[ai[ok]] = True
        k = np.where(k == b[g], b[g] - 1, k)  # no vertical tail: the last stretch down lands
        rows = li[g]
        head = k > a[g]
        r1 = r1.copy()
        r1[rows[head]] = k[head]
        keep[rows[~head]] = False
        add_d.append(dd[g])
        add0.append(k)
        add1.append(b[g])
        addk.append(np.full(len(g), LAND_RUN))
        # drones whose last run is not a landing: land where the plan ends
        air = ~on_ground & (kk != LAND_RUN)
        add_d.append(dd[air])
        add0.append(np.full(int(air.sum()), k_count - 1))
        add1.append(np.full(int(air.sum()), k_count - 1))
        addk.append(np.full(int(air.sum()), LAND_RUN))
    none = np.flatnonzero(~has)
    add_d.append(none)
    add0.append(np.full(len(none), k_count - 1))
    add1.append(np.full(len(none), k_count - 1))
    addk.append(np.full(len(none), LAND_RUN))
    d2 = np.concatenate([d[keep], *add_d])
    a2 = np.concatenate([r0[keep], *add0])
    b2 = np.concatenate([r1[keep], *add1])
    k2 = np.concatenate([kind[keep], *addk])
    # order within a drone: by start, a landing after the run it follows
    order = np.lexsort((k2 == LAND_RUN, a2, d2))
    return d2[order], a2[order], b2[order], k2[order]


def _mark_slow(show: Show, t: np.ndarray, p: np.ndarray, runs: Runs, step_m: np.ndarray) -> None:
    """``items._is_slow`` for every fly run (``step_m``: each drone's keyframe-to-keyframe
    distances, the norms ``_is_slow`` sums); slow runs get their hop keyframes."""
    from .kinematics import track_limit as track_limit_1

    px4 = show.mission.dialect == "px4"
    m = show.mission
    sample = float(t[1] - t[0]) if len(t) > 1 else 1.0
    rows = np.flatnonzero(runs.kind == FLY_RUN)
    if len(rows) == 0:
        return
    i, k0, k1 = runs.drone[rows], runs.k0[rows], runs.k1[rows]
    chord = p[i, k1] - p[i, k0]
    n = _hypot3(chord)
    duration = t[k1] - t[k0]
    ok = (n > 1e-6) & (duration > 0)
    rows, i, k0, k1, chord, n, duration = (a[ok] for a in (rows, i, k0, k1, chord, n, duration))
    d = chord / n[:, None]
    h = _hypot2(d[:, 0], d[:, 1])
    z = d[:, 2]
    v_min = _min_track_speed(h, z, not px4)
    # the path length as _is_slow sums it (numpy's pairwise sum of the same norms)
    length = np.fromiter(
        (
            step_m[a, b:c].sum()
            for a, b, c in zip(i.tolist(), k0.tolist(), k1.tolist(), strict=True)
        ),
        dtype=np.float64,
        count=len(rows),
    )
    slow = length / duration < v_min
    for j in np.flatnonzero(slow):
        r = int(rows[j])
        runs.kind[r] = SLOW_RUN
        # items._hop_and_hold's hop keyframes
        v_plan = float(length[j] / duration[j])
        vm = float(v_min[j])
        acc = track_limit_1(
            float(h[j]), float(z[j]), m.wp_accel_ms2, m.wp_accel_z_ms2, m.wp_accel_z_ms2
        )
        d_min = (vm / acc) / max(1.0 / v_plan - 1.0 / vm, 1e-9)
        hop_s = max(HOP_S[m.dialect], 1.5 * d_min / v_plan)
        step = max(1, round(hop_s / sample))
        ks = list(range(int(k0[j]), int(k1[j]), step)) + [int(k1[j])]
        if len(ks) > 2 and ks[-1] - ks[-2] < step / 2:
            ks.pop(-2)
        runs.hops[r] = ks


# ---------------------------------------------------------------- vertices (RDP)


def _rdp_timed_lanes(pts: np.ndarray, ts: np.ndarray, tol: float) -> np.ndarray:
    """``simplify.rdp_timed`` on G polylines of n points at once: (G, n) keep mask.

    RDP's result does not depend on the order the intervals are split in, so every open
    interval of every polyline is split at once; distances as rdp_timed computes them.
    """
    g, n = pts.shape[0], pts.shape[1]
    keep = np.zeros((g, n), dtype=bool)
    keep[:, 0] = keep[:, -1] = True
    if n <= 2:
        keep[:] = True
        return keep
    open_ = np.ones((g, n), dtype=bool)  # interval starting at a kept point still to split
    idx = np.arange(n)
    while True:
        # each point's enclosing kept points
        left = np.where(keep, idx, -1)
        np.maximum.accumulate(left, axis=1, out=left)
        left_ex = np.empty_like(left)
        left_ex[:, 0] = 0
        left_ex[:, 1:] = left[:, :-1]
        right = np.where(keep, idx, n)
        right = np.minimum.accumulate(right[:, ::-1], axis=1)[:, ::-1]
        interior = ~keep
        rr, cc = np.nonzero(interior & open_[rr_all(g, n), left_ex])
        if len(rr) == 0:
            break
        i, j = left_ex[rr, cc], right[rr, cc]
        span = ts[j] - ts[i]
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where(span > 0, (ts[cc] - ts[i]) / np.where(span > 0, span, 1.0), 0.0)
        a = pts[rr, i]
        interp = a + f[:, None] * (pts[rr, j] - a)
        diff = pts[rr, cc] - interp
        dist = np.sqrt(
            (diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1]) + diff[:, 2] * diff[:, 2]
        )
        # the first farthest point of each interval (rows are in interval order)
        key = rr * n + i
        starts = np.flatnonzero(np.concatenate([[True], key[1:] != key[:-1]]))
        seg_max = np.maximum.reduceat(dist, starts)
        lens = np.diff(np.concatenate([starts, [len(key)]]))
        hit = dist == np.repeat(seg_max, lens)
        pos = np.where(hit, np.arange(len(key)), len(key))
        first = np.minimum.reduceat(pos, starts)
        split = seg_max > tol
        open_[rr[starts[~split]], i[starts[~split]]] = False
        if not split.any():
            break
        w = first[split]
        keep[rr[w], cc[w]] = True
    return keep


def rr_all(g: int, n: int) -> np.ndarray:
    return np.arange(g)[:, None].repeat(n, axis=1)


def _straight_enough(pts: np.ndarray, tol: float) -> np.ndarray:
    """(G,) True where every point of a polyline is so close to its chord that RDP in space
    keeps only the ends, whatever the last bits of its arithmetic."""
    a = pts[:, :1]
    ab = pts[:, -1:] - a
    n2 = (ab * ab).sum(axis=2)
    ap = pts - a
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.clip(np.where(n2 > 0, (ap * ab).sum(axis=2) / np.where(n2 > 0, n2, 1.0), 0.0), 0, 1)
    c = ap - s[..., None] * ab
    dist = np.sqrt((c * c).sum(axis=2))
    return dist.max(axis=1) < tol * (1 - 1e-9) - 1e-12


def fleet_vertices(t: np.ndarray, p: np.ndarray, runs: Runs, rows: np.ndarray, tol: float):
    """``items._vertices`` for fly runs ``rows``: (row, keyframe) pairs sorted."""
    out_r: list[np.ndarray] = []
    out_k: list[np.ndarray] = []
    if len(rows) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    k0, k1 = runs.k0[rows], runs.k1[rows]
    keys = np.stack([k0, k1], axis=1)
    uniq, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.ravel()
    for u_i, (a, b) in enumerate(uniq):
        sel = rows[inv == u_i]
        pts = p[runs.drone[sel], a : b + 1]
        ts = t[a : b + 1]
        timing = _rdp_timed_lanes(pts, ts, TIMING_TOLERANCE_FACTOR * tol)
        straight = _straight_enough(pts, tol)
        shape = np.zeros_like(timing)
        shape[:, 0] = shape[:, -1] = True
        for g in np.flatnonzero(~straight):
            shape[g] = False
            shape[g, rdp(pts[g], tol)] = True
        keep = timing | shape
        rr, cc = np.nonzero(keep)
        out_r.append(sel[rr])
        out_k.append(a + cc)
    r = np.concatenate(out_r)
    k = np.concatenate(out_k)
    order = np.lexsort((k, r))
    return r[order], k[order]


# ---------------------------------------------------------------- items as columns


class _Items:
    """Items of G drones as columns, in the order they are made; patches for holds."""

    def __init__(self, g: int) -> None:
        self.g = g
        self.cols: list[tuple[np.ndarray, ...]] = []
        self.next_row = 0
        self.count = np.zeros(g, dtype=np.int64)
        self.last_wp = np.full(g, -1, dtype=np.int64)
        self.patch_rows: list[np.ndarray] = []
        self.patch_vals: list[np.ndarray] = []
        self.path: list[tuple[np.ndarray, ...]] = []
        self.path_row = 0

    def add(self, lanes, frame, command, p, x=0, y=0, z=0.0, enu=None) -> None:
        lanes = np.asarray(lanes, dtype=np.int64)
        m = len(lanes)
        if m == 0:
            return
        rows = np.arange(self.next_row, self.next_row + m)
        self.next_row += m

        def col(v, dtype=np.float64):
            return np.broadcast_to(np.asarray(v, dtype=dtype), (m,)).copy()

        e = np.full((m, 3), np.nan) if enu is None else np.asarray(enu, dtype=np.float64)
        self.cols.append(
            (
                lanes,
                rows,
                col(frame, np.int64),
                col(command, np.int64),
                f32(col(p[0])),
                f32(col(p[1])),
                f32(col(p[2])),
                f32(col(p[3])),
                col(x, np.int64),
                col(y, np.int64),
                f32(col(z)),
                e,
            )
        )
        self.count[lanes] += 1
        if command == WP:
            self.last_wp[lanes] = rows

    def patch_hold(self, lanes: np.ndarray, held: np.ndarray) -> None:
        self.patch_rows.append(self.last_wp[lanes].copy())
        self.patch_vals.append(np.asarray(held, dtype=np.float64))

    def add_path(self, lanes: np.ndarray, t: np.ndarray, p: np.ndarray) -> None:
        m = len(lanes)
        if m == 0:
            return
        rows = np.arange(self.path_row, self.path_row + m)
        self.path_row += m
        self.path.append((np.asarray(lanes), rows, np.asarray(t, float), np.asarray(p, float)))

    def columns(self) -> tuple[np.ndarray, ...]:
        """(lane, frame, command, p1, p2, p3, p4, x, y, z, enu) sorted by lane, in order."""
        parts = [np.concatenate([c[j] for c in self.cols]) for j in range(12)]
        lanes, rows = parts[0], parts[1]
        p1 = parts[4]
        if self.patch_rows:
            # in the order they were made: a later hold on the same waypoint wins
            at = np.empty(self.next_row, dtype=np.int64)
            at[rows] = np.arange(len(rows))
            for pr, pv in zip(self.patch_rows, self.patch_vals, strict=True):
                p1[at[pr]] = pv
        order = np.lexsort((rows, lanes))
        return tuple(a[order] for a in [parts[0], *parts[2:]])

    def paths(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        lanes = np.concatenate([c[0] for c in self.path])
        rows = np.concatenate([c[1] for c in self.path])
        ts = np.concatenate([c[2] for c in self.path])
        ps = np.concatenate([c[3] for c in self.path])
        order = np.lexsort((rows, lanes))
        return lanes[order], ts[order], ps[order]


# ---------------------------------------------------------------- one build of G drones


class _Fleet:
    """The state of G drones' builders (items._Builder, one row per drone)."""

    def __init__(self, show: Show, choreo: Choreography, geo, ids: np.ndarray) -> None:
        self.show = show
        self.px4 = show.mission.dialect == "px4"
        self.ids = ids
        g = len(ids)
        self.g = g
        self.t = choreo.trajectories.t
        self.colors = choreo.trajectories.colors
        self.geo = geo
        self.home_enu = geo.home_enu[ids]
        self.items = _Items(g)
        self.clock = np.full(g, -math.inf)
        self.xy = np.zeros(g)
        self.up = np.zeros(g)
        self.down = np.zeros(g)
        self.color = np.full((g, 3), -1, dtype=np.int64)
        self.path_last = self.home_enu.copy()
        self.min_slack = np.full(g, math.inf)
        self.skipped = np.zeros(g, dtype=np.int64)
        self.last_k = np.zeros(g, dtype=np.int64)
        lim = show.limits
        self.max_h, self.max_v = lim.max_speed_h_ms, lim.max_speed_v_ms
        self.acc_xy, self.acc_z = show.mission.wp_accel_ms2, show.mission.wp_accel_z_ms2

    # -- speeds
    def set_speed(self, lanes: np.ndarray, kind: np.ndarray | int, value: np.ndarray) -> None:
        lanes = np.asarray(lanes, dtype=np.int64)
        if len(lanes) == 0:
            return
        kind = np.broadcast_to(np.asarray(kind, dtype=np.int64), lanes.shape)
        v = f32(np.broadcast_to(np.asarray(value, dtype=np.float64), lanes.shape))
        cur = np.where(
            kind == G, self.xy[lanes], np.where(kind == CLIMB, self.up[lanes], self.down[lanes])
        )
        emit = v != cur
        if self.px4:
            emit &= kind == G
        e = lanes[emit]
        ek, ev = kind[emit], v[emit]
        self.items.add(e, FRAME_MISSION, SPEED, (ek.astype(np.float64), ev, -1.0, 0.0))
        self.xy[e[ek == G]] = ev[ek == G]
        self.up[e[ek == CLIMB]] = ev[ek == CLIMB]
        self.down[e[ek == DESC]] = ev[ek == DESC]

    def command_track_speed(self, lanes, v, h, z) -> np.ndarray:
        need_xy, need_z = v * h, v * np.abs(z)
        if self.px4:
            m = h > AXIS_EPS
            self.set_speed(lanes[m], G, np.maximum(need_xy[m], MIN_SPEED_MS))
            return track_limit(h, z, self.xy[lanes], self.up[lanes], self.down[lanes])
        zpos = z > 0
        z_kind = np.where(zpos, CLIMB, DESC)
        z_cur = np.where(zpos, self.up[lanes], self.down[lanes])
        has_xy, has_z = h > AXIS_EPS, np.abs(z) > AXIS_EPS
        br1 = has_xy & (need_xy >= MIN_SPEED_MS)
        br2 = ~br1 & has_z
        br3 = ~br1 & ~br2
        # the first speed item of each branch, then the second
        kind_a = np.where(br1, G, np.where(br2, z_kind, G))
        val_a = np.where(
            br1, need_xy, np.where(br2, np.maximum(need_z, MIN_SPEED_Z_MS), MIN_SPEED_MS)
        )
        self.set_speed(lanes, kind_a, val_a)
        del br3
        sec1 = br1 & has_z & (z_cur < need_z)
        sec2 = br2 & has_xy & (self.xy[lanes] < need_xy)
        sec = sec1 | sec2
        kind_b = np.where(sec1, z_kind, G)
        val_b = np.where(sec1, need_z, np.maximum(need_xy, MIN_SPEED_MS))
        self.set_speed(lanes[sec], kind_b[sec], val_b[sec])
        return track_limit(h, z, self.xy[lanes], self.up[lanes], self.down[lanes])

    # -- lights
    def lights(self, lanes: np.ndarray, k: np.ndarray | int) -> None:
        mode = self.show.mission.lights
        if mode.mode == "off" or len(lanes) == 0:
            return
        k = np.broadcast_to(np.asarray(k, dtype=np.int64), lanes.shape)
        c = self.colors[self.ids[lanes], k].astype(np.int64)
        changed = (c != self.color[lanes]).any(axis=1)
        ln, c = lanes[changed], c[changed]
        if mode.mode == "servo":
            span = mode.pwm_max - mode.pwm_min
            old = self.color[ln]
            for ch in range(3):
                m = c[:, ch] != old[:, ch]
                pwm = mode.pwm_min + np.rint(span * c[m, ch] / 255.0)
                self.items.add(
                    ln[m], FRAME_MISSION, SERVO, (float(mode.servo_channels[ch]), pwm, 0.0, 0.0)
                )
        else:
            self.items.add(
                ln,
                FRAME_MISSION,
                SCRIPT,
                (float(SCRIPT_MESSAGE_COLOR), c[:, 0], c[:, 1], c[:, 2]),
            )
        self.color[ln] = c

    # -- holds
    def held(self, hold_s: np.ndarray) -> np.ndarray:
        if self.px4:
            return np.where(hold_s <= 0, 0.0, f32(hold_s))
        return np.where(hold_s <= 0, 0.0, np.floor(f32(hold_s)))

    def stop_until(self, lanes: np.ndarray, until: np.ndarray) -> None:
        if len(lanes) == 0:
            return
        wait = until - self.clock[lanes]
        if self.px4:
            held = f32(np.maximum(wait, PX4_MIN_HOLD_S))
            hl = lanes
        else:
            held = np.where(wait > 0, np.floor(f32(wait)), 0.0)
            short = held < 1.0
            self.items.add(lanes[short], FRAME_MISSION, DELAY, (0.0, -1.0, -1.0, -1.0))
            hl, held = lanes[~short], held[~short]
        if len(hl) == 0:
            return
        self.items.patch_hold(hl, held)
        self.clock[hl] = self.clock[hl] + held
        self.items.add_path(hl, self.clock[hl], self.path_last[hl])

    def hold_here(self, lanes: np.ndarray, until: np.ndarray) -> None:
        if len(lanes) == 0:
            return
        k = self.last_k[lanes]
        dr = self.ids[lanes]
        spot = self.geo.qe[dr, k]
        diff = spot - self.path_last[lanes]
        step = _hypot3(diff)
        mv = step > 1e-6
        if mv.any():
            d = diff[mv] / step[mv, None]
            h = _hypot2(d[:, 0], d[:, 1])
            z = d[:, 2]
            ml = lanes[mv]
            v = track_limit(h, z, self.xy[ml], self.up[ml], self.down[ml])
            a = track_limit(h, z, self.acc_xy, self.acc_z, self.acc_z)
            self.clock[ml] = self.clock[ml] + L.leg_time(0.0, v, step[mv], a, 0.0)
        held = self.held(until - self.clock[lanes])
        self.items.add(
            lanes,
            FRAME_REL,
            WP,
            (held, self.show.mission.acceptance_radius_m, 0.0, math.nan),
            self.geo.qx[dr, k],
            self.geo.qy[dr, k],
            self.geo.qz[dr, k],
            spot,
        )
        self.clock[lanes] = self.clock[lanes] + held
        self.items.add_path(lanes, self.clock[lanes], spot)
        self.path_last[lanes] = spot

    # -- vertical moves, takeoff, landing
    def climb_or_descend(self, lanes, start_z, z_end, t_end) -> np.ndarray:
        dz = z_end - start_z
        length = np.abs(dz)
        out = np.zeros(len(lanes))
        mv = length > 1e-6
        if not mv.any():
            return out
        ml = lanes[mv]
        up = dz[mv] > 0
        acc = self.acc_z
        v = L.solve_speed(
            0.0, t_end[mv] - self.clock[ml], length[mv], acc, 0.0, self.max_v, MIN_SPEED_Z_MS
        )
        if not self.px4:
            self.set_speed(ml, np.where(up, CLIMB, DESC), np.maximum(v, MIN_SPEED_Z_MS))
        v_act = np.where(up, self.up[ml], self.down[ml])
        out[mv] = L.leg_time(0.0, v_act, length[mv], acc, 0.0)
        return out

    def takeoff(self, lanes: np.ndarray, k1: np.ndarray) -> None:
        dr = self.ids[lanes]
        x, y, z = self.geo.qx[dr, k1], self.geo.qy[dr, k1], self.geo.qz[dr, k1]
        start = self.path_last[lanes].copy()
        z_end = self.home_enu[lanes, 2] + z
        self.clock[lanes] = self.clock[lanes] + self.climb_or_descend(
            lanes, start[:, 2], z_end, self.t[k1]
        )
        self.items.add(
            lanes, FRAME_REL, TAKEOFF, (0.0, 0.0, 0.0, math.nan), x, y, z, self.geo.qe[dr, k1]
        )
        end = start.copy()
        end[:, 2] = z_end
        self.items.add_path(lanes, self.clock[lanes], end)
        self.path_last[lanes] = end
        self.last_k[lanes] = k1

    def land(self, lanes: np.ndarray, k1: np.ndarray, rtl: bool) -> None:
        dr = self.ids[lanes]
        spot = self.home_enu[lanes].copy() if rtl else self.geo.qe[dr, k1].copy()
        start = self.path_last[lanes]
        above = spot.copy()
        above[:, 2] = start[:, 2]
        diff = above - start
        across = _hypot3(diff)
        mv = across > 1e-6
        if mv.any():
            d = diff[mv] / across[mv, None]
            h = _hypot2(d[:, 0], d[:, 1])
            zz = d[:, 2]
            ml = lanes[mv]
            v = track_limit(h, zz, self.xy[ml], self.up[ml], self.down[ml])
            a = track_limit(h, zz, self.acc_xy, self.acc_z, self.acc_z)
            self.clock[ml] = self.clock[ml] + L.leg_time(0.0, v, across[mv], a, 0.0)
        self.clock[lanes] = self.clock[lanes] + self.climb_or_descend(
            lanes, above[:, 2], spot[:, 2], self.t[k1]
        )
        if rtl:
            self.items.add(lanes, FRAME_MISSION, RTL, (0.0, 0.0, 0.0, 0.0))
        else:
            self.items.add(
                lanes,
                FRAME_REL,
                LAND,
                (0.0, 0.0, 0.0, math.nan),
                self.geo.qx[dr, k1],
                self.geo.qy[dr, k1],
                self.geo.qz[dr, k1],
                spot,
            )
        self.items.add_path(lanes, self.clock[lanes], spot)
        self.path_last[lanes] = spot

    # -- legs through waypoints
    def fly_legs(self, lanes: np.ndarray, ks: np.ndarray, n_legs: np.ndarray) -> None:
        """items._fly_legs for every lane: keyframes ks[l, 1 : n_legs[l] + 1]."""
        if len(lanes) == 0:
            return
        lim_h, lim_v = self.max_h, self.max_v
        jmax = int(n_legs.max())
        dr = self.ids[lanes]
        valid = np.arange(jmax)[None, :] < n_legs[:, None]
        kk = np.where(valid, ks[:, 1 : jmax + 1], ks[:, :1])
        q = np.empty((len(lanes), jmax + 1, 3))
        q[:, 0] = self.path_last[lanes]
        q[:, 1:] = self.geo.qe[dr[:, None], kk]
        seg = np.diff(q, axis=1)
        lengths = np.sqrt(
            (seg[..., 0] * seg[..., 0] + seg[..., 1] * seg[..., 1]) + seg[..., 2] * seg[..., 2]
        )
        keep = (lengths > 1e-6) & valid
        with np.errstate(divide="ignore", invalid="ignore"):
            dirs = np.where(keep[..., None], seg / np.where(keep, lengths, 1.0)[..., None], 0.0)
        fl = valid.ravel()
        h = np.zeros(valid.shape)
        h.ravel()[fl] = _hypot2(dirs[..., 0].ravel()[fl], dirs[..., 1].ravel()[fl])
        zz = dirs[..., 2]
        accels = track_limit(h, zz, self.acc_xy, self.acc_z, self.acc_z)
        # junction caps (the next leg's limit and the turn), then braking ends backwards
        caps = np.zeros(valid.shape)
        has_next = np.arange(jmax)[None, :] < (n_legs - 1)[:, None]
        if jmax > 1:
            nb = has_next[:, :-1]
            bh, bz = h[:, 1:][nb], zz[:, 1:][nb]
            cap = track_limit(bh, bz, lim_h, lim_v, lim_v)
            jump = _hypot3(dirs[:, 1:][nb] - dirs[:, :-1][nb])
            turn = jump > 1e-9
            with np.errstate(divide="ignore"):
                cap = np.where(
                    turn, np.minimum(cap, (CORNER_S * self.acc_xy) / np.where(turn, jump, 1.0)), cap
                )
            cc = caps[:, :-1]
            cc[nb] = cap * cap
            caps[:, :-1] = cc
        b_end = np.zeros(valid.shape)
        with np.errstate(invalid="ignore"):
            for j in range(jmax - 2, -1, -1):
                m = has_next[:, j]
                reach = b_end[m, j + 1] + 2.0 * accels[m, j + 1] * lengths[m, j + 1]
                b_end[m, j] = np.minimum(reach, caps[m, j])
        u = np.zeros(len(lanes))
        radius = self.show.mission.acceptance_radius_m
        for j in range(jmax):
            a = np.flatnonzero(valid[:, j])
            la = lanes[a]
            k_target = kk[a, j]
            kp = a[keep[a, j]]
            if len(kp):
                lk = lanes[kp]
                hj, zj = h[kp, j], zz[kp, j]
                target = self.t[kk[kp, j]] - self.clock[lk]
                v_max = track_limit(hj, zj, lim_h, lim_v, lim_v)
                v_min = _min_track_speed(hj, zj, not self.px4)
                v = L.solve_speed(
                    u[kp], target, lengths[kp, j], accels[kp, j], b_end[kp, j], v_max, v_min
                )
                v_act = self.command_track_speed(lk, v, hj, zj)
                be = b_end[kp, j]
                if j + 1 < jmax:
                    # the corner ahead, planned with the speeds this leg flies (items._fly_legs)
                    nx = has_next[kp, j]
                    cap = track_limit(
                        h[kp, j + 1], zz[kp, j + 1], self.xy[lk], self.up[lk], self.down[lk]
                    )
                    be = np.where(nx, np.minimum(be, cap * cap), be)
                _, _, _, dt_leg, u_out = L.leg_profile(
                    u[kp], v_act, lengths[kp, j], accels[kp, j], be
                )
                u[kp] = u_out
                self.clock[lk] = self.clock[lk] + dt_leg
            dra = dr[a]
            self.items.add(
                la,
                FRAME_REL,
                WP,
                (0.0, radius, 0.0, math.nan),
                self.geo.qx[dra, k_target],
                self.geo.qy[dra, k_target],
                self.geo.qz[dra, k_target],
                q[a, j + 1],
            )
            self.items.add_path(la, self.clock[la], q[a, j + 1])
            self.path_last[la] = q[a, j + 1]
            self.last_k[la] = k_target
            self.lights(la, k_target)


def _min_track_speed(h: np.ndarray, z: np.ndarray, vertical_pacing: bool) -> np.ndarray:
    best = np.full(h.shape, np.inf)
    with np.errstate(divide="ignore"):
        m = h > AXIS_EPS
        best[m] = MIN_SPEED_MS / h[m]
        if vertical_pacing:
            m = np.abs(z) > AXIS_EPS
            best[m] = np.minimum(best[m], MIN_SPEED_Z_MS / np.abs(z[m]))
    return best


def _utc_hms_lookup(show: Show, values: np.ndarray) -> np.ndarray:
    """items._utc_hms for each value (few distinct ones): (M, 3) float."""
    out = np.empty((len(values), 3))
    cache: dict[float, tuple[int, int, int]] = {}
    for i, v in enumerate(values.tolist()):
        hms = cache.get(v)
        if hms is None:
            when = show.timing.start_utc + dt.timedelta(seconds=round(v))
            hms = (when.hour, when.minute, when.second)
            cache[v] = hms
        out[i] = hms
    return out


@dataclass
class Build:
    """One build of some drones: their items as columns, timed paths, fly-run vertices."""

    ids: np.ndarray  # (G,) drone indices
    cols: tuple[np.ndarray, ...]  # from _Items.columns
    item_start: np.ndarray  # (G + 1,)
    path: tuple[np.ndarray, np.ndarray, np.ndarray]
    path_start: np.ndarray
    fly_rows: np.ndarray  # run rows (into Runs) whose vertices the drones flew
    vert_run: np.ndarray  # (V,) run row of each vertex (sorted by row, then keyframe)
    vert_k: np.ndarray
    count: np.ndarray  # items per drone
    #: the absolute NAV_DELAYs its flight reaches: (lane, item seq, seconds to spare)
    delays: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


def build_lanes(
    show: Show,
    choreo: Choreography,
    geo,
    runs: Runs,
    ids: np.ndarray,
    vert_run: np.ndarray,
    vert_k: np.ndarray,
) -> Build:
    """``items._build_drone`` for drones ``ids`` (sorted), fly-run vertices given."""
    fl = _Fleet(show, choreo, geo, ids)
    g = len(ids)
    lanes_all = np.arange(g)
    t = fl.t
    lim = show.limits
    px4 = fl.px4
    if not px4:
        fl.items.add(
            lanes_all,
            FRAME_GLOBAL,
            WP,
            (0.0, 0.0, 0.0, 0.0),
            geo.hx[ids],
            geo.hy[ids],
            geo.home_amsl[ids],
            fl.home_enu,
        )
    fl.set_speed(lanes_all, G, np.full(g, lim.max_speed_h_ms))
    if not px4:
        fl.set_speed(lanes_all, CLIMB, np.full(g, lim.max_speed_v_ms))
        fl.set_speed(lanes_all, DESC, np.full(g, lim.max_speed_v_ms))
    else:
        fl.up[:] = geodesy.f32(lim.max_speed_v_ms)
        fl.down[:] = geodesy.f32(lim.max_speed_v_ms)
    fl.lights(lanes_all, 0)
    fl.items.add_path(lanes_all, np.zeros(g), fl.home_enu)

    # the runs of these drones: rows of `runs` grouped by (drone, section)
    lane_of_drone = np.full(int(runs.drone.max()) + 1 if len(runs.drone) else 0, -1)
    lane_of_drone[ids] = lanes_all
    sel = np.flatnonzero(np.isin(runs.drone, ids))
    r_lane = lane_of_drone[runs.drone[sel]]
    r_sec = runs.section[sel]
    n_sec = len(runs.sync_k)
    # position of each run within its (drone, section)
    key = r_lane * n_sec + r_sec
    grp_first = np.searchsorted(key, key, side="left")
    r_pos = np.arange(len(sel)) - grp_first
    n_in = np.bincount(key, minlength=g * n_sec).reshape(g, n_sec)
    first_row = np.full((g, n_sec), -1, dtype=np.int64)
    first_row[r_lane[r_pos == 0], r_sec[r_pos == 0]] = sel[r_pos == 0]
    # vertices of each fly run row
    v_first = np.searchsorted(vert_run, sel, side="left")
    v_last = np.searchsorted(vert_run, sel, side="right")
    rtl = show.mission.end == "rtl"
    fly_rows: list[np.ndarray] = []

    for m in range(n_sec):
        ka = runs.sync_k[m]
        t_sync = float(t[ka])
        has_runs = n_in[:, m] > 0
        fr = first_row[:, m]
        first_start = np.where(has_runs, t[runs.k0[np.maximum(fr, 0)]], t_sync)
        if px4:
            if m == 0:
                fl.clock[:] = 0.0
        else:
            wait_to = np.where(has_runs, np.floor(first_start + 1e-6), t_sync)
            slack = wait_to - fl.clock
            if m > 0:
                fl.min_slack = np.minimum(fl.min_slack, slack)
            ok = (slack >= MIN_DELAY_SLACK_S - 1e-6) if m > 0 else np.ones(g, dtype=bool)
            on = lanes_all[ok]
            hms = _utc_hms_lookup(show, wait_to[ok])
            fl.items.add(on, FRAME_MISSION, DELAY, (-1.0, hms[:, 0], hms[:, 1], hms[:, 2]))
            fl.clock[on] = wait_to[ok]
            off = lanes_all[~ok]
            fl.items.add(off, FRAME_MISSION, DELAY, (0.0, -1.0, -1.0, -1.0))
            fl.skipped[off] += 1
            fl.lights(lanes_all, ka)
        for r_i in range(int(n_in[:, m].max()) if g else 0):
            here = np.flatnonzero(n_in[:, m] > r_i)
            rows = first_row[here, m] + r_i
            kind = runs.kind[rows]
            k1 = runs.k1[rows]
            # the start of what comes next, if the vehicle must stop until then
            nxt = np.full(len(here), np.nan)
            more = n_in[here, m] > r_i + 1
            nxt[more] = t[runs.k0[rows[more] + 1]]
            if px4 and m + 1 < n_sec:
                last = ~more
                nr = first_row[here[last], m + 1]
                nxt_last = np.where(nr >= 0, t[runs.k0[np.maximum(nr, 0)]], t[runs.sync_k[m + 1]])
                nxt[last] = nxt_last
            has_nxt = ~np.isnan(nxt)
            # takeoff
            tk = kind == TAKEOFF_RUN
            if tk.any():
                ln = here[tk]
                fl.takeoff(ln, k1[tk])
                fl.lights(ln, k1[tk])
                _pause(fl, ln, nxt[tk], has_nxt[tk])
            ld = kind == LAND_RUN
            if ld.any():
                ln = here[ld]
                fl.land(ln, k1[ld], rtl)
                _pause(fl, ln, nxt[ld], has_nxt[ld])
            sl = np.flatnonzero(kind == SLOW_RUN)
            if len(sl):
                hop_lists = [runs.hops[int(r)] for r in rows[sl]]
                n_hops = max(len(h) - 1 for h in hop_lists)
                for q_i in range(n_hops):
                    act = np.array([len(h) - 1 > q_i for h in hop_lists])
                    ln = here[sl[act]]
                    pairs = np.array(
                        [h[q_i : q_i + 2] for h, a in zip(hop_lists, act, strict=True) if a]
                    )
                    fl.fly_legs(ln, pairs, np.ones(len(ln), dtype=np.int64))
                    not_last = np.array(
                        [
                            pr[1] != h[-1]
                            for pr, h in zip(
                                pairs,
                                [h for h, a in zip(hop_lists, act, strict=True) if a],
                                strict=True,
                            )
                        ]
                    )
                    fl.stop_until(ln[not_last], t[pairs[not_last, 1]])
                lns = here[sl]
                fl.stop_until(lns[has_nxt[sl]], nxt[sl][has_nxt[sl]])
            fy = np.flatnonzero(kind == FLY_RUN)
            if len(fy):
                rr = rows[fy]
                vf, vl = v_first[np.searchsorted(sel, rr)], v_last[np.searchsorted(sel, rr)]
                cnt = vl - vf
                ks = np.zeros((len(fy), int(cnt.max())), dtype=np.int64)
                col = _ranges(vf, cnt)
                ks[
                    np.repeat(np.arange(len(fy)), cnt),
                    np.arange(len(col)) - np.repeat(np.cumsum(cnt) - cnt, cnt),
                ] = vert_k[col]
                ln = here[fy]
                fl.fly_legs(ln, ks, cnt - 1)
                fly_rows.append(rr)
                fl.stop_until(ln[has_nxt[fy]], nxt[fy][has_nxt[fy]])
    cols = fl.items.columns()
    item_start = np.searchsorted(cols[0], np.arange(g + 1), side="left")
    path = fl.items.paths()
    path_start = np.searchsorted(path[0], np.arange(g + 1), side="left")
    fr = np.sort(np.concatenate(fly_rows)) if fly_rows else np.zeros(0, np.int64)
    return Build(
        ids=ids,
        cols=cols,
        item_start=item_start,
        path=path,
        path_start=path_start,
        fly_rows=fr,
        vert_run=vert_run,
        vert_k=vert_k,
        count=fl.items.count.copy(),
    )


def _pause(fl: _Fleet, lanes: np.ndarray, nxt: np.ndarray, has: np.ndarray) -> None:
    """After a takeoff or landing: hold on a waypoint there until the next start."""
    if not has.any():
        return
    ln, until = lanes[has], nxt[has]
    need = fl.held(until - fl.clock[ln]) > 0
    fl.hold_here(ln[need], until[need])


# ---------------------------------------------------------------- refinement


def _deviation(show: Show, choreo: Choreography, geo, b: Build) -> np.ndarray:
    """(G, K) distance between planned and modelled flown positions (items._deviation)."""
    lane, frame, command, p1, p2, p3, p4, x, y, z, enu = b.cols
    cols = ItemColumns(b.item_start, frame, command, p1, p2, p3, p4, x, y, z, enu)
    homes = None
    if show.mission.dialect == "px4":
        lat, lon, _ = geodesy.enu_to_geodetic(show.site, geo.home_enu[b.ids])
        homes = np.column_stack(
            [geodesy.to_e7(lat) / 1e7, geodesy.to_e7(lon) / 1e7, geo.home_amsl[b.ids]]
        )
    flight = fly_missions(show, cols, homes)
    b.delays = (flight.delay_lane, flight.delay_seq, flight.delay_spare_s)
    traj = choreo.trajectories
    out = np.empty((len(b.ids), len(traj.t)))
    step = max(1, 2_000_000 // max(len(traj.t), 1))
    for i0 in range(0, len(b.ids), step):
        ln = np.arange(i0, min(i0 + step, len(b.ids)))
        diff = flight.positions(traj.t, ln) - traj.positions[b.ids[ln]]
        out[ln] = np.sqrt(
            (diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1])
            + diff[..., 2] * diff[..., 2]
        )
    return out


def _fly_max(runs: Runs, b: Build, dev: np.ndarray) -> np.ndarray:
    """Per drone: the largest deviation over its fly runs (0 with none)."""
    out = np.zeros(len(b.ids))
    if len(b.fly_rows) == 0:
        return out
    lane = np.searchsorted(b.ids, runs.drone[b.fly_rows])
    k_count = dev.shape[1]
    cover = np.zeros((len(b.ids), k_count + 1), dtype=np.int64)
    np.add.at(cover, (lane, runs.k0[b.fly_rows]), 1)
    np.add.at(cover, (lane, runs.k1[b.fly_rows] + 1), -1)
    mask = np.cumsum(cover, axis=1)[:, :k_count] > 0
    vals = np.where(mask, dev, -np.inf).max(axis=1)
    has = mask.any(axis=1)
    out[has] = vals[has]
    return out


def _additions(runs: Runs, b: Build, dev: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """(run row, keyframe) the refinement adds: the farthest stray inside each leg, if > tol."""
    flown = np.isin(b.vert_run, b.fly_rows)
    vr, vk = b.vert_run[flown], b.vert_k[flown]
    if len(vr) < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    a, c = vk[:-1], vk[1:]
    same = (vr[:-1] == vr[1:]) & (c - a >= 2)
    a, c, rr = a[same], c[same], vr[:-1][same]
    if len(a) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    lane = np.searchsorted(b.ids, runs.drone[rr])
    k_count = dev.shape[1]
    cnt = c - a - 1
    idx = _ranges(lane * k_count + a + 1, cnt)
    vals = dev.ravel()[idx]
    starts = np.concatenate([[0], np.cumsum(cnt)[:-1]])
    seg_max = np.maximum.reduceat(vals, starts)
    hit = vals == np.repeat(seg_max, cnt)
    pos = np.where(hit, np.arange(len(vals)), len(vals))
    first = np.minimum.reduceat(pos, starts)
    add = seg_max > tol
    k_add = (idx[first[add]] % k_count).astype(np.int64)
    return rr[add], k_add


def _merge(vr: np.ndarray, vk: np.ndarray, ar: np.ndarray, ak: np.ndarray):
    r = np.concatenate([vr, ar])
    k = np.concatenate([vk, ak])
    key = np.unique(np.stack([r, k], axis=1), axis=0)
    return key[:, 0].copy(), key[:, 1].copy()


@dataclass
class FleetResult:
    """Per drone: the best build's items (columns), timed path and largest deviation."""

    builds: list[Build]
    which: np.ndarray  # (N,) index into builds
    lane: np.ndarray  # (N,) the drone's row in that build
    max_deviation_m: np.ndarray
    rtl_away: np.ndarray  # drones that land away from their launch slot with end: rtl

    def items(self, i: int) -> tuple[MissionItem, ...]:
        b = self.builds[int(self.which[i])]
        ln = int(self.lane[i])
        s, e = int(b.item_start[ln]), int(b.item_start[ln + 1])
        return _to_items(b.cols, s, e)

    def columns(self) -> ItemColumns:
        """Every drone's items (the best build of each) as ``fleetfly.ItemColumns``, with
        the show-frame points of global items."""
        n = len(self.which)
        rows_parts, counts = [], np.zeros(n, dtype=np.int64)
        for w, b in enumerate(self.builds):
            drones = np.flatnonzero(self.which == w)
            if len(drones) == 0:
                continue
            ln = self.lane[drones]
            s, e = b.item_start[ln], b.item_start[ln + 1]
            counts[drones] = e - s
            rows_parts.append((w, drones, s, e - s))
        start = np.concatenate([[0], np.cumsum(counts)])
        total = int(start[-1])
        out = [np.empty(total, dtype=a.dtype) for a in self.builds[0].cols[1:10]]
        enu = np.empty((total, 3))
        for w, drones, s, c in rows_parts:
            src = _ranges(s, c)
            dst = _ranges(start[drones], c)
            cols = self.builds[w].cols
            for o, a in zip(out, cols[1:10], strict=True):
                o[dst] = a[src]
            enu[dst] = cols[10][src]
        return ItemColumns(start, *out, enu=enu)

    def delays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(drone, item seq, seconds to spare) of every absolute NAV_DELAY the best builds'
        flights reach (what ``items._delay_spares`` computes, from the flights already flown)."""
        parts = []
        for w, b in enumerate(self.builds):
            if b.delays is None:
                continue
            lane, seq, spare = b.delays
            drone = b.ids[lane]
            mine = (self.which[drone] == w) & (self.lane[drone] == lane)
            parts.append((drone[mine], seq[mine], spare[mine]))
        if not parts:
            return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
        return tuple(np.concatenate([p[c] for p in parts]) for c in range(3))  # type: ignore[return-value]

    def paths(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every drone's timed path (the best build of each): (start (N + 1,), t, points)."""
        n = len(self.which)
        counts = np.zeros(n, dtype=np.int64)
        parts = []
        for w, b in enumerate(self.builds):
            drones = np.flatnonzero(self.which == w)
            if len(drones) == 0:
                continue
            ln = self.lane[drones]
            s, e = b.path_start[ln], b.path_start[ln + 1]
            counts[drones] = e - s
            parts.append((w, drones, s, e - s))
        start = np.concatenate([[0], np.cumsum(counts)])
        t_out = np.empty(int(start[-1]))
        p_out = np.empty((int(start[-1]), 3))
        for w, drones, s, c in parts:
            src = _ranges(s, c)
            dst = _ranges(start[drones], c)
            t_out[dst] = self.builds[w].path[1][src]
            p_out[dst] = self.builds[w].path[2][src]
        return start, t_out, p_out

    def count(self, i: int) -> int:
        b = self.builds[int(self.which[i])]
        return int(b.count[int(self.lane[i])])

    def path(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        b = self.builds[int(self.which[i])]
        ln = int(self.lane[i])
        s, e = int(b.path_start[ln]), int(b.path_start[ln + 1])
        return b.path[1][s:e].copy(), b.path[2][s:e].copy()


_ITEM_FIELDS = tuple(f.name for f in dataclasses.fields(MissionItem))
_PLAIN_ITEM = (
    _ITEM_FIELDS[:12]
    == (
        "seq",
        "frame",
        "command",
        "current",
        "autocontinue",
        "param1",
        "param2",
        "param3",
        "param4",
        "x",
        "y",
        "z",
    )
    and not hasattr(MissionItem, "__slots__")
    and not hasattr(MissionItem, "__post_init__")
)


def _make_item(*values, _names=_ITEM_FIELDS, _new=object.__new__, _cls=MissionItem):
    """A MissionItem from its field values in order: the frozen dataclass's ``__init__``
    sets 13 attributes one ``object.__setattr__`` at a time; this fills its ``__dict__`` at
    once (the same object; a fleet of 16,000 drones makes nearly a million of them)."""
    item = _new(_cls)
    d = item.__dict__
    d.update(zip(_names, values, strict=False))  # mission_type may be left out
    if len(values) < len(_names):
        d["mission_type"] = 0
    return item


def items_of(cols: ItemColumns, d: int) -> tuple[MissionItem, ...]:
    """Drone d's items from fleet columns (seq from 0, the first one current)."""
    s, e = int(cols.start[d]), int(cols.start[d + 1])
    c = (None, cols.frame, cols.command, cols.param1, cols.param2, cols.param3, cols.param4)
    return _to_items((*c, cols.x, cols.y, cols.z, None), s, e)


def _to_items(cols: tuple[np.ndarray, ...], s: int, e: int) -> tuple[MissionItem, ...]:
    _, frame, command, p1, p2, p3, p4, x, y, z, _ = cols
    n = e - s
    seq = range(n)
    cur = [1] + [0] * (n - 1) if n else []
    return tuple(
        map(
            _make_item if _PLAIN_ITEM else MissionItem,
            seq,
            frame[s:e].tolist(),
            command[s:e].tolist(),
            cur,
            [1] * n,
            p1[s:e].tolist(),
            p2[s:e].tolist(),
            p3[s:e].tolist(),
            p4[s:e].tolist(),
            x[s:e].tolist(),
            y[s:e].tolist(),
            z[s:e].tolist(),
        )
    )


def build_fleet(
    show: Show, choreo: Choreography, tol: float, geo, sync_k: list[int]
) -> FleetResult:
    """``items._build_refined`` for every drone at once."""
    traj = choreo.trajectories
    n = traj.positions.shape[0]
    runs = fleet_runs(show, choreo, sync_k)
    rtl_away = np.zeros(0, np.int64)
    if show.mission.end == "rtl":
        land = runs.kind == LAND_RUN
        dr = runs.drone[land]
        launch = np.asarray(choreo.launch_positions, dtype=np.float64)
        off = traj.positions[dr, runs.k1[land], :2] - launch[dr, :2]
        rtl_away = np.unique(dr[np.linalg.norm(off, axis=1) > VERTICAL_M])
    fly = np.flatnonzero(runs.kind == FLY_RUN)
    base_r, base_k = fleet_vertices(traj.t, traj.positions, runs, fly, tol)
    ids = np.arange(n)
    b = build_lanes(show, choreo, geo, runs, ids, base_r, base_k)
    dev = _deviation(show, choreo, geo, b)
    builds = [b]
    which = np.zeros(n, dtype=np.int64)
    lane = np.arange(n)
    best_dev = dev.copy()
    best_fly_max = _fly_max(runs, b, dev)
    budget = show.mission.capacity_items
    extra_r, extra_k = np.zeros(0, np.int64), np.zeros(0, np.int64)
    active = np.ones(n, dtype=bool)  # drones still refining (global index)
    cur_b, cur_dev = b, dev  # the latest build of the active drones
    for _ in range(MAX_REFINE_ROUNDS):
        ar, ak = _additions(runs, cur_b, cur_dev, tol)
        add_drone = runs.drone[ar]
        still = np.zeros(n, dtype=bool)
        still[add_drone] = True
        still &= active
        active = still
        if not active.any():
            break
        keep_add = active[add_drone]
        extra_r, extra_k = _merge(extra_r, extra_k, ar[keep_add], ak[keep_add])
        ids = np.flatnonzero(active)
        # the vertices of these drones' runs: base plus every extra found so far
        in_ids = np.isin(runs.drone[base_r], ids)
        ex_in = np.isin(runs.drone[extra_r], ids)
        vr, vk = _merge(base_r[in_ids], base_k[in_ids], extra_r[ex_in], extra_k[ex_in])
        nb = build_lanes(show, choreo, geo, runs, ids, vr, vk)
        over = nb.count > budget
        ids_ok = ids[~over]
        active[ids[over]] = False
        if len(ids_ok) == 0:
            break
        ndev_all = _deviation(show, choreo, geo, nb)
        after_all = _fly_max(runs, nb, ndev_all)
        builds.append(nb)
        ok_l = np.flatnonzero(~over)
        before = best_fly_max[ids_ok]
        after = after_all[ok_l]
        better = after < before - 1e-6
        bi = ids_ok[better]
        which[bi] = len(builds) - 1
        lane[bi] = ok_l[better]
        best_dev[bi] = ndev_all[ok_l[better]]
        best_fly_max[bi] = after[better]
        stop = after > REFINE_GAIN * before
        active[ids_ok[stop]] = False
        # the next round looks at the latest build of the drones still refining
        cur_b, cur_dev = _restrict(runs, nb, ndev_all, active[nb.ids])
        if len(cur_b.ids) == 0:
            break
    return FleetResult(builds, which, lane, best_dev.max(axis=1), rtl_away)


def _restrict(runs: Runs, b: Build, dev: np.ndarray, keep: np.ndarray) -> tuple[Build, np.ndarray]:
    """What the refinement reads of a build, for the lanes ``keep`` only."""
    lanes = np.flatnonzero(keep)
    ids = b.ids[lanes]
    fr = b.fly_rows[np.isin(runs.drone[b.fly_rows], ids)]
    vm = np.isin(runs.drone[b.vert_run], ids)
    sub = Build(
        ids=ids,
        cols=b.cols,
        item_start=b.item_start,
        path=b.path,
        path_start=b.path_start,
        fly_rows=fr,
        vert_run=b.vert_run[vm],
        vert_k=b.vert_k[vm],
        count=b.count[lanes],
    )
    return sub, dev[lanes]
