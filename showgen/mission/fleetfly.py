"""What the autopilots fly, for a whole fleet at once: ``reconstruct.fly_mission`` vectorised.

``fly_missions`` reads every drone's items (as ``ItemColumns``: one flat array per field,
drones one after the other) and returns the flight as constant-acceleration pieces, which
``FleetFlight.positions`` samples on the show's time vector. It follows ``fly_mission`` rule
for rule (speeds per axis, holds, absolute and relative NAV_DELAYs, takeoff, waypoints, land /
RTL) with the same floating-point operations in the same order, so the positions are the
ones ``fly_mission`` computes drone by drone, bit for bit (``tests/test_mission_lanes.py``).
Where ``fly_mission`` calls ``math.hypot`` (correctly rounded, unlike ``numpy.hypot``) so
does this module, through ``map``.

Plain loops run over what is shared by the fleet (the position of an item in its mission,
of a leg in its run); the work per drone is numpy.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass, field
from itertools import chain
from operator import attrgetter

import numpy as np

from ..config import Show
from ..errors import ShowgenError
from ..model import MissionItem
from . import geodesy
from . import lanes as L
from .kinematics import AXIS_EPS, CORNER_S

# MAVLink numbers (as in items.py; repeated so that items.py may import this module)
_GLOBAL = 0
_WP, _RTL, _LAND, _TAKEOFF, _DELAY, _SPEED = 16, 20, 21, 22, 93, 178
_NAV = (_WP, _RTL, _LAND, _TAKEOFF, _DELAY)
_CLIMB, _DESCENT = 2, 3
GLOBAL_FRAMES = (0, 3, 5, 6, 10, 11)
DAY_S = 86400.0


@dataclass
class ItemColumns:
    """Every drone's mission items, field by field; drone i's are rows start[i]:start[i+1].

    ``enu`` (optional, (M, 3)) holds the show-frame point a global item stands for, as the
    builder knows it (``fly_mission``'s ``known_enu``); rows without one are NaN.
    """

    start: np.ndarray  # (N + 1,) int64
    frame: np.ndarray  # (M,) int64
    command: np.ndarray
    param1: np.ndarray  # (M,) float64, float32-exact
    param2: np.ndarray
    param3: np.ndarray
    param4: np.ndarray
    x: np.ndarray  # (M,) int64
    y: np.ndarray
    z: np.ndarray  # (M,) float64
    enu: np.ndarray | None = None

    @property
    def drones(self) -> int:
        return len(self.start) - 1

    @classmethod
    def from_items(cls, missions: list[tuple[MissionItem, ...]]) -> ItemColumns:
        counts = np.fromiter((len(m) for m in missions), dtype=np.int64, count=len(missions))
        start = np.concatenate([[0], np.cumsum(counts)])
        flat = list(chain.from_iterable(missions))

        def col(name: str, dtype: type) -> np.ndarray:
            return np.fromiter(map(attrgetter(name), flat), dtype=dtype, count=len(flat))

        return cls(
            start,
            col("frame", np.int64),
            col("command", np.int64),
            col("param1", np.float64),
            col("param2", np.float64),
            col("param3", np.float64),
            col("param4", np.float64),
            col("x", np.int64),
            col("y", np.int64),
            col("z", np.float64),
        )


@dataclass
class FleetFlight:
    """Every drone's flight as pieces p(τ) = p0 + d·(v0 τ + a τ²/2), τ ∈ [0, dt], in time
    order per drone (rows piece_start[i]:piece_start[i+1]); before its first piece a drone
    stands at ``home[i]``."""

    home: np.ndarray  # (N, 3)
    piece_start: np.ndarray  # (N + 1,)
    t0: np.ndarray  # (P,)
    dt: np.ndarray
    p0: np.ndarray  # (P, 3)
    d: np.ndarray  # (P, 3)
    v0: np.ndarray
    a: np.ndarray
    #: Absolute (UTC) NAV_DELAYs reached in flight: drone lane, item seq, and the seconds to
    #: spare on arrival before the time of day it names (negative: missed, it waits a day).
    delay_lane: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    delay_seq: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    delay_spare_s: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def positions(self, t: np.ndarray, lanes: np.ndarray | None = None) -> np.ndarray:
        """(n, len(t), 3) positions of drones ``lanes`` (default all) at show times t."""
        t = np.asarray(t, dtype=np.float64)
        n_all = len(self.home)
        lanes = np.arange(n_all) if lanes is None else np.asarray(lanes, dtype=np.int64)
        k = len(t)
        out = np.empty((len(lanes), k, 3))
        # pieces of the chosen drones, keyed by (lane, first keyframe at or after t0): exact
        counts = self.piece_start[lanes + 1] - self.piece_start[lanes]
        rows = _ranges(self.piece_start[lanes], counts)
        first_k = np.searchsorted(t, self.t0[rows], side="left")
        lane_of = np.repeat(np.arange(len(lanes)), counts)
        key = lane_of * (k + 1) + first_k
        want = (np.arange(len(lanes))[:, None] * (k + 1) + np.arange(k)[None, :]).ravel()
        j = np.searchsorted(key, want, side="right") - 1
        own = (j >= 0) & (lane_of[np.maximum(j, 0)] == np.repeat(np.arange(len(lanes)), k))
        flat = out.reshape(-1, 3)
        rest = ~own
        if rest.any():
            flat[rest] = self.home[lanes][np.repeat(np.arange(len(lanes)), k)[rest]]
        if own.any():
            r = rows[j[own]]
            tk = np.tile(t, len(lanes))[own]
            tau = np.clip(tk - self.t0[r], 0.0, self.dt[r])
            s = self.v0[r] * tau + 0.5 * self.a[r] * tau * tau
            flat[own] = self.p0[r] + s[:, None] * self.d[r]
        return out


def _ranges(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Concatenated aranges starts[i] .. starts[i] + counts[i]."""
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offs = np.repeat(starts - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    return offs + np.arange(total)


def _hypot3(v: np.ndarray) -> np.ndarray:
    """math.hypot of each row (3 components), as fly_mission computes lengths."""
    if len(v) == 0:
        return np.zeros(0)
    return np.fromiter(
        map(math.hypot, v[:, 0].tolist(), v[:, 1].tolist(), v[:, 2].tolist()),
        dtype=np.float64,
        count=len(v),
    )


def _hypot2(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    if len(x) == 0:
        return np.zeros(0)
    return np.fromiter(map(math.hypot, x.tolist(), y.tolist()), dtype=np.float64, count=len(x))


def track_limit(
    h: np.ndarray, z: np.ndarray, xy: np.ndarray | float, up: np.ndarray | float, down
) -> np.ndarray:
    """``kinematics.track_limit`` on arrays (same divisions, same minimum)."""
    h, z, xy, up, down = np.broadcast_arrays(
        np.asarray(h, float),
        np.asarray(z, float),
        np.asarray(xy, float),
        np.asarray(up, float),
        np.asarray(down, float),
    )
    lim = np.full(h.shape, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        m = h > AXIS_EPS
        lim[m] = np.minimum(lim[m], xy[m] / h[m])
        m = z > AXIS_EPS
        lim[m] = np.minimum(lim[m], up[m] / z[m])
        m = z < -AXIS_EPS
        lim[m] = np.minimum(lim[m], down[m] / -z[m])
    return lim


def _ffill(mask: np.ndarray, values: np.ndarray, lane_first: np.ndarray, initial) -> np.ndarray:
    """Per row: the value of the last masked row at or before it in the same lane, else
    ``initial`` (per row)."""
    idx = np.where(mask, np.arange(len(mask)), -1)
    np.maximum.accumulate(idx, out=idx)
    ok = idx >= lane_first
    out = np.array(initial, dtype=values.dtype, copy=True)
    out[ok] = values[idx[ok]]
    return out


def _delay_bases(show: Show, h: np.ndarray, m: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Show time of the UTC time of day (h, m, s) on the start's day, as _delay_end has it."""
    start = show.timing.start_utc
    midnight = start.replace(hour=0, minute=0, second=0, microsecond=0)
    out = np.empty(len(h))
    cache: dict[tuple[int, int, int], float] = {}
    for i, key in enumerate(zip(h.tolist(), m.tolist(), s.tolist(), strict=True)):
        v = cache.get(key)
        if v is None:
            hh, mm, ss = key
            v = (midnight + dt.timedelta(hours=hh, minutes=mm, seconds=ss) - start).total_seconds()
            cache[key] = v
        out[i] = v
    return out


def fly_missions(
    show: Show,
    cols: ItemColumns,
    homes: np.ndarray | None = None,
) -> FleetFlight:
    """Every drone's flight from its items (``fly_mission`` for all drones at once).

    ArduPilot: seq 0 of each drone is its home. PX4: ``homes`` (N, 3) gives each drone's home
    as (lat_deg, lon_deg, alt_amsl_m), the values ``fly_mission``'s ``GeoPoint`` would hold.
    """
    dialect = show.mission.dialect
    n = cols.drones
    first = cols.start[:-1]
    counts = np.diff(cols.start)
    if dialect == "ardupilot":
        if (counts == 0).any() or (
            (cols.frame[first[counts > 0]] != _GLOBAL) | (cols.command[first[counts > 0]] != _WP)
        ).any():
            raise ShowgenError("an ArduPilot mission must start with its home item at seq 0")
        home_geo = np.column_stack(
            [geodesy.from_e7(cols.x[first]), geodesy.from_e7(cols.y[first]), cols.z[first]]
        )
        body_first = first + 1
        clock0 = -math.inf
    else:
        if homes is None:
            raise ShowgenError("a PX4 mission has no home item: give the launch point as home")
        home_geo = np.asarray(homes, dtype=np.float64).reshape(n, 3)
        body_first = first.copy()
        clock0 = 0.0
    home_enu = geodesy.geodetic_to_enu(show.site, home_geo[:, 0], home_geo[:, 1], home_geo[:, 2])

    # ---- the body rows of every drone, up to and including its first LAND / RTL
    body_counts = cols.start[1:] - body_first
    rows = _ranges(body_first, body_counts)
    lane = np.repeat(np.arange(n), body_counts)
    cmd = cols.command[rows]
    is_end = (cmd == _LAND) | (cmd == _RTL)
    # rows after a drone's first land/RTL are not flown
    ends_before = _exclusive_lane_cumsum(is_end.astype(np.int64), lane, n)
    keep = ends_before == 0
    rows, lane, cmd = rows[keep], lane[keep], cmd[keep]
    m_rows = len(rows)
    lane_first = np.searchsorted(lane, np.arange(n), side="left")
    lane_first_row = lane_first[lane] if m_rows else np.zeros(0, np.int64)
    p1, p2 = cols.param1[rows], cols.param2[rows]
    frame = cols.frame[rows]

    # ---- speeds in force at every row (DO_CHANGE_SPEED with p2 > 0)
    lim = show.limits
    acc_xy, acc_z = show.mission.wp_accel_ms2, show.mission.wp_accel_z_ms2
    change = (cmd == _SPEED) & (p2 > 0)
    kind = np.trunc(p1).astype(np.int64)
    ch_up = change & (kind == _CLIMB)
    ch_down = change & (kind == _DESCENT)
    ch_xy = change & ~ch_up & ~ch_down
    if dialect == "px4":
        ch_up = ch_up & False
        ch_down = ch_down & False
    xy = _ffill(ch_xy, p2, lane_first_row, np.full(m_rows, geodesy.f32(lim.max_speed_h_ms)))
    up = _ffill(ch_up, p2, lane_first_row, np.full(m_rows, geodesy.f32(lim.max_speed_v_ms)))
    down = _ffill(ch_down, p2, lane_first_row, np.full(m_rows, geodesy.f32(lim.max_speed_v_ms)))

    # ---- global items' show-frame points
    is_global = np.isin(frame, GLOBAL_FRAMES)
    enu = np.full((m_rows, 3), np.nan)
    if cols.enu is not None and not np.isnan(cols.enu[rows[is_global]]).any():
        enu[is_global] = cols.enu[rows[is_global]]
    elif is_global.any():
        g = rows[is_global]
        enu[is_global] = geodesy.geodetic_to_enu(
            show.site,
            geodesy.from_e7(cols.x[g]),
            geodesy.from_e7(cols.y[g]),
            home_geo[lane[is_global], 2] + cols.z[g],
        )

    # ---- candidate legs, boundaries (flushes) and clock operations, in mission order.
    # Each row gets up to 5 slots: 0 boundary, 1 leg, 2 boundary, 3 leg, 4 boundary/op.
    is_wp = cmd == _WP
    hold = np.where(is_wp, p1, 0.0)
    is_delay = cmd == _DELAY
    is_to = cmd == _TAKEOFF
    is_land = cmd == _LAND
    is_rtl = cmd == _RTL
    nav_other = is_delay | is_to | is_land | is_rtl
    # legs: (row, slot, kind) kind 0 = waypoint, 1 = takeoff, 2 = land across, 3 = land down
    leg_rows = np.concatenate(
        [
            np.flatnonzero(is_wp),
            np.flatnonzero(is_to),
            np.flatnonzero(is_land | is_rtl),
            np.flatnonzero(is_land | is_rtl),
        ]
    )
    leg_kind = np.concatenate(
        [
            np.zeros(int(is_wp.sum()), np.int64),
            np.ones(int(is_to.sum()), np.int64),
            np.full(int((is_land | is_rtl).sum()), 2),
            np.full(int((is_land | is_rtl).sum()), 3),
        ]
    )
    leg_slot = np.where(leg_kind == 3, 3, 1)
    order = np.lexsort((leg_slot, leg_rows))
    leg_rows, leg_kind, leg_slot = leg_rows[order], leg_kind[order], leg_slot[order]
    leg_pos = leg_rows * 5 + leg_slot
    leg_lane = lane[leg_rows]
    # boundaries
    b_rows = np.concatenate(
        [
            np.flatnonzero(nav_other),  # slot 0: flush before
            np.flatnonzero(is_wp & (hold > 0)),  # slot 2: flush after a held waypoint
            np.flatnonzero(is_to | is_land | is_rtl),  # slot 2: after takeoff / land across
            np.flatnonzero(is_land | is_rtl),  # slot 4: after land down
        ]
    )
    b_slot = np.concatenate(
        [
            np.zeros(int(nav_other.sum()), np.int64),
            np.full(int((is_wp & (hold > 0)).sum()), 2),
            np.full(int((is_to | is_land | is_rtl).sum()), 2),
            np.full(int((is_land | is_rtl).sum()), 4),
        ]
    )
    b_pos = np.sort(b_rows * 5 + b_slot)

    # spots of land / RTL rows
    spot = np.tile(home_enu[lane], 1) if m_rows else np.zeros((0, 3))
    ground = home_enu[lane, 2] if m_rows else np.zeros(0)
    land_here = is_land & is_global & ((cols.x[rows] != 0) | (cols.y[rows] != 0))
    spot = np.where(land_here[:, None], np.nan_to_num(enu), spot)
    ground = np.where(land_here, spot[:, 2], ground)

    # targets: fixed for waypoints and land-down; takeoff / land-across need the position
    nl = len(leg_rows)
    target = np.zeros((nl, 3))
    k_wp = leg_kind == 0
    target[k_wp] = enu[leg_rows[k_wp]]
    k_dn = leg_kind == 3
    target[k_dn, 0] = spot[leg_rows[k_dn], 0]
    target[k_dn, 1] = spot[leg_rows[k_dn], 1]
    target[k_dn, 2] = ground[leg_rows[k_dn]]
    k_to = leg_kind == 1
    k_ac = leg_kind == 2
    leg_first = np.searchsorted(leg_lane, np.arange(n), side="left")[leg_lane] if nl else leg_lane
    appended = np.ones(nl, dtype=bool)
    start = np.zeros((nl, 3))
    z_to = home_enu[leg_lane[k_to], 2] + cols.z[rows[leg_rows[k_to]]]
    for _ in range(nl + 2):
        # where each leg starts: the last appended target before it in its mission, or home
        prev_idx = np.full(nl, -1, dtype=np.int64)
        if nl:
            prev_idx[1:] = np.where(appended[:-1], np.arange(nl - 1), -1)
            np.maximum.accumulate(prev_idx, out=prev_idx)
        has_prev = prev_idx >= leg_first
        start = home_enu[leg_lane].copy()
        start[has_prev] = target[prev_idx[has_prev]]
        # takeoff: straight up from where the drone is; land: across at its altitude
        new_target = target.copy()
        new_target[k_to, 0] = start[k_to, 0]
        new_target[k_to, 1] = start[k_to, 1]
        new_target[k_to, 2] = z_to
        new_target[k_ac, 0] = spot[leg_rows[k_ac], 0]
        new_target[k_ac, 1] = spot[leg_rows[k_ac], 1]
        new_target[k_ac, 2] = start[k_ac, 2]
        now = _hypot3(new_target - start) > 1e-6
        stable = np.array_equal(now, appended) and np.array_equal(new_target, target)
        target, appended = new_target, now
        if stable:
            break
    # ---- the appended legs
    li = np.flatnonzero(appended)
    g_rows = leg_rows[li]
    g_lane = leg_lane[li]
    g_pos = leg_pos[li]
    tgt = target[li]
    s0 = start[li]
    seg = tgt - s0
    length = _hypot3(seg)
    dirs = seg / length[:, None]
    h = _hypot2(dirs[:, 0], dirs[:, 1])
    zc = dirs[:, 2]
    v = track_limit(h, zc, xy[g_rows], up[g_rows], down[g_rows])
    acc = track_limit(h, zc, acc_xy, acc_z, acc_z)
    # run of each leg: boundaries before it in its lane
    run_b = np.searchsorted(b_pos, g_pos, side="left")
    # legs of one run share (lane, run_b); a new run starts where that changes
    new_run = np.ones(len(li), dtype=bool)
    if len(li) > 1:
        new_run[1:] = (g_lane[1:] != g_lane[:-1]) | (run_b[1:] != run_b[:-1])
    run_id = np.cumsum(new_run) - 1
    n_runs = int(new_run.sum())
    run_first = np.flatnonzero(new_run)
    run_len = np.diff(np.concatenate([run_first, [len(li)]]))
    pos_in_run = np.arange(len(li)) - run_first[run_id]
    last_in_run = pos_in_run == run_len[run_id] - 1

    # junction caps: the next leg's track limit and the corner's turn limit
    caps = np.zeros(len(li))
    nxt = np.flatnonzero(~last_in_run)
    if len(nxt):
        b = nxt + 1
        cap = track_limit(h[b], zc[b], lim.max_speed_h_ms, lim.max_speed_v_ms, lim.max_speed_v_ms)
        jump = _hypot3(dirs[b] - dirs[nxt])
        turn = jump > 1e-9
        with np.errstate(divide="ignore"):
            cap = np.where(
                turn, np.minimum(cap, (CORNER_S * acc_xy) / np.where(turn, jump, 1.0)), cap
            )
        caps[nxt] = cap * cap
    # braking ends, backwards within each run
    b_end = np.zeros(len(li))
    rev = run_len[run_id] - 1 - pos_in_run
    max_len = int(run_len.max()) if n_runs else 0
    order_rev = np.argsort(rev, kind="stable")
    rev_sorted = rev[order_rev]
    bounds = np.searchsorted(rev_sorted, np.arange(max_len + 1))
    for r in range(1, max_len):
        j = order_rev[bounds[r] : bounds[r + 1]]
        reach = b_end[j + 1] + 2.0 * acc[j + 1] * length[j + 1]
        b_end[j] = np.minimum(reach, caps[j])
    if len(nxt):
        # a corner never faster than the next leg's limit under the speeds commanded for the
        # leg ending there (reconstruct.fly_mission)
        rn = g_rows[nxt]
        cap = track_limit(h[nxt + 1], zc[nxt + 1], xy[rn], up[rn], down[rn])
        b_end[nxt] = np.minimum(b_end[nxt], cap * cap)
    # profiles, forwards within each run
    ds = np.zeros((len(li), 4))
    va = np.zeros((len(li), 4))
    vb = np.zeros((len(li), 4))
    order_fw = np.argsort(pos_in_run, kind="stable")
    fw_sorted = pos_in_run[order_fw]
    fb = np.searchsorted(fw_sorted, np.arange(max_len + 1))
    u_exit = np.zeros(len(li))
    for r in range(max_len):
        j = order_fw[fb[r] : fb[r + 1]]
        u_in = np.zeros(len(j)) if r == 0 else u_exit[j - 1]
        d_, a_, b_, _, ex = L.leg_profile(u_in, v[j], length[j], acc[j], b_end[j])
        ds[j], va[j], vb[j], u_exit[j] = d_, a_, b_, ex

    # pieces of each leg (present where ds > 0): duration, acceleration, start point
    present = ds > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb
        pdt = np.where(den > 0.0, 2.0 * ds / np.where(den > 0.0, den, 1.0), np.inf)
        pdt = np.where(ds <= 0.0, 0.0, pdt)
        pacc = np.where(pdt > 0, (vb - va) / np.where(pdt > 0, pdt, 1.0), 0.0)
    s_at = np.zeros((len(li), 4))
    s = np.zeros(len(li))
    for q in range(4):
        s_at[:, q] = s
        s = np.where(present[:, q], s + ds[:, q], s)
    pl, pq = np.nonzero(present)  # row-major: legs in order, pieces in order
    piece_leg = pl
    piece_p0 = s0[pl] + dirs[pl] * s_at[pl, pq][:, None]
    piece_dt = pdt[pl, pq]
    piece_a = pacc[pl, pq]
    piece_v0 = va[pl, pq]
    piece_run = run_id[pl]
    run_piece_first = np.searchsorted(piece_run, np.arange(n_runs), side="left")
    run_piece_count = np.diff(np.concatenate([run_piece_first, [len(pl)]]))
    piece_t0 = np.zeros(len(pl))

    # ---- the time line: runs and clock operations in mission order, drone by drone
    run_lane = g_lane[run_first]
    run_pos = g_pos[run_first]
    hold_rows = np.flatnonzero(is_wp & (hold > 0))
    delay_rows = np.flatnonzero(is_delay)
    ev_pos = np.concatenate([run_pos, hold_rows * 5 + 4, delay_rows * 5 + 4])
    ev_kind = np.concatenate(
        [np.zeros(n_runs, np.int64), np.ones(len(hold_rows), np.int64), np.full(len(delay_rows), 2)]
    )
    ev_ref = np.concatenate([np.arange(n_runs), hold_rows, delay_rows])
    ev_lane = np.concatenate([run_lane, lane[hold_rows], lane[delay_rows]])
    order = np.lexsort((ev_pos, ev_lane))
    ev_kind, ev_ref, ev_lane = ev_kind[order], ev_ref[order], ev_lane[order]
    ev_first = np.searchsorted(ev_lane, np.arange(n), side="left")
    ev_idx = np.arange(len(ev_lane)) - ev_first[ev_lane]
    held = np.floor(hold) if dialect == "ardupilot" else hold
    # NAV_DELAY: relative (p1 >= 0) or until a UTC time of day
    dp1 = p1[delay_rows]
    hms = [
        np.rint(getattr(cols, f"param{c}")[rows[delay_rows]]).astype(np.int64) for c in (2, 3, 4)
    ]
    base = _delay_bases(show, *hms) if len(delay_rows) else np.zeros(0)
    delay_at = np.full(m_rows, -1, dtype=np.int64)
    delay_at[delay_rows] = np.arange(len(delay_rows))
    clock = np.full(n, clock0)
    max_ev = int(ev_idx.max()) + 1 if len(ev_idx) else 0
    ev_order = np.argsort(ev_idx, kind="stable")
    ev_bounds = np.searchsorted(ev_idx[ev_order], np.arange(max_ev + 1))
    d_lane: list[np.ndarray] = []
    d_seq: list[np.ndarray] = []
    d_spare: list[np.ndarray] = []
    for e in range(max_ev):
        sel = ev_order[ev_bounds[e] : ev_bounds[e + 1]]
        kinds = ev_kind[sel]
        # runs: their pieces one after the other from the drone's clock
        rs = sel[kinds == 0]
        if len(rs):
            rid = ev_ref[rs]
            ln = ev_lane[rs]
            if not np.isfinite(clock[ln]).all():
                raise ShowgenError(
                    "the mission moves before its first NAV_DELAY; liftoff is unknown"
                )
            tt = clock[ln].copy()
            cnt = run_piece_count[rid]
            f0 = run_piece_first[rid]
            for q in range(int(cnt.max()) if len(cnt) else 0):
                m = cnt > q
                pidx = f0[m] + q
                piece_t0[pidx] = tt[m]
                tt[m] = tt[m] + piece_dt[pidx]
            clock[ln] = tt
        hs = sel[kinds == 1]
        if len(hs):
            ln = ev_lane[hs]
            clock[ln] = clock[ln] + held[ev_ref[hs]]
        ds_ = sel[kinds == 2]
        if len(ds_):
            ln = ev_lane[ds_]
            k = delay_at[ev_ref[ds_]]
            now = clock[ln]
            rel = dp1[k] >= 0
            fin = np.isfinite(now)
            # relative: now + p1; absolute: the next occurrence of the time of day
            nn = np.where(fin, np.ceil((np.where(fin, now, 0.0) - base[k]) / DAY_S - 1e-12), 0.0)
            absolute = base[k] + nn * DAY_S
            end_fin = np.where(rel, now + dp1[k], absolute)
            # before liftoff (clock -inf): the delay's end seen from half a day before
            nn0 = np.ceil((-DAY_S / 2 - base[k]) / DAY_S - 1e-12)
            end_inf = np.where(rel, -DAY_S / 2 + dp1[k], base[k] + nn0 * DAY_S)
            clock[ln] = np.where(fin, np.maximum(end_fin, now), end_inf)
            # on time: the occurrence ahead; missed: the one just past (spare < 0)
            rec = fin & ~rel
            if rec.any():
                ahead = absolute[rec] - now[rec]
                spare = np.where(ahead < DAY_S / 2, ahead, ahead - DAY_S)
                d_lane.append(ln[rec])
                d_seq.append(rows[ev_ref[ds_][rec]] - cols.start[ln[rec]])
                d_spare.append(spare)
    piece_lane = g_lane[piece_leg]
    piece_start = np.searchsorted(piece_lane, np.arange(n + 1), side="left")
    return FleetFlight(
        home=home_enu,
        piece_start=piece_start,
        t0=piece_t0,
        dt=piece_dt,
        p0=piece_p0,
        d=dirs[piece_leg],
        v0=piece_v0,
        a=piece_a,
        delay_lane=np.concatenate([np.zeros(0, np.int64), *d_lane]),
        delay_seq=np.concatenate([np.zeros(0, np.int64), *d_seq]),
        delay_spare_s=np.concatenate([np.zeros(0), *d_spare]),
    )


def _exclusive_lane_cumsum(x: np.ndarray, lane: np.ndarray, n: int) -> np.ndarray:
    """Per row: the sum of x over the earlier rows of the same lane."""
    c = np.cumsum(x) - x
    if len(x) == 0:
        return c
    first = np.searchsorted(lane, np.arange(n), side="left")
    base = c[np.minimum(first, len(x) - 1)]
    return c - base[lane]
