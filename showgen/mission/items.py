"""Choreography -> one timed MAVLink mission per drone (ArduPilot or PX4 dialect).

A plain mission has no clock; a show mission gets one from (DESIGN.md, "MAVLink missions"):

ArduPilot (default)
    seq 0 home (the launch slot, frame GLOBAL, AMSL); DO_CHANGE_SPEED ×3 (horizontal, climb,
    descent limits of the show); NAV_DELAY until the liftoff second (p1 = −1, p2..p4 = UTC
    hh:mm:ss); NAV_TAKEOFF to the drone's takeoff layer; then before each transition a
    NAV_DELAY until its planned UTC second, so drift never accumulates; per leg a
    DO_CHANGE_SPEED whose speed makes the leg, with the autopilot's acceleration ramps
    (``kinematics``), last its planned time, and a NAV_WAYPOINT (frame
    GLOBAL_RELATIVE_ALT_INT; a pause inside a transition is a hold of whole seconds, the
    fraction absorbed by the next leg); NAV_LAND at the landing slot (or RTL).

PX4
    No home item (PX4 sets home at arming; seq 0 is the first real item: the speed limits,
    then NAV_TAKEOFF). PX4 has no absolute-time NAV_DELAY, so the mission must be started at
    the liftoff second by the ground station, and every wait is a NAV_WAYPOINT hold in
    decimal seconds from the drone's modelled arrival. What PX4 cannot honour:
    synchronisation to UTC (a drone that arrives late stays late, errors accumulate over the
    show), per-leg climb and descent speeds (DO_CHANGE_SPEED types 2/3 are ignored: set
    MPC_Z_V_AUTO_UP/DN and MPC_TKO_SPEED to the show's vertical speed, which the model
    assumes), and on-board light scripts (``lights.mode: script`` is refused).

Stops are explicit: where the timing model has the vehicle stop between two moves, the
items make it stop (a hold on the waypoint, or on ArduPilot, for a wait under a second, a
zero relative NAV_DELAY), since a waypoint without a hold is flown through. A move slower
than the autopilot can be paced (20 cm/s horizontally, 10 cm/s vertically on ArduPilot; PX4
only horizontally) is flown as hops with holds. The planned path is simplified (RDP on the
shape and on the synchronized distance, tolerance ``simplify_tolerance``), then waypoints are
added where the modelled flight strays more than the tolerance from the plan.

ArduPilot parameters the model assumes: WPNAV_ACCEL = ``mission.wp_accel_ms2``,
WPNAV_ACCEL_Z = ``mission.wp_accel_z_ms2``, WP_YAW_BEHAVIOR = 0 (yaw stays), and, for the
takeoff and landing, WPNAV_SPEED_UP / LAND_SPEED_HIGH = the show's vertical speed (some
firmware versions climb and land at those parameters rather than the mission's speeds;
takeoff and landing timing never carries into the show, the next NAV_DELAY re-synchronises).
A NAV_DELAY whose time has passed makes ArduPilot wait until that time *tomorrow*. Where a
drone's modelled arrival leaves less than ``MIN_DELAY_SLACK_S`` before a transition's start,
that NAV_DELAY is left out and the drone starts on arrival (its first leg's speed absorbs
the difference; the next NAV_DELAY re-synchronises); ``mission_stats`` counts them. Plan
holds of at least a second before each transition to keep every one.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from ..config import Show
from ..errors import ShowgenError
from ..model import Choreography, DroneMission, MissionItem, Trajectories
from . import geodesy
from .kinematics import (
    AXIS_EPS,
    CORNER_S,
    MIN_SPEED_MS,
    MIN_SPEED_Z_MS,
    Speeds,
    axis_parts,
    braking_ends,
    junction_caps,
    leg_profile,
    min_track_speed,
    solve_speed,
    track_limit,
)
from .manifest import GeoPoint, network_of
from .simplify import rdp, rdp_timed

# MAVLink numbers (common.xml)
MAV_FRAME_GLOBAL = 0
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_NAV_DELAY = 93
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_CMD_DO_SET_SERVO = 183
MAV_CMD_DO_SEND_SCRIPT_MESSAGE = 217
SPEED_TYPE_GROUNDSPEED = 1
SPEED_TYPE_CLIMB = 2
SPEED_TYPE_DESCENT = 3
NAV_COMMANDS = frozenset(
    {
        MAV_CMD_NAV_WAYPOINT,
        MAV_CMD_NAV_RETURN_TO_LAUNCH,
        MAV_CMD_NAV_LAND,
        MAV_CMD_NAV_TAKEOFF,
        MAV_CMD_NAV_DELAY,
    }
)
#: DO_SEND_SCRIPT_MESSAGE id that carries a colour (p2..p4 = R, G, B 0..255) to a Lua script.
SCRIPT_MESSAGE_COLOR = 1

#: A displacement smaller than this between keyframes is standing still (m).
STILL_M = 1e-4
#: Horizontal drift below this counts as a vertical climb or descent (m).
VERTICAL_M = 0.01
#: The timing simplification runs at this multiple of the tolerance: constant-speed motion
#: between waypoints is coarser than what the autopilot flies, the refinement mends the rest.
TIMING_TOLERANCE_FACTOR = 2.0
#: Least time a drone's modelled arrival must leave before the next NAV_DELAY (s).
MIN_DELAY_SLACK_S = 0.5


@dataclass
class _Builder:
    """One drone's items under construction, with the autopilot model's clock."""

    show: Show
    drone: int  # 0-based index
    home_enu: np.ndarray
    home_amsl: float
    qx: np.ndarray  # (K,) int64 latitude × 1e7 of every keyframe of this drone
    qy: np.ndarray  # (K,) int64 longitude × 1e7
    qz: np.ndarray  # (K,) float32-exact altitude above home, m
    qe: np.ndarray  # (K, 3) the show-frame position those fields stand for
    items: list[MissionItem] = field(default_factory=list)
    clock: float = -math.inf
    speeds: Speeds = Speeds(0.0, 0.0, 0.0)
    color: tuple[int, int, int] | None = None
    path_t: list[float] = field(default_factory=list)
    path_p: list[np.ndarray] = field(default_factory=list)
    min_slack_s: float = math.inf
    skipped_delays: int = 0
    last_k: int = 0  # keyframe of the last position a nav item named
    item_enu: dict[int, np.ndarray] = field(default_factory=dict)
    fly_vertices: dict[tuple[int, int], np.ndarray] = field(default_factory=dict)
    max_deviation_m: float = math.nan

    @property
    def px4(self) -> bool:
        return self.show.mission.dialect == "px4"

    def add(
        self,
        frame: int,
        command: int,
        p: tuple[float, float, float, float],
        x: int = 0,
        y: int = 0,
        z: float = 0.0,
        enu: np.ndarray | None = None,
    ) -> MissionItem:
        if enu is not None:  # the show-frame point x, y, z stand for (saves a pymap3d call)
            self.item_enu[len(self.items)] = enu
        it = MissionItem(
            seq=len(self.items),
            frame=frame,
            command=command,
            current=1 if not self.items else 0,
            autocontinue=1,
            param1=geodesy.f32(p[0]),
            param2=geodesy.f32(p[1]),
            param3=geodesy.f32(p[2]),
            param4=geodesy.f32(p[3]),
            x=int(x),
            y=int(y),
            z=geodesy.f32(z),
        )
        self.items.append(it)
        return it

    # -- speeds
    def set_speed(self, kind: int, value: float) -> None:
        v = geodesy.f32(value)
        cur = {
            SPEED_TYPE_GROUNDSPEED: self.speeds.xy,
            SPEED_TYPE_CLIMB: self.speeds.up,
            SPEED_TYPE_DESCENT: self.speeds.down,
        }[kind]
        if v == cur:
            return
        if self.px4 and kind != SPEED_TYPE_GROUNDSPEED:
            return  # PX4 ignores climb/descent speed in missions (module docstring)
        self.add(MAV_FRAME_MISSION, MAV_CMD_DO_CHANGE_SPEED, (kind, v, -1.0, 0.0))
        if kind == SPEED_TYPE_GROUNDSPEED:
            self.speeds = Speeds(v, self.speeds.up, self.speeds.down)
        elif kind == SPEED_TYPE_CLIMB:
            self.speeds = Speeds(self.speeds.xy, v, self.speeds.down)
        else:
            self.speeds = Speeds(self.speeds.xy, self.speeds.up, v)

    def command_track_speed(self, v: float, h: float, z: float) -> float:
        """Emit the DO_CHANGE_SPEED items that make the track speed v; return the one in force."""
        need_xy, need_z = v * h, v * abs(z)
        if self.px4:
            # vertical speed is the autopilot's own: pace every leg with the horizontal one
            if h > AXIS_EPS:
                self.set_speed(SPEED_TYPE_GROUNDSPEED, max(need_xy, MIN_SPEED_MS))
            return track_limit(h, z, self.speeds.xy, self.speeds.up, self.speeds.down)
        z_kind = SPEED_TYPE_CLIMB if z > 0 else SPEED_TYPE_DESCENT
        z_cur = self.speeds.up if z > 0 else self.speeds.down
        has_xy, has_z = h > AXIS_EPS, abs(z) > AXIS_EPS
        if has_xy and need_xy >= MIN_SPEED_MS:  # the horizontal speed sets the pace
            self.set_speed(SPEED_TYPE_GROUNDSPEED, need_xy)
            if has_z and z_cur < need_z:
                self.set_speed(z_kind, need_z)
        elif has_z:  # steep or slow: the climb/descent speed sets the pace
            self.set_speed(z_kind, max(need_z, MIN_SPEED_Z_MS))
            if has_xy and self.speeds.xy < need_xy:
                self.set_speed(SPEED_TYPE_GROUNDSPEED, max(need_xy, MIN_SPEED_MS))
        else:
            self.set_speed(SPEED_TYPE_GROUNDSPEED, MIN_SPEED_MS)
        return track_limit(h, z, self.speeds.xy, self.speeds.up, self.speeds.down)

    # -- lights
    def lights(self, rgb: np.ndarray) -> None:
        mode = self.show.mission.lights
        if mode.mode == "off":
            return
        c = (int(rgb[0]), int(rgb[1]), int(rgb[2]))
        if c == self.color:
            return
        if mode.mode == "servo":
            span = mode.pwm_max - mode.pwm_min
            for ch, value, old in zip(
                mode.servo_channels, c, self.color or (-1, -1, -1), strict=True
            ):
                if value != old:
                    pwm = mode.pwm_min + round(span * value / 255.0)
                    self.add(MAV_FRAME_MISSION, MAV_CMD_DO_SET_SERVO, (ch, pwm, 0.0, 0.0))
        else:
            self.add(
                MAV_FRAME_MISSION,
                MAV_CMD_DO_SEND_SCRIPT_MESSAGE,
                (SCRIPT_MESSAGE_COLOR, c[0], c[1], c[2]),
            )
        self.color = c


def _utc_hms(show: Show, t_s: float) -> tuple[int, int, int]:
    when = show.timing.start_utc + dt.timedelta(seconds=round(t_s))
    return when.hour, when.minute, when.second


def _is_whole(t: float) -> bool:
    return abs(t - round(t)) < 1e-6


@dataclass(frozen=True)
class _Run:
    """Keyframes k0..k1 of one rest-to-rest motion; kind "takeoff", "fly" or "land"."""

    k0: int
    k1: int
    kind: str


def _sync_keyframes(choreo: Choreography) -> list[int]:
    """Keyframes where a NAV_DELAY re-synchronises: liftoff and every transition/landing start."""
    segs = choreo.trajectories.segments
    ks = {0}
    for s in segs:
        if s.kind in ("transition", "landing") and _is_whole(s.t_start_s):
            ks.add(int(s.k_start))
    return sorted(ks)


def _runs(p: np.ndarray, k0: int, k1: int) -> list[tuple[int, int]]:
    """Maximal moving stretches (keyframe index ranges) of one drone within [k0, k1]."""
    if k1 <= k0:
        return []
    step = np.linalg.norm(np.diff(p[k0 : k1 + 1], axis=0), axis=1) > STILL_M
    out = []
    k = 0
    n = len(step)
    while k < n:
        if not step[k]:
            k += 1
            continue
        j = k
        while j < n and step[j]:
            j += 1
        out.append((k0 + k, k0 + j))
        k = j
    return out


def _split_takeoff_landing(
    p: np.ndarray, runs: list[tuple[int, int]], first: bool, last: bool, ground_z: float
) -> list[_Run]:
    out = [_Run(a, b, "fly") for a, b in runs]
    if first and out:
        r = out[0]
        xy0 = p[r.k0, :2]
        k = r.k0
        while (
            k < r.k1 and math.hypot(*(p[k + 1, :2] - xy0)) <= VERTICAL_M and p[k + 1, 2] >= p[k, 2]
        ):
            k += 1
        if k > r.k0:
            rest = [_Run(k, r.k1, "fly")] if k < r.k1 else []
            out = [_Run(r.k0, k, "takeoff"), *rest, *out[1:]]
    if last:
        r = out[-1] if out else None
        if r is not None and r.kind == "fly" and abs(p[r.k1, 2] - ground_z) <= 0.05:
            k = r.k1
            while (
                k > r.k0
                and math.hypot(*(p[k - 1, :2] - p[r.k1, :2])) <= VERTICAL_M
                and p[k - 1, 2] >= p[k, 2]
            ):
                k -= 1
            if k == r.k1:  # no vertical tail: the last stretch down is the landing
                k = r.k1 - 1
            head = [_Run(r.k0, k, r.kind)] if k > r.k0 else []
            out = [*out[:-1], *head, _Run(k, r.k1, "land")]
        elif r is None or r.kind != "land":
            # the plan ends in the air: land where it ends, after its last keyframe
            k_end = len(p) - 1
            out = [*out, _Run(k_end, k_end, "land")]
    return out


def _vertices(t: np.ndarray, p: np.ndarray, run: _Run, tol: float) -> np.ndarray:
    """Keyframes kept as waypoints of a run: RDP in space (the shape) joined with RDP on the
    synchronized distance (the timing), both at ``tol`` m; refinement adds more if needed."""
    seg = p[run.k0 : run.k1 + 1]
    shape = rdp(seg, tol)
    timing = rdp_timed(seg, t[run.k0 : run.k1 + 1], TIMING_TOLERANCE_FACTOR * tol)
    return run.k0 + np.union1d(shape, timing)


def _fly_legs(
    b: _Builder, t: np.ndarray, p: np.ndarray, ks: np.ndarray, colors: np.ndarray
) -> None:
    """NAV_WAYPOINTs (with speed and light items) through keyframes ks[1:], from rest to rest."""
    lim = b.show.limits
    acc_xy, acc_z = b.show.mission.wp_accel_ms2, b.show.mission.wp_accel_z_ms2
    kk = np.asarray(ks[1:])
    x, y, z = b.qx[kk], b.qy[kk], b.qz[kk]
    q = np.vstack([b.path_p[-1][None, :], b.qe[kk]])
    seg = np.diff(q, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    keep = lengths > 1e-6
    dirs = [seg[j] / lengths[j] if keep[j] else np.zeros(3) for j in range(len(seg))]
    parts = [axis_parts(d) for d in dirs]
    accels = [track_limit(h, zz, acc_xy, acc_z, acc_z) for h, zz in parts]
    max_speeds = (lim.max_speed_h_ms, lim.max_speed_v_ms, lim.max_speed_v_ms)
    caps = junction_caps(dirs, [max_speeds] * len(dirs), CORNER_S * acc_xy)
    b_end = braking_ends([float(v) for v in lengths], accels, caps)
    u = 0.0
    for j in range(len(seg)):
        h, zz = parts[j]
        k_target = int(ks[j + 1])
        if keep[j]:
            target = float(t[k_target]) - b.clock
            v_max = track_limit(h, zz, lim.max_speed_h_ms, lim.max_speed_v_ms, lim.max_speed_v_ms)
            v_min = min_track_speed(h, zz, vertical_pacing=not b.px4)
            v = solve_speed(u, target, float(lengths[j]), accels[j], b_end[j], v_max, v_min)
            v_act = b.command_track_speed(v, h, zz)
            be = b_end[j]
            if j + 1 < len(seg):
                # the corner ahead is planned with the speeds this leg flies (as the model
                # and the autopilot do), never faster than the next leg allows under them
                hn, zn = parts[j + 1]
                cap = track_limit(hn, zn, b.speeds.xy, b.speeds.up, b.speeds.down)
                be = min(be, cap * cap)
            _, dt_leg, u = leg_profile(u, v_act, float(lengths[j]), accels[j], be)
            b.clock += dt_leg
        b.add(
            MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            MAV_CMD_NAV_WAYPOINT,
            (0.0, b.show.mission.acceptance_radius_m, 0.0, math.nan),
            int(x[j]),
            int(y[j]),
            float(z[j]),
            q[j + 1],
        )
        b.path_t.append(b.clock)
        b.path_p.append(q[j + 1])
        b.last_k = k_target
        b.lights(colors[k_target])


def _held(b: _Builder, hold_s: float) -> float:
    """The hold the autopilot actually does: ArduPilot whole seconds, PX4 decimal (float32)."""
    if hold_s <= 0:
        return 0.0
    return float(math.floor(geodesy.f32(hold_s))) if not b.px4 else geodesy.f32(hold_s)


def _climb_or_descend(b: _Builder, start: np.ndarray, z_end: float, t_end: float) -> float:
    """Time one vertical rest-to-rest move so it ends at ``t_end``; returns its duration."""
    lim = b.show.limits
    dz = z_end - float(start[2])
    length = abs(dz)
    if length <= 1e-6:
        return 0.0
    up = dz > 0
    acc = b.show.mission.wp_accel_z_ms2
    v = solve_speed(0.0, t_end - b.clock, length, acc, 0.0, lim.max_speed_v_ms, MIN_SPEED_Z_MS)
    if not b.px4:
        b.set_speed(SPEED_TYPE_CLIMB if up else SPEED_TYPE_DESCENT, max(v, MIN_SPEED_Z_MS))
    v_act = b.speeds.up if up else b.speeds.down  # PX4: fixed (MPC_TKO_SPEED, MPC_LAND_SPEED)
    return leg_profile(0.0, v_act, length, acc, 0.0)[1]


def _takeoff(b: _Builder, t: np.ndarray, p: np.ndarray, run: _Run) -> None:
    """NAV_TAKEOFF: a vertical climb from the launch slot to the takeoff layer."""
    k = run.k1
    x, y, z = b.qx[k : k + 1], b.qy[k : k + 1], b.qz[k : k + 1]
    start = b.path_p[-1]
    z_end = float(b.home_enu[2] + z[0])
    b.clock += _climb_or_descend(b, start, z_end, float(t[run.k1]))
    b.add(
        MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        MAV_CMD_NAV_TAKEOFF,
        (0.0, 0.0, 0.0, math.nan),
        int(x[0]),
        int(y[0]),
        float(z[0]),
        b.qe[k],
    )
    b.path_t.append(b.clock)
    b.path_p.append(np.array([start[0], start[1], z_end]))
    b.last_k = k


def _land(b: _Builder, t: np.ndarray, p: np.ndarray, run: _Run, rtl: bool) -> None:
    """NAV_LAND at the landing slot (or RTL home): across at the current altitude if the
    vehicle is not above it, then down."""
    k = run.k1
    land_e7 = (int(b.qx[k]), int(b.qy[k]))
    z = b.qz[k : k + 1]
    spot = b.home_enu if rtl else b.qe[k]
    start = b.path_p[-1]
    above = np.array([spot[0], spot[1], start[2]])
    across = math.hypot(*(above - start))
    if across > 1e-6:
        d = (above - start) / across
        h, zz = axis_parts(d)
        v = track_limit(h, zz, b.speeds.xy, b.speeds.up, b.speeds.down)
        a = track_limit(
            h,
            zz,
            b.show.mission.wp_accel_ms2,
            b.show.mission.wp_accel_z_ms2,
            b.show.mission.wp_accel_z_ms2,
        )
        b.clock += leg_profile(0.0, v, across, a, 0.0)[1]
    b.clock += _climb_or_descend(b, above, float(spot[2]), float(t[run.k1]))
    if rtl:
        b.add(MAV_FRAME_MISSION, MAV_CMD_NAV_RETURN_TO_LAUNCH, (0.0, 0.0, 0.0, 0.0))
    else:
        b.add(
            MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            MAV_CMD_NAV_LAND,
            (0.0, 0.0, 0.0, math.nan),
            land_e7[0],
            land_e7[1],
            float(z[0]),
            spot,
        )
    b.path_t.append(b.clock)
    b.path_p.append(spot.copy())


#: Bounds of the derived simplification tolerance (m).
MIN_TOLERANCE_M = 0.02
#: Share of the separation margin the derived tolerance takes: two drones that both stray
#: by the tolerance lose twice it, which stays below the margin.
MARGIN_SHARE = 0.4


def planned_min_separation(choreo: Choreography) -> float:
    """Smallest distance (m) between two drones over the keyframes of the plan."""
    pos = choreo.trajectories.positions
    if pos.shape[0] < 2:
        return math.inf
    from ..parallel import fork_map, split, workers

    parts = workers() if pos.shape[0] * pos.shape[1] >= 500_000 else 1
    return min(fork_map(_min_separation_part, pos, split(pos.shape[1], parts)))


def _min_separation_part(pos: np.ndarray, rng: tuple[int, int]) -> float:
    """planned_min_separation over keyframes rng[0]..rng[1]-1."""
    best = math.inf
    for k in range(*rng):
        pts = pos[:, k]
        if k > 0 and np.array_equal(pts, pos[:, k - 1]):
            continue  # a hold: the same distances as the keyframe before
        # sliding-midpoint trees build faster; neighbours beyond the best so far cannot
        # lower it (the distances found are the same numbers either way)
        tree = cKDTree(pts, balanced_tree=False, compact_nodes=False)
        d, _ = tree.query(pts, k=2, distance_upper_bound=best)
        near = d[:, 1]
        near = near[np.isfinite(near)]
        if len(near):
            best = min(best, float(near.min()))
    return best


def simplify_tolerance(show: Show, choreo: Choreography) -> float:
    """How far (m) a mission's flight may stray from the plan: ``mission.simplify_tolerance_m``,
    or 0.4 × the separation margin of the plan (its smallest keyframe distance minus
    ``limits.min_separation_m``), at most a tenth of the minimum separation, at least 2 cm."""
    if show.mission.simplify_tolerance_m is not None:
        return float(show.mission.simplify_tolerance_m)
    cap = 0.1 * show.limits.min_separation_m
    margin = planned_min_separation(choreo) - show.limits.min_separation_m
    return float(min(cap, max(MIN_TOLERANCE_M, MARGIN_SHARE * margin)))


@dataclass(frozen=True)
class _Geo:
    """Every drone's home and keyframes as the wire carries them, and back in the show frame."""

    hx: np.ndarray  # (N,) int64 home latitude × 1e7
    hy: np.ndarray
    home_amsl: np.ndarray  # (N,) float32-exact
    home_enu: np.ndarray  # (N, 3)
    qx: np.ndarray  # (N, K) int64
    qy: np.ndarray
    qz: np.ndarray  # (N, K) float32-exact, relative to each drone's home
    qe: np.ndarray  # (N, K, 3)


def _quantize(show: Show, choreo: Choreography) -> _Geo:
    """One vectorized pass through pymap3d for the whole fleet (each call costs ~1 ms)."""
    site = show.site
    launch = np.asarray(choreo.launch_positions, dtype=np.float64)
    lat, lon, alt = geodesy.enu_to_geodetic(site, launch)
    hx, hy = geodesy.to_e7(lat), geodesy.to_e7(lon)
    h_amsl = alt.astype(np.float32).astype(np.float64)
    home_enu = geodesy.geodetic_to_enu(site, geodesy.from_e7(hx), geodesy.from_e7(hy), h_amsl)
    pos = choreo.trajectories.positions
    n, k, _ = pos.shape
    lat, lon, alt = geodesy.enu_to_geodetic(site, pos.reshape(-1, 3))
    qx, qy = geodesy.to_e7(lat).reshape(n, k), geodesy.to_e7(lon).reshape(n, k)
    qz = (alt.reshape(n, k) - h_amsl[:, None]).astype(np.float32).astype(np.float64)
    qe = geodesy.geodetic_to_enu(
        site,
        geodesy.from_e7(qx).ravel(),
        geodesy.from_e7(qy).ravel(),
        (h_amsl[:, None] + qz).ravel(),
    ).reshape(n, k, 3)
    return _Geo(hx, hy, h_amsl, home_enu, qx, qy, qz, qe)


class _LazyField:
    """One of _Geo's (N, K) keyframe fields, computed on first use of each entry."""

    def __init__(self, geo: _LazyGeo, name: str) -> None:
        self.geo, self.name = geo, name

    def __getitem__(self, idx: tuple) -> np.ndarray:
        rows, cols = np.broadcast_arrays(*(np.asarray(a, dtype=np.int64) for a in idx))
        self.geo.ensure(rows, cols)
        return getattr(self.geo, "_" + self.name)[rows, cols]


class _LazyGeo:
    """``_quantize``'s result, keyframe fields computed only where a mission names them
    (a drone's items name a few dozen of its hundreds of keyframes). pymap3d works value by
    value, so an entry is the same number whichever batch it was computed in."""

    def __init__(self, show: Show, choreo: Choreography) -> None:
        site = show.site
        self.site = site
        launch = np.asarray(choreo.launch_positions, dtype=np.float64)
        lat, lon, alt = geodesy.enu_to_geodetic(site, launch)
        self.hx, self.hy = geodesy.to_e7(lat), geodesy.to_e7(lon)
        self.home_amsl = alt.astype(np.float32).astype(np.float64)
        self.home_enu = geodesy.geodetic_to_enu(
            site, geodesy.from_e7(self.hx), geodesy.from_e7(self.hy), self.home_amsl
        )
        self.pos = choreo.trajectories.positions
        n, k, _ = self.pos.shape
        # zero-filled: the pages of entries never computed are never touched
        self._qx = np.zeros((n, k), dtype=np.int64)
        self._qy = np.zeros((n, k), dtype=np.int64)
        self._qz = np.zeros((n, k))
        self._qe = np.zeros((n, k, 3))
        self._done = np.zeros((n, k), dtype=bool)
        self.qx, self.qy = _LazyField(self, "qx"), _LazyField(self, "qy")
        self.qz, self.qe = _LazyField(self, "qz"), _LazyField(self, "qe")

    def ensure(self, rows: np.ndarray, cols: np.ndarray) -> None:
        need = ~self._done[rows, cols]
        if not need.any():
            return
        k_count = self._done.shape[1]
        flat = np.unique(rows[need] * k_count + cols[need])
        r, c = np.divmod(flat, k_count)
        lat, lon, alt = geodesy.enu_to_geodetic(self.site, self.pos[r, c])
        qx, qy = geodesy.to_e7(lat), geodesy.to_e7(lon)
        h = self.home_amsl[r]
        qz = (alt - h).astype(np.float32).astype(np.float64)
        qe = geodesy.geodetic_to_enu(self.site, geodesy.from_e7(qx), geodesy.from_e7(qy), h + qz)
        self._qx[r, c], self._qy[r, c], self._qz[r, c], self._qe[r, c] = qx, qy, qz, qe
        self._done[r, c] = True


def _build_drone(
    show: Show,
    choreo: Choreography,
    i: int,
    tol: float,
    geo: _Geo,
    extra: dict[tuple[int, int], set[int]] | None = None,
    cache: dict | None = None,
) -> _Builder:
    traj = choreo.trajectories
    t, p, colors = traj.t, traj.positions[i], traj.colors[i]
    mission = show.mission
    launch = np.asarray(choreo.launch_positions[i], dtype=np.float64)
    hx, hy, home_amsl = int(geo.hx[i]), int(geo.hy[i]), float(geo.home_amsl[i])
    home_enu = geo.home_enu[i]
    b = _Builder(show, i, home_enu, home_amsl, geo.qx[i], geo.qy[i], geo.qz[i], geo.qe[i])
    lim = show.limits
    if not b.px4:
        b.add(
            MAV_FRAME_GLOBAL,
            MAV_CMD_NAV_WAYPOINT,
            (0.0, 0.0, 0.0, 0.0),
            hx,
            hy,
            home_amsl,
            home_enu,
        )
    b.set_speed(SPEED_TYPE_GROUNDSPEED, lim.max_speed_h_ms)
    if not b.px4:
        b.set_speed(SPEED_TYPE_CLIMB, lim.max_speed_v_ms)
        b.set_speed(SPEED_TYPE_DESCENT, lim.max_speed_v_ms)
    else:
        b.speeds = Speeds(
            b.speeds.xy, geodesy.f32(lim.max_speed_v_ms), geodesy.f32(lim.max_speed_v_ms)
        )
    b.lights(colors[0])
    b.path_t.append(0.0)
    b.path_p.append(home_enu)

    if cache is None:
        cache = {}
    if "sections" not in cache:  # the same for every refinement round
        syncs = _sync_keyframes(choreo)
        bounds = [*syncs, len(t) - 1]
        landing_z = float(choreo.landing_positions[i][2])
        cache["sections"] = [
            (
                bounds[m],
                _split_takeoff_landing(
                    p, _runs(p, bounds[m], bounds[m + 1]), m == 0, m == len(syncs) - 1, landing_z
                ),
            )
            for m in range(len(syncs))
        ]
    sections = cache["sections"]
    b.clock = -math.inf
    for m, (ka, runs) in enumerate(sections):
        t_sync = float(t[ka])
        first_start = float(t[runs[0].k0]) if runs else t_sync
        if b.px4:
            if m == 0:
                b.clock = 0.0  # the ground station starts the mission at liftoff
        else:
            wait_to = math.floor(first_start + 1e-6) if runs else t_sync
            slack = wait_to - b.clock
            if m > 0:
                b.min_slack_s = min(b.min_slack_s, slack)
            if m == 0 or slack >= MIN_DELAY_SLACK_S - 1e-6:
                hh, mm, ss = _utc_hms(show, wait_to)
                b.add(MAV_FRAME_MISSION, MAV_CMD_NAV_DELAY, (-1.0, hh, mm, ss))
                b.clock = float(wait_to)
            else:
                # Too little slack for an absolute NAV_DELAY (a missed time waits a day):
                # start on arrival (a zero relative delay, which still stops the vehicle
                # at its last waypoint); the first leg's speed absorbs the difference.
                b.add(MAV_FRAME_MISSION, MAV_CMD_NAV_DELAY, (0.0, -1.0, -1.0, -1.0))
                b.skipped_delays += 1
            b.lights(colors[ka])
        for r_i, run in enumerate(runs):
            nxt_start = None
            if r_i + 1 < len(runs):
                nxt_start = float(t[runs[r_i + 1].k0])
            elif b.px4 and m + 1 < len(sections):
                nk, nruns = sections[m + 1]
                nxt_start = float(t[nruns[0].k0]) if nruns else float(t[nk])
            if run.kind == "takeoff":
                _takeoff(b, t, p, run)
                b.lights(colors[run.k1])
            elif run.kind == "land":
                cmd = MAV_CMD_NAV_RETURN_TO_LAUNCH if mission.end == "rtl" else MAV_CMD_NAV_LAND
                if cmd == MAV_CMD_NAV_RETURN_TO_LAUNCH and (
                    np.linalg.norm(p[run.k1, :2] - launch[:2]) > VERTICAL_M
                ):
                    raise ShowgenError(
                        f"drone {i + 1} lands away from its launch slot, but mission.end: rtl "
                        "returns to the launch slot; use mission.end: land or "
                        "launch.landing: own_slot"
                    )
                _land(b, t, p, run, cmd == MAV_CMD_NAV_RETURN_TO_LAUNCH)
            elif _is_slow(b, t, p, run):
                _hop_and_hold(b, t, p, run, colors)
                if nxt_start is not None:
                    _stop_until(b, nxt_start)
                continue
            else:
                key = ("vertices", run.k0, run.k1)
                if key not in cache:
                    cache[key] = _vertices(t, p, run, tol)
                ks = cache[key]
                if extra and (run.k0, run.k1) in extra:
                    ks = np.union1d(ks, np.fromiter(extra[(run.k0, run.k1)], dtype=int))
                b.fly_vertices[(run.k0, run.k1)] = ks
                _fly_legs(b, t, p, ks, colors)
                if nxt_start is not None:
                    _stop_until(b, nxt_start)
                continue
            if nxt_start is not None and _held(b, nxt_start - b.clock) > 0:
                # a pause after takeoff/land: a hold on a waypoint at the same place
                _hold_here(b, nxt_start)
    return b


#: Planned seconds between the stops of a move slower than the autopilot can fly
#: (ArduPilot holds whole seconds, PX4 decimal ones).
HOP_S = {"ardupilot": 2.0, "px4": 1.0}


def _is_slow(b: _Builder, t: np.ndarray, p: np.ndarray, run: _Run) -> bool:
    """A move whose planned speed is below the slowest the autopilot can be paced at."""
    path = p[run.k0 : run.k1 + 1]
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    chord = path[-1] - path[0]
    n = math.hypot(*chord)
    duration = float(t[run.k1] - t[run.k0])
    if n <= 1e-6 or duration <= 0:
        return False
    h, z = axis_parts(chord / n)
    return length / duration < min_track_speed(h, z, vertical_pacing=not b.px4)


def _hop_and_hold(b: _Builder, t: np.ndarray, p: np.ndarray, run: _Run, colors: np.ndarray) -> None:
    """Fly a too-slow move as hops at the slowest pace, each followed by a hold until its
    planned time: the drone stays near its planned place instead of arriving early. A hop
    is long enough that, flown from rest to rest, it still ends before its planned time."""
    path = p[run.k0 : run.k1 + 1]
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    duration = float(t[run.k1] - t[run.k0])
    chord = path[-1] - path[0]
    h, z = axis_parts(chord / math.hypot(*chord))
    m = b.show.mission
    v_plan = length / duration
    v_min = min_track_speed(h, z, vertical_pacing=not b.px4)
    acc = track_limit(h, z, m.wp_accel_ms2, m.wp_accel_z_ms2, m.wp_accel_z_ms2)
    # rest to rest at v_min over d takes d/v_min + v_min/acc; the plan gives d/v_plan
    d_min = (v_min / acc) / max(1.0 / v_plan - 1.0 / v_min, 1e-9)
    hop_s = max(HOP_S[m.dialect], 1.5 * d_min / v_plan)
    sample = float(t[1] - t[0]) if len(t) > 1 else 1.0
    step = max(1, round(hop_s / sample))
    ks = list(range(run.k0, run.k1, step)) + [run.k1]
    if len(ks) > 2 and ks[-1] - ks[-2] < step / 2:
        ks.pop(-2)  # no stub hop at the end
    for a, c in zip(ks[:-1], ks[1:], strict=True):
        _fly_legs(b, t, p, np.array([a, c]), colors)
        if c != run.k1:
            _stop_until(b, float(t[c]))


#: PX4's shortest hold where the builder needs the vehicle to stop (s).
PX4_MIN_HOLD_S = 0.05


def _stop_until(b: _Builder, until: float) -> None:
    """End the run just flown with a stop, waiting until ``until`` where the autopilot can:
    a hold on its last waypoint (ArduPilot whole seconds, PX4 decimal, at least
    PX4_MIN_HOLD_S), or on ArduPilot, for less than a second, a zero relative NAV_DELAY (a
    waypoint with no hold would be flown through, which is not what was timed)."""
    wait = until - b.clock
    if b.px4:
        held = geodesy.f32(max(wait, PX4_MIN_HOLD_S))
    else:
        held = float(math.floor(geodesy.f32(wait))) if wait > 0 else 0.0
        if held < 1.0:
            b.add(MAV_FRAME_MISSION, MAV_CMD_NAV_DELAY, (0.0, -1.0, -1.0, -1.0))
            return
    idx = len(b.items) - 1
    while b.items[idx].command != MAV_CMD_NAV_WAYPOINT:
        idx -= 1
    last = b.items[idx]
    b.items[idx] = MissionItem(**{**last.__dict__, "param1": held})
    b.clock += held
    b.path_t.append(b.clock)
    b.path_p.append(b.path_p[-1])


def _hold_here(b: _Builder, until: float) -> None:
    """A waypoint where the vehicle is (after takeoff), holding until ``until``."""
    k = b.last_k
    spot = b.qe[k]
    step = math.hypot(*(spot - b.path_p[-1]))
    if step > 1e-6:  # the wire's rounding moves the spot by micrometres: fly it, as it is
        h, z = axis_parts((spot - b.path_p[-1]) / step)
        v = track_limit(h, z, b.speeds.xy, b.speeds.up, b.speeds.down)
        m = b.show.mission
        a = track_limit(h, z, m.wp_accel_ms2, m.wp_accel_z_ms2, m.wp_accel_z_ms2)
        b.clock += leg_profile(0.0, v, step, a, 0.0)[1]
    held = _held(b, until - b.clock)
    b.add(
        MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        MAV_CMD_NAV_WAYPOINT,
        (held, b.show.mission.acceptance_radius_m, 0.0, math.nan),
        int(b.qx[k]),
        int(b.qy[k]),
        float(b.qz[k]),
        spot,
    )
    b.clock += held
    b.path_t.append(b.clock)
    b.path_p.append(spot.copy())


def _check_inputs(show: Show, choreo: Choreography) -> None:
    traj = choreo.trajectories
    n = traj.positions.shape[0]
    if n == 0:
        raise ShowgenError("the choreography has no drones; nothing to write")
    if show.mission.dialect == "px4" and show.mission.lights.mode == "script":
        raise ShowgenError(
            "mission.lights.mode: script needs ArduPilot's Lua scripting (DO_SEND_SCRIPT_MESSAGE); "
            "PX4 has none: use mission.lights.mode: servo or off"
        )
    for s in traj.segments:
        if s.kind == "transition" and not _is_whole(s.t_start_s):
            raise ShowgenError(
                f"transition {s.name!r} starts at {s.t_start_s:.3f} s, not a whole second; "
                "ArduPilot's NAV_DELAY counts whole seconds (the choreography must round starts)"
            )


#: Most rounds of adding waypoints where the flown path strays from the plan.
MAX_REFINE_ROUNDS = 8
#: A refinement round must shrink the largest deviation below this fraction to go on.
REFINE_GAIN = 0.8


def _deviation(show: Show, choreo: Choreography, i: int, b: _Builder) -> np.ndarray:
    """Distance (m) per keyframe between the planned and the modelled flown position."""
    from .reconstruct import fly_mission  # reconstruct imports this module

    home = None
    if b.px4:
        lat, lon, _ = geodesy.enu_to_geodetic(show.site, b.home_enu[None, :])
        home = GeoPoint(
            int(geodesy.to_e7(lat)[0]) / 1e7, int(geodesy.to_e7(lon)[0]) / 1e7, b.home_amsl
        )
    traj = choreo.trajectories
    flown = fly_mission(show, tuple(b.items), home, b.item_enu).positions(traj.t)
    return np.linalg.norm(flown - traj.positions[i], axis=1)


def _build_refined(show: Show, choreo: Choreography, i: int, tol: float, geo: _Geo) -> _Builder:
    """Build drone i, then add waypoints (each with its own speed) inside every leg along
    which the modelled flight strays more than ``tol`` from the plan: the autopilot's ramps
    differ from the planned timing curve, so a long move may need a few speed changes to stay
    on schedule. Keeps the best mission found within the capacity."""
    extra: dict[tuple[int, int], set[int]] = {}
    cache: dict = {}
    b = _build_drone(show, choreo, i, tol, geo, None, cache)
    dev = _deviation(show, choreo, i, b)
    best, best_dev = b, dev

    def fly_max(bb: _Builder, d: np.ndarray) -> float:
        # only what waypoints can mend: takeoff and landing are single commands
        return max((float(d[r[0] : r[1] + 1].max()) for r in bb.fly_vertices), default=0.0)

    budget = show.mission.capacity_items
    for _ in range(MAX_REFINE_ROUNDS):
        added = False
        for run, ks in b.fly_vertices.items():
            for a, c in zip(ks[:-1], ks[1:], strict=True):
                if c - a < 2:
                    continue
                seg = dev[a + 1 : c]
                j = int(np.argmax(seg))
                if seg[j] > tol:
                    extra.setdefault(run, set()).add(int(a + 1 + j))
                    added = True
        if not added:
            break
        nb = _build_drone(show, choreo, i, tol, geo, extra, cache)
        if len(nb.items) > budget:
            break
        b, dev = nb, _deviation(show, choreo, i, nb)
        before, after = fly_max(best, best_dev), fly_max(b, dev)
        if after < before - 1e-6:
            best, best_dev = b, dev
        if after > REFINE_GAIN * before:
            break  # the rest is the autopilot's ramps, which more waypoints do not mend
    best.max_deviation_m = float(best_dev.max())
    return best


#: Seconds a drone must have to spare on reaching an absolute (time-of-day) NAV_DELAY under
#: the autopilot model: the builder keeps at least MIN_DELAY_SLACK_S; less than this means
#: the model and the builder disagree, and a missed time of day waits a whole day.
MIN_DELAY_SPARE_S = MIN_DELAY_SLACK_S


def _delay_spares(show: Show, cols) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(drone, item seq, seconds to spare) of every absolute NAV_DELAY the autopilot model
    reaches (``fleetfly.ItemColumns`` of the missions); none on PX4."""
    from .fleetfly import fly_missions

    if show.mission.dialect != "ardupilot" or cols.drones == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    flight = fly_missions(show, cols)
    return flight.delay_lane, flight.delay_seq, flight.delay_spare_s


def _check_delay_spare(show: Show, missions) -> None:
    """Fly every mission with the autopilot model; refuse if a drone would reach one of its
    absolute NAV_DELAYs late or with less than MIN_DELAY_SPARE_S to spare. ``missions``:
    every drone's items, or their ``fleetfly.ItemColumns``."""
    from .fleetfly import ItemColumns

    cols = missions if isinstance(missions, ItemColumns) else ItemColumns.from_items(missions)
    _refuse_short_delays(*_delay_spares(show, cols))


def _refuse_short_delays(lane: np.ndarray, seq: np.ndarray, spare: np.ndarray) -> None:
    short = np.flatnonzero(spare < MIN_DELAY_SPARE_S - 1e-6)
    if len(short):
        k = int(short[np.argmin(spare[short])])
        i, sq, s = int(lane[k]), int(seq[k]), float(spare[k])
        raise ShowgenError(
            f"drone {i + 1}: the autopilot model reaches its absolute NAV_DELAY (item seq "
            f"{sq}) with {s:.2f} s to spare, {MIN_DELAY_SPARE_S - s:.2f} s short of the "
            f"{MIN_DELAY_SPARE_S:g} s needed (a missed time of day waits a whole day, the "
            "drone hovering in the show); this is a mission-builder bug: report it with the "
            "show, or plan slower moves (choreography limits) to give the drone more slack"
        )


#: Below this many drones the fleet is built in one process (a fork costs more than it saves).
PARALLEL_MIN_DRONES = 2000
#: Pieces of the fleet per worker process.
PIECES_PER_WORKER = 3


@dataclass
class _Part:
    """The missions of drones first..first+n-1, as columns (what a worker sends back)."""

    first: int
    cols: object  # fleetfly.ItemColumns, with the show-frame points of global items
    path_start: np.ndarray
    path_t: np.ndarray
    path_p: np.ndarray
    rtl_away: np.ndarray  # drone indices (whole fleet)
    delays: tuple[np.ndarray, np.ndarray, np.ndarray]  # (drone, seq, spare), whole fleet


def _sub_choreography(choreo: Choreography, a: int, b: int) -> Choreography:
    traj = choreo.trajectories
    return Choreography(
        launch_positions=choreo.launch_positions[a:b],
        landing_positions=choreo.landing_positions[a:b],
        transitions=choreo.transitions,
        trajectories=Trajectories(
            t=traj.t, positions=traj.positions[a:b], colors=traj.colors[a:b], segments=traj.segments
        ),
    )


def _build_part(payload: tuple, rng: tuple[int, int]) -> _Part:
    """Drones rng[0]..rng[1]-1 built as a fleet of their own (every rule is per drone)."""
    from .fleet import build_fleet

    show, choreo, tol, sync_k = payload
    a, b = rng
    sub = (
        _sub_choreography(choreo, a, b)
        if (a, b) != (0, choreo.launch_positions.shape[0])
        else choreo
    )
    res = build_fleet(show, sub, tol, _LazyGeo(show, sub), sync_k)
    cols = res.columns()
    path_start, path_t, path_p = res.paths()
    if show.mission.dialect == "ardupilot":
        lane, seq, spare = res.delays()  # the refinement flew every build already
    else:
        lane, seq, spare = _delay_spares(show, cols)
    cols.enu = None  # the items' show-frame points stay here: only the checks read them
    return _Part(a, cols, path_start, path_t, path_p, res.rtl_away + a, (lane + a, seq, spare))


def build_missions(show: Show, choreo: Choreography) -> tuple[DroneMission, ...]:
    """One timed mission per drone, in drone order (drone id = index + 1).

    Built for the whole fleet at once (``fleet.build_fleet``): the very items the per-drone
    builder (``_build_refined``, kept as the reference) makes, thousands of times faster;
    a large fleet is split between the machine's cores (``showgen.parallel``).
    """
    from ..parallel import fork_map, split, workers

    _check_inputs(show, choreo)
    tol = simplify_tolerance(show, choreo)
    n = choreo.trajectories.positions.shape[0]
    # more pieces than workers: the items of a finished piece are made here while the
    # workers build the next ones
    parts_n = PIECES_PER_WORKER * workers() if n >= PARALLEL_MIN_DRONES else 1
    payload = (show, choreo, tol, _sync_keyframes(choreo))
    made = fork_map(_build_part, payload, split(n, parts_n), then=_with_items)
    parts = [p for p, _ in made]
    capacity = show.mission.capacity_items
    counts = np.concatenate([np.diff(p.cols.start) for p in parts])
    over = np.flatnonzero(counts > capacity)
    rtl_away = np.concatenate([p.rtl_away for p in parts])
    bad = sorted({*rtl_away.tolist(), *over.tolist()})
    if bad:
        i = int(bad[0])
        if i in set(rtl_away.tolist()):
            raise ShowgenError(
                f"drone {i + 1} lands away from its launch slot, but mission.end: rtl "
                "returns to the launch slot; use mission.end: land or "
                "launch.landing: own_slot"
            )
        raise ShowgenError(
            f"drone {i + 1}: its mission needs {counts[i]} items at simplification "
            f"tolerance {tol:g} m, more than mission.capacity_items = "
            f"{capacity}; raise the capacity (ArduPilot with SD "
            "storage holds more), raise mission.simplify_tolerance_m (keep it below the "
            "separation margin) or plan straight paths (choreography.planner: straight)"
        )
    _refuse_short_delays(*(np.concatenate([p.delays[c] for p in parts]) for c in range(3)))
    out = []
    for part, items in made:
        for d in range(part.cols.drones):
            i = part.first + d
            net, sysid = network_of(i + 1, show.fleet.drones_per_network)
            ps, pe = int(part.path_start[d]), int(part.path_start[d + 1])
            out.append(
                DroneMission(
                    drone_id=i + 1,
                    network=net,
                    sysid=sysid,
                    waypoints_t=part.path_t[ps:pe].copy(),
                    waypoints=part.path_p[ps:pe].copy(),
                    items=items[d],
                )
            )
    return tuple(out)


def _with_items(part: _Part) -> tuple[_Part, list[tuple[MissionItem, ...]]]:
    from .fleet import items_of

    return part, [items_of(part.cols, d) for d in range(part.cols.drones)]


def build_missions_per_drone(show: Show, choreo: Choreography) -> tuple[DroneMission, ...]:
    """The reference builder, one drone at a time (what ``build_missions`` must equal)."""
    _check_inputs(show, choreo)
    tol = simplify_tolerance(show, choreo)
    geo = _quantize(show, choreo)
    out = []
    n = choreo.trajectories.positions.shape[0]
    for i in range(n):
        b = _build_refined(show, choreo, i, tol, geo)
        if len(b.items) > show.mission.capacity_items:
            raise ShowgenError(
                f"drone {i + 1}: its mission needs {len(b.items)} items at simplification "
                f"tolerance {tol:g} m, more than mission.capacity_items = "
                f"{show.mission.capacity_items}; raise the capacity (ArduPilot with SD "
                "storage holds more), raise mission.simplify_tolerance_m (keep it below the "
                "separation margin) or plan straight paths (choreography.planner: straight)"
            )
        net, sysid = network_of(i + 1, show.fleet.drones_per_network)
        out.append(
            DroneMission(
                drone_id=i + 1,
                network=net,
                sysid=sysid,
                waypoints_t=np.asarray(b.path_t, dtype=np.float64),
                waypoints=np.asarray(b.path_p, dtype=np.float64),
                items=tuple(b.items),
            )
        )
    return tuple(out)


def mission_stats(missions: tuple[DroneMission, ...]) -> dict:
    """Figures for report.json: item counts and the networks the fleet uses."""
    counts = [len(m.items) for m in missions]
    nets: dict[int, list[int]] = {}
    for m in missions:
        nets.setdefault(m.network, []).append(m.sysid)
    return {
        "mission_items_max": max(counts, default=0),
        "mission_items_total": int(sum(counts)),
        "mission_items_mean": (sum(counts) / len(counts)) if counts else 0.0,
        "networks": [
            {"network": k, "sysids": [min(v), max(v)], "drones": len(v)}
            for k, v in sorted(nets.items())
        ],
    }
