"""A move as waypoint legs flown rest to rest, each leg of every drone in one time slot
(``plan_legs``), retimed until every autopilot of the parameter spread flies within
``SPREAD_DEVIATION_M`` of the plan."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..autopilot import scurve, tracks
from ..autopilot.params import (
    LOOP_DT_S,
    WP_SPEED_MIN_MS,
    CopterParams,
    spread_corners,
)
from ..config import Show
from ..parallel import fork_map, split, workers
from .common import (
    FLAT_FRACTION,
    NONBINDING_FACTOR,
    NONBINDING_PLUS_MS,
    PAUSE_MS,
    PAUSE_S,
    SPREAD_DEVIATION_TARGET_M,
    copter_params,
)


@dataclass(frozen=True)
class MoveLegs:
    """One move of the fleet as rest-to-rest legs, leg j of every drone in one time slot.

    ``waypoints_m`` (N, W+1, 3): drone i flies waypoint 0 -> 1 -> ... -> W; a zero-length
    leg is not flown (no item). ``speed_xy_ms``/``speed_up_ms``/``speed_dn_ms`` (N, W) the
    commanded speeds (float32 values, as DO_CHANGE_SPEED stores them); ``track_speed_ms``
    (N, W) the along-track speed each leg is built with; ``durations_s`` (N, W) nominal leg
    durations; ``wait_ms`` (N, W) the relative NAV_DELAY (whole ms, 0 = none) before each
    flown leg, which starts each drone's leg j centred in the slot of the slowest;
    ``arrival_s`` (N,) nominal arrival after the move's start; ``duration_s`` the nominal
    move (the slowest drone); ``worst_duration_s`` / ``worst_corner`` the slowest over the
    parameter spread.
    """

    waypoints_m: np.ndarray
    speed_xy_ms: np.ndarray
    speed_up_ms: np.ndarray
    speed_dn_ms: np.ndarray
    track_speed_ms: np.ndarray
    durations_s: np.ndarray
    wait_ms: np.ndarray
    arrival_s: np.ndarray
    duration_s: float
    worst_duration_s: float
    worst_corner: str
    #: (N, 3) show-frame metres per metre of ArduPilot's local frame (east, north, up) at
    #: each drone's home: the legs are built in ArduPilot's metres (``autopilot.location``)
    frame_scale: np.ndarray | None = None
    #: the fraction of the show's speed limits the move ended up timed at
    speed_scale: float = 1.0
    _legs: tuple[scurve.SCurveLegs, ...] = field(default=(), repr=False, compare=False)

    @property
    def waypoints_ap(self) -> np.ndarray:
        """(N, W+1, 3) the waypoints in ArduPilot's metres (offsets from the show frame's
        origin scaled per drone: only differences matter to a leg)."""
        if self.frame_scale is None:
            return self.waypoints_m
        return self.waypoints_m / self.frame_scale[:, None, :]

    @property
    def leg_count(self) -> int:
        return self.waypoints_m.shape[1] - 1

    def moving(self) -> np.ndarray:
        """(N, W) bool: legs with length (a zero-length leg is not flown)."""
        return _moving(self.waypoints_m)

    def rows(self, lo: int, hi: int) -> MoveLegs:
        """Drones ``lo..hi-1`` of the move (the move's durations stay the whole fleet's)."""
        cut = lambda a: None if a is None else a[lo:hi]  # noqa: E731
        return replace(
            self,
            **{
                f: cut(getattr(self, f))
                for f in (
                    "waypoints_m",
                    "speed_xy_ms",
                    "speed_up_ms",
                    "speed_dn_ms",
                    "track_speed_ms",
                    "durations_s",
                    "wait_ms",
                    "arrival_s",
                    "frame_scale",
                )
            },
            _legs=tuple(legs.take(slice(lo, hi)) for legs in self._legs),
        )

    def leg_starts_s(self) -> np.ndarray:
        """(N, W) nominal start of each leg after the move's start."""
        return _starts(self.durations_s, self.wait_ms, self.moving())

    def positions(self, t_local_s: np.ndarray) -> np.ndarray:
        """(N, k, 3) nominal positions at times after the move's start."""
        t = np.asarray(t_local_s, dtype=np.float64)
        n = self.waypoints_m.shape[0]
        out = np.broadcast_to(self.waypoints_m[:, :1, :], (n, len(t), 3)).copy()
        starts = self.leg_starts_s()
        moving = self.moving()
        for j, legs in enumerate(self._legs):
            tau = t[None, :] - starts[:, j : j + 1]
            active = (tau >= 0.0) & moving[:, j : j + 1]
            if not active.any():
                continue
            s = legs.sample_pos(np.clip(tau, 0.0, None))
            frac = (
                np.minimum(s, legs.length_m[:, None])
                / np.where(legs.length_m > 0, legs.length_m, 1.0)[:, None]
            )
            a, b = self.waypoints_m[:, j], self.waypoints_m[:, j + 1]
            p = a[:, None, :] + frac[..., None] * (b - a)[:, None, :]
            np.copyto(out, p, where=active[..., None])
        return out


def delay_wait_s(wait_ms: np.ndarray) -> np.ndarray:
    """What ArduCopter waits for relative NAV_DELAYs of ``wait_ms`` (0 = no NAV_DELAY):
    ``verify_nav_delay`` completes at the first loop tick after more than that."""
    ms = np.asarray(wait_ms, dtype=np.float64)
    return np.where(ms > 0, (np.floor(ms / (LOOP_DT_S * 1000.0) + 1e-9) + 1) * LOOP_DT_S, 0.0)


def _moving(waypoints: np.ndarray) -> np.ndarray:
    d = np.diff(waypoints, axis=1)
    return np.einsum("nwk,nwk->nw", d, d) > scurve.FLT_EPS


def _starts(durations: np.ndarray, wait_ms: np.ndarray, moving: np.ndarray) -> np.ndarray:
    """(N, W) each leg's start: after the previous flown leg and this leg's wait."""
    spans = delay_wait_s(wait_ms) + np.where(moving, durations, 0.0)
    return np.cumsum(spans, axis=1) - np.where(moving, durations, 0.0)


def _unit_parts(delta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(length, horizontal fraction, vertical fraction signed) of (..., 3) displacements."""
    length = np.linalg.norm(delta, axis=-1)
    safe = np.where(length > 0.0, length, 1.0)
    h = np.hypot(delta[..., 0], delta[..., 1]) / safe
    z = delta[..., 2] / safe
    return length, h, z


def _axis_speeds(v: np.ndarray, h: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, ...]:
    """Commanded (xy, up, dn) float32 speeds that build track speed ``v`` on a leg with
    horizontal and vertical fractions ``h``, ``z`` (module docstring). The horizontal axis
    binds on a mostly horizontal leg unless that would ask less than WPNAV_WP_SPEED_MIN
    of it while the leg climbs or descends measurably; a flat leg slower than that is flown
    at the minimum (``plan_legs`` then delays its start)."""
    flat = np.abs(z) < FLAT_FRACTION
    horizontal = flat | ((h >= np.abs(z)) & (v * h >= WP_SPEED_MIN_MS))
    loose = lambda c: NONBINDING_FACTOR * v * c + NONBINDING_PLUS_MS  # noqa: E731
    xy = np.where(
        horizontal, np.maximum(v * h, WP_SPEED_MIN_MS), np.maximum(loose(h), WP_SPEED_MIN_MS)
    )
    up = np.where(~horizontal & (z > 0), v * np.abs(z), loose(np.abs(z)))
    dn = np.where(~horizontal & (z < 0), v * np.abs(z), loose(np.abs(z)))
    f32 = lambda a: a.astype(np.float32).astype(np.float64)  # noqa: E731
    return f32(xy), f32(up), f32(dn)


def _build(
    waypoints: np.ndarray, v: np.ndarray, params: CopterParams, limits_v: np.ndarray
) -> tuple[tuple[np.ndarray, ...], tuple[scurve.SCurveLegs, ...], np.ndarray]:
    """Speeds, S-curves and durations (N, W) for per-drone track speeds ``v`` (N,)."""
    delta = np.diff(waypoints, axis=1)
    _, h, z = _unit_parts(delta)
    xy, up, dn = _axis_speeds(np.minimum(v[:, None], limits_v), h, z)
    legs, dur = _legs_for(waypoints, xy, up, dn, params)
    return (xy, up, dn), legs, dur


def _legs_for(
    waypoints: np.ndarray,
    xy: np.ndarray,
    up: np.ndarray,
    dn: np.ndarray,
    params: CopterParams,
) -> tuple[tuple[scurve.SCurveLegs, ...], np.ndarray]:
    """Every leg's S-curve (``SCurve::calculate_track``) with the commanded speeds (N, W)
    and the autopilot's accelerations, jerk and snap; durations (N, W)."""
    jerk, snap = tracks.jerk_and_snap(params)
    legs = []
    dur = np.zeros(xy.shape)
    for j in range(xy.shape[1]):
        lj = scurve.build_tracks(
            waypoints[:, j],
            waypoints[:, j + 1],
            xy[:, j],
            up[:, j],
            dn[:, j],
            params.wpnav_accel_mss,
            params.wpnav_accel_z_mss,
            jerk,
            snap,
        )
        legs.append(lj)
        dur[:, j] = lj.duration_s
    return tuple(legs), dur


def _leg_durations(
    waypoints: np.ndarray, v: np.ndarray, params: CopterParams, limits_v: np.ndarray
) -> np.ndarray:
    """(N,) durations of one leg per drone (N, 2, 3) at track speeds ``v`` (the commanded
    float32 axis speeds those make; the S-curves' end times without their tables)."""
    _, h, z = _unit_parts(np.diff(waypoints, axis=1))
    xy, up, dn = _axis_speeds(np.minimum(v[:, None], limits_v), h, z)
    jerk, snap = tracks.jerk_and_snap(params)
    return scurve.track_durations(
        waypoints[:, 0],
        waypoints[:, 1],
        xy[:, 0],
        up[:, 0],
        dn[:, 0],
        params.wpnav_accel_mss,
        params.wpnav_accel_z_mss,
        jerk,
        snap,
    )


def _leg_limits(
    wp2: np.ndarray, speed_h_ms: float, speed_v_ms: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(fastest track speed (N,), per-axis limits (N, 1), vertical fraction (N,)) of one
    leg of every drone (N, 2, 3) at the given speed limits."""
    delta = wp2[:, 1] - wp2[:, 0]
    limits_v = scurve.kinematic_limit(delta[:, None, :], speed_h_ms, speed_v_ms, speed_v_ms)
    fastest = np.where(limits_v[:, 0] > 0, limits_v[:, 0], 1.0)
    return fastest, limits_v, delta


def _slot_s(wp2: np.ndarray, speed_h_ms: float, speed_v_ms: float, params: CopterParams) -> float:
    """The slot of one leg: the slowest drone's duration at the speed limits."""
    fastest, limits_v, _ = _leg_limits(wp2, speed_h_ms, speed_v_ms)
    return float(_leg_durations(wp2, fastest, params, limits_v).max(initial=0.0))


def _solve_leg(
    wp2: np.ndarray, speed_h_ms: float, speed_v_ms: float, params: CopterParams, target: float
) -> np.ndarray:
    """Track speeds (N,) for one leg of every drone (N, 2, 3) so each lasts ``target`` (the
    slot, :func:`_slot_s`) at the given per-axis limits, or as near as ArduCopter allows."""
    fastest, limits_v, delta = _leg_limits(wp2, speed_h_ms, speed_v_ms)
    _, h, z = _unit_parts(delta[:, None, :])
    lo, hi = np.zeros(len(wp2)), fastest.copy()
    safe_limits = np.maximum(limits_v, 1e-9)
    for _ in range(22):  # bisection per drone (to 2e-7 of the bracket): durations fall with speed
        mid = 0.5 * (lo + hi)
        ok = _leg_durations(wp2, np.maximum(mid, 1e-3), params, safe_limits) <= target
        hi = np.where(ok, mid, hi)
        lo = np.where(ok, lo, mid)
    # ArduCopter ignores a horizontal speed under 20 cm/s: a flat leg is never slower
    floor_v = np.where(np.abs(z) < FLAT_FRACTION, WP_SPEED_MIN_MS / np.where(h > 0, h, 1.0), 0.0)
    v = np.maximum(
        np.minimum(np.maximum(hi, 1e-3)[:, None], limits_v), np.minimum(floor_v, limits_v)
    )
    return v[:, 0]


def _solve_rows(
    payload: tuple[np.ndarray, float, float, CopterParams, np.ndarray], rows: tuple[int, int]
) -> np.ndarray:
    """(rows, W) track speeds of drones ``rows`` for every leg (one worker's share)."""
    wp, speed_h_ms, speed_v_ms, params, slots = payload
    part = wp[rows[0] : rows[1]]
    out = np.zeros((part.shape[0], part.shape[1] - 1))
    for j in range(out.shape[1]):
        out[:, j] = _solve_leg(part[:, j : j + 2], speed_h_ms, speed_v_ms, params, slots[j])
    return out


#: From this many drones a move's timing runs on every core: its drones are split among
#: forked workers (each drone's legs are solved and sampled on their own, so the result
#: is the same to the bit); below, forking costs more than it saves.
PARALLEL_MIN_DRONES = 2000


def _row_parts(n: int) -> list[tuple[int, int]]:
    """Drone ranges for the workers (one range: work here)."""
    return split(n, workers()) if n >= PARALLEL_MIN_DRONES else [(0, n)]


#: Each retiming round lowers a move's speed limits by this factor.
RETIME_FACTOR = 0.85
RETIME_ROUNDS = 14
#: Bisection steps between the last speed too fast for the spread and the first that fits.
RETIME_REFINE = 3


def plan_legs(
    waypoints_m: np.ndarray,
    show: Show,
    params: CopterParams | None = None,
    frame_scale: np.ndarray | None = None,
    speed_scale: float = 1.0,
) -> MoveLegs:
    """Time a move given as waypoints (N, W+1, 3): leg j of every drone in one slot as long as
    the slowest drone's leg j at the move's speed limits (nominal autopilot), each drone's
    leg centred in its slot; the limits start at the show's and are lowered until every
    autopilot of the parameter spread flies within ``SPREAD_DEVIATION_M`` of the plan.

    Parameters
    ----------
    waypoints_m : (N, W+1, 3) show-frame metres; drone i's legs in order.
    show : the validated show (speed limits, autopilot accelerations).
    params : the autopilot's parameters (default: ``copter_params(show)``).
    frame_scale : (N, 3) show-frame metres per ArduPilot metre at each drone's home
        (``mission.geodesy.ardupilot_frame_scale``); None: the two frames taken as one.
    speed_scale : the first speed limits tried, as a fraction of the show's.

    Returns
    -------
    MoveLegs
    """
    params = params or copter_params(show)
    wp = np.asarray(waypoints_m, dtype=np.float64)
    wp_ap = wp if frame_scale is None else wp / frame_scale[:, None, :]
    lim = show.limits
    scale = speed_scale

    def plan(at: float) -> tuple[MoveLegs, float]:
        legs = _plan_at(wp_ap, lim.max_speed_h_ms * at, lim.max_speed_v_ms * at, params)
        legs = replace(legs, waypoints_m=wp, frame_scale=frame_scale, speed_scale=at)
        return legs, spread_deviation_m(legs, params, show.choreography.sample_s)

    too_fast = None
    for _ in range(RETIME_ROUNDS):
        legs, dev = plan(scale)
        if dev <= SPREAD_DEVIATION_TARGET_M:
            break
        too_fast = scale
        # the lead of a faster autopilot grows about as v^1.5 (v x the difference of the
        # speed-up times, each ~ sqrt(v / jerk)): step there at once, then by RETIME_FACTOR
        step = (0.97 * SPREAD_DEVIATION_TARGET_M / dev) ** (2.0 / 3.0)
        scale *= min(RETIME_FACTOR, step)
    if too_fast is not None and dev <= SPREAD_DEVIATION_TARGET_M:
        # the step may land well below the fastest speed that fits: close in on it
        lo, hi = scale, too_fast
        for _ in range(RETIME_REFINE):
            mid = 0.5 * (lo + hi)
            cand, cdev = plan(mid)
            if cdev <= SPREAD_DEVIATION_TARGET_M:
                lo, legs = mid, cand
            else:
                hi = mid
    return legs


def corner_positions(legs: MoveLegs, params: CopterParams, t_local_s: np.ndarray) -> np.ndarray:
    """(N, k, 3) where an autopilot with ``params`` flies the move's commands (the same
    speeds and relative NAV_DELAYs; its own jerk and snap)."""
    built, dur = _legs_for(
        legs.waypoints_ap, legs.speed_xy_ms, legs.speed_up_ms, legs.speed_dn_ms, params
    )
    dur = np.where(legs.moving(), dur, 0.0)
    other = MoveLegs(
        **{
            **{f: getattr(legs, f) for f in legs.__dataclass_fields__ if f != "_legs"},
            "durations_s": dur,
        },
        _legs=built,
    )
    return other.positions(t_local_s)


def corner_durations(legs: MoveLegs, params: CopterParams) -> tuple[float, np.ndarray]:
    """(the slowest drone's arrival, (N, W) leg durations) when an autopilot with ``params``
    flies the move's commands."""
    _, dur = _legs_for(
        legs.waypoints_ap, legs.speed_xy_ms, legs.speed_up_ms, legs.speed_dn_ms, params
    )
    moving = legs.moving()
    dur = np.where(moving, dur, 0.0)
    ends = _starts(dur, legs.wait_ms, moving) + dur
    return float(ends.max(initial=0.0)), dur


def spread_deviation_m(legs: MoveLegs, params: CopterParams, sample_s: float) -> float:
    """The farthest any autopilot of the spread (its jerk and snap) strays from the plan (m)."""
    t = np.arange(0.0, legs.worst_duration_s + sample_s, sample_s)
    parts = fork_map(_deviation_rows, (legs, params, t), _row_parts(legs.waypoints_m.shape[0]))
    return max(parts, default=0.0)


def _deviation_rows(
    payload: tuple[MoveLegs, CopterParams, np.ndarray], rows: tuple[int, int]
) -> float:
    """:func:`spread_deviation_m` over drones ``rows`` (one worker's share)."""
    whole, params, t = payload
    legs = whole.rows(*rows)
    plan = legs.positions(t)
    worst = 0.0
    seen = {tracks.jerk_and_snap(params)}
    for corner in spread_corners(params):
        key = tracks.jerk_and_snap(corner.params)
        if key in seen:
            continue
        seen.add(key)
        flown = corner_positions(legs, corner.params, t)
        worst = max(worst, float(np.linalg.norm(flown - plan, axis=2).max(initial=0.0)))
    return worst


def _plan_at(
    wp: np.ndarray, speed_h_ms: float, speed_v_ms: float, params: CopterParams
) -> MoveLegs:
    n, w = wp.shape[0], wp.shape[1] - 1
    delta = np.diff(wp, axis=1)
    slots = np.array([_slot_s(wp[:, j : j + 2], speed_h_ms, speed_v_ms, params) for j in range(w)])
    payload = (wp, speed_h_ms, speed_v_ms, params, slots)
    vv = np.concatenate(fork_map(_solve_rows, payload, _row_parts(n)), axis=0)
    (xy, up, dn), legs, dur = _build(wp, vv.max(axis=1, initial=0.0), params, vv)
    track = scurve.kinematic_limit(delta, xy, up, dn)
    moving = _moving(wp)
    dur = np.where(moving, dur, 0.0)
    # slot j starts when slot j-1 ends plus the pause (DOs run while the drones stand still)
    slot_start = np.concatenate([[0.0], np.cumsum(slots + PAUSE_S)[:-1]]) if w else np.zeros(0)
    want = slot_start[None, :] + 0.5 * (slots[None, :] - dur)  # centred in the slot
    wait_ms = np.zeros((n, w), dtype=np.int64)
    end = np.zeros(n)  # where each drone's previous flown leg ends (nominal)
    flown_before = np.zeros(n, dtype=bool)
    for j in range(w):
        ms = np.floor(np.maximum(want[:, j] - end, 0.0) * 1000.0).astype(np.int64)
        # between two flown legs always a stop long enough for its speed commands
        ms = np.where(flown_before, np.maximum(ms, PAUSE_MS), ms)
        wait_ms[:, j] = np.where(moving[:, j], ms, 0)
        end = np.where(moving[:, j], end + delay_wait_s(wait_ms[:, j]) + dur[:, j], end)
        flown_before |= moving[:, j]
    arrival = end
    worst, corner = _worst_over_spread(wp, (xy, up, dn), wait_ms, params)
    nominal = float(arrival.max(initial=0.0))
    return MoveLegs(
        waypoints_m=wp,
        speed_xy_ms=xy,
        speed_up_ms=up,
        speed_dn_ms=dn,
        track_speed_ms=np.where(moving, track, 0.0),
        durations_s=dur,
        wait_ms=wait_ms,
        arrival_s=arrival,
        duration_s=nominal,
        worst_duration_s=max(worst, nominal),
        worst_corner=corner,
        _legs=legs,
    )


def _worst_over_spread(
    wp: np.ndarray, speeds: tuple[np.ndarray, ...], wait_ms: np.ndarray, params: CopterParams
) -> tuple[float, str]:
    """The slowest arrival over the spread's corners (their jerk and snap differ; the
    commanded speeds and relative NAV_DELAYs are the same)."""
    worst, name = 0.0, "nominal"
    seen: set[tuple[float, float]] = set()
    moving = _moving(wp)
    for corner in spread_corners(params):
        key = tracks.jerk_and_snap(corner.params)
        if key in seen:
            continue
        seen.add(key)
        _, dur = _legs_for(wp, *speeds, corner.params)
        ends = _starts(dur, wait_ms, moving) + np.where(moving, dur, 0.0)
        d = float(ends.max(initial=0.0))
        if d > worst:
            worst, name = d, corner.name
    return worst, name
