"""Waypoint navigation as ArduCopter 4.5 runs it: ``libraries/AC_WPNav/AC_WPNav.cpp``.

- :class:`WPNavParams`: the parameters the S-curve uses, with ArduCopter 4.5 defaults, in SI.
  :meth:`WPNavParams.from_ardupilot` / :meth:`WPNavParams.to_ardupilot` are the one place
  where ArduPilot's units (cm, cm/s, cm/s/s, deg/s, cdeg/s/s) are converted.
- :func:`scurve_jerk_snap`: ``AC_WPNav::calc_scurve_jerk_and_snap``.
- :func:`corner_accel_mss`: ``AC_WPNav::get_corner_acceleration``.
- :func:`fly_legs`: straight fly-through legs, time-stepped at the main-loop rate as
  ``AC_WPNav::advance_wp_target_along_track`` calls ``SCurve::advance_target_along_track``
  (prev / this / next leg blending), with ArduCopter's loop order (``ModeAuto::run``:
  ``mission.update()`` first, then ``wp_run()``).

Assumed: the vehicle tracks its target (``_track_scalar_dt`` = 1: the 5 % slack above
real speed saturates at 1), no terrain following, speed changes only through
``set_speed_max`` (``set_speed_xy`` rescales ``_offset_vel`` with the speed, so the
``vel_scaler_dt`` time scale stays 1), straight legs only (no splines, no arcs).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from showgen.autopilot.scurve import FLT_EPS, SCurve

#: ``GRAVITY_MSS`` (libraries/AP_Math/definitions.h).
GRAVITY_MSS = 9.80665
#: ``WPNAV_ACCELERATION``: used when WPNAV_ACCEL is not positive, m/s^2.
WPNAV_ACCELERATION_MSS = 2.5
#: ``WPNAV_WP_SPEED_MIN``: ``set_speed_xy`` ignores slower speeds (4.5: 20 cm/s; 4.6: 10 cm/s).
WPNAV_SPEED_MIN_MS = {"4.5": 0.20, "4.6": 0.10}
#: ``WPNAV_WP_RADIUS_MIN``: WPNAV_RADIUS is raised to this in ``wp_and_spline_init``, m.
WPNAV_RADIUS_MIN_M = 0.05


@dataclass(frozen=True)
class WPNavParams:
    """Parameters of waypoint flight, SI, defaults those of ArduCopter 4.5.

    Defaults from the ``AP_GROUPINFO`` tables: ``AC_WPNav.cpp`` (WPNAV_SPEED 1000 cm/s,
    SPEED_UP 250, SPEED_DN 150, ACCEL 250 cm/s/s, ACCEL_Z 100, JERK 1 m/s/s/s, RADIUS 200 cm,
    ACCEL_C 0 = twice WPNAV_ACCEL), ``AC_AttitudeControl.cpp`` (ATC_INPUT_TC 0.15 s for
    Copter, ATC_RATE_R/P_MAX 0 = unlimited, ATC_ACCEL_R/P_MAX 110000 cdeg/s/s) and
    ``AP_Scheduler.cpp`` (SCHED_LOOP_RATE 400 Hz).
    """

    speed_xy_ms: float = 10.0
    speed_up_ms: float = 2.5
    speed_down_ms: float = 1.5
    accel_xy_mss: float = 2.5
    accel_z_mss: float = 1.0
    jerk_msss: float = 1.0
    radius_m: float = 2.0
    accel_c_mss: float = 0.0
    input_tc_s: float = 0.15
    rate_r_max_degs: float = 0.0
    rate_p_max_degs: float = 0.0
    accel_r_max_degss: float = 1100.0
    accel_p_max_degss: float = 1100.0
    loop_rate_hz: float = 400.0

    #: ArduPilot name -> (field, factor from ArduPilot's unit to ours).
    _AP = {
        "WPNAV_SPEED": ("speed_xy_ms", 0.01),
        "WPNAV_SPEED_UP": ("speed_up_ms", 0.01),
        "WPNAV_SPEED_DN": ("speed_down_ms", 0.01),
        "WPNAV_ACCEL": ("accel_xy_mss", 0.01),
        "WPNAV_ACCEL_Z": ("accel_z_mss", 0.01),
        "WPNAV_JERK": ("jerk_msss", 1.0),
        "WPNAV_RADIUS": ("radius_m", 0.01),
        "WPNAV_ACCEL_C": ("accel_c_mss", 0.01),
        "ATC_INPUT_TC": ("input_tc_s", 1.0),
        "ATC_RATE_R_MAX": ("rate_r_max_degs", 1.0),
        "ATC_RATE_P_MAX": ("rate_p_max_degs", 1.0),
        "ATC_ACCEL_R_MAX": ("accel_r_max_degss", 0.01),
        "ATC_ACCEL_P_MAX": ("accel_p_max_degss", 0.01),
        "SCHED_LOOP_RATE": ("loop_rate_hz", 1.0),
    }

    @classmethod
    def from_ardupilot(cls, params: Mapping[str, float]) -> WPNavParams:
        """From ArduPilot parameter values in ArduPilot's units; missing names keep defaults."""
        kw = {f: float(params[name]) * k for name, (f, k) in cls._AP.items() if name in params}
        return cls(**kw)

    def to_ardupilot(self) -> dict[str, float]:
        """ArduPilot parameter values in ArduPilot's units."""
        return {name: getattr(self, f) / k for name, (f, k) in self._AP.items()}

    @property
    def wp_accel_mss(self) -> float:
        """``AC_WPNav::get_wp_acceleration``: WPNAV_ACCEL, or 250 cm/s/s if not positive."""
        return self.accel_xy_mss if self.accel_xy_mss >= FLT_EPS else WPNAV_ACCELERATION_MSS

    @property
    def dt_s(self) -> float:
        """Main-loop period (``AC_PosControl::get_dt``), s."""
        return 1.0 / self.loop_rate_hz


def scurve_jerk_snap(p: WPNavParams) -> tuple[float, float]:
    """(jerk m/s^3, snap m/s^4) of every leg: ``AC_WPNav::calc_scurve_jerk_and_snap``.

    ``jerk = min(WPNAV_JERK, g*radians(min(ATC_RATE_R_MAX, ATC_RATE_P_MAX)))`` (the rate term
    only if not zero); ``snap = 0.5 * min(jerk*pi/(2*max(ATC_INPUT_TC, 0.1)),
    g*radians(min(ATC_ACCEL_R_MAX, ATC_ACCEL_P_MAX)))`` (the accel term only if positive).
    So the jerk rise time ``tj = jerk*pi/(2*snap)`` is ``2*max(ATC_INPUT_TC, 0.1)`` unless
    the angular-acceleration limit binds. A WPNAV_JERK that is not positive is set to
    WPNAV_ACCEL by ``wp_and_spline_init`` — numerically, in cm/s/s (250 by default), i.e. a
    jerk 100x larger than meant; kept as ArduPilot does it.

    Parameters
    ----------
    p : WPNavParams
        WPNAV_JERK (m/s³), WPNAV_ACCEL (m/s²), ATC_RATE_R/P_MAX (deg/s), ATC_INPUT_TC (s)
        and ATC_ACCEL_R/P_MAX (deg/s²), in SI as ``WPNavParams`` holds them.

    Returns
    -------
    jerk_msss : float
        The legs' jerk limit, m/s³.
    snap_mssss : float
        The legs' snap limit, m/s⁴.
    """
    wp_jerk = p.jerk_msss if p.jerk_msss >= FLT_EPS else p.wp_accel_mss * 100.0
    rate = min(math.radians(p.rate_r_max_degs), math.radians(p.rate_p_max_degs)) * GRAVITY_MSS
    jerk = wp_jerk if abs(rate) < FLT_EPS else min(rate, wp_jerk)
    snap = jerk * math.pi / (2.0 * max(p.input_tc_s, 0.1))
    acc = min(math.radians(p.accel_r_max_degss), math.radians(p.accel_p_max_degss)) * GRAVITY_MSS
    if acc >= FLT_EPS:
        snap = min(snap, acc)
    return jerk, 0.5 * snap


def corner_accel_mss(p: WPNavParams) -> float:
    """``AC_WPNav::get_corner_acceleration``: WPNAV_ACCEL_C, or twice WPNAV_ACCEL if not positive."""
    return p.accel_c_mss if p.accel_c_mss >= FLT_EPS else 2.0 * p.wp_accel_mss


@dataclass(frozen=True)
class FlownLegs:
    """Sampled target of :func:`fly_legs`.

    ``t_s`` (K,) from 0 in steps of dt; ``pos_m``, ``vel_ms``, ``accel_mss`` (K, 3) the
    position controller's target (z up). Per leg i (N,): ``leg_start_s`` when it became the
    current leg (``set_wp_destination``), ``clock_start_s`` when its S-curve clock started
    (earlier than ``leg_start_s`` when blended in from the previous leg), ``reached_s`` when
    its destination counted as reached (``reached_wp_destination``; NaN if never within the
    run).
    """

    t_s: np.ndarray
    pos_m: np.ndarray
    vel_ms: np.ndarray
    accel_mss: np.ndarray
    leg_start_s: np.ndarray
    clock_start_s: np.ndarray
    reached_s: np.ndarray


def _add(acc: list[float], u, k: float) -> None:
    acc[0] += u[0] * k
    acc[1] += u[1] * k
    acc[2] += u[2] * k


class _Leg:
    """An :class:`SCurve` with Python-float geometry for the stepper's inner loop."""

    __slots__ = ("curve", "unit", "track", "half_sq")

    def __init__(self, curve: SCurve):
        self.curve = curve
        self.unit = tuple(float(x) for x in curve.unit)
        self.track = tuple(float(x) for x in curve.track)
        self.half_sq = 0.25 * sum(x * x for x in self.track)

    def copy(self) -> _Leg:
        return _Leg(self.curve.copy())

    def move(
        self, dt: float, pos: list[float], vel: list[float], acc: list[float], to: bool
    ) -> None:
        """``move_from_pos_vel_accel`` (``to`` False) / ``move_to_pos_vel_accel`` (True)."""
        curve = self.curve
        curve.advance_time(dt)
        _, a, v, p = curve.javp_at(curve.time)
        curve.position_sq = p * p
        _add(pos, self.unit, p)
        _add(vel, self.unit, v)
        _add(acc, self.unit, a)
        if to:
            _add(pos, self.track, -1.0)

    def at(self, t: float, pos: list[float], vel: list[float], acc: list[float]) -> None:
        """``move_from_time_pos_vel_accel``."""
        _, a, v, p = self.curve.javp_at(t)
        _add(pos, self.unit, p)
        _add(vel, self.unit, v)
        _add(acc, self.unit, a)


def _advance(
    this: _Leg,
    prev: _Leg,
    nxt: _Leg,
    radius: float,
    accel_c: float,
    accel_z: float,
    fast: bool,
    dt: float,
    pos: list[float],
    vel: list[float],
    acc: list[float],
    version: str,
) -> bool:
    """``SCurve::advance_target_along_track``; returns ``s_finished``.

    The previous leg (relative to its destination) and this leg (from its origin) move on
    by dt. On a fast waypoint whose next leg has not started, 4.5 tests from
    ``t >= time_turn_out - next.time_turn_in`` (end of cruise minus the next leg's end of
    constant acceleration) once half the track is covered; 4.6 from the start of
    deceleration once the time left is at most the next leg's acceleration time. The
    turn's mid point (this leg at ``t + remaining/2`` plus the next leg at
    ``remaining/2``) must then be within WPNAV_RADIUS of the waypoint, its horizontal
    speed (4.6: 3-D speed) below the smaller leg speed, its horizontal acceleration below
    the corner acceleration (4.6 also: vertical below WPNAV_ACCEL_Z), and (4.5 only) the
    time left below half the next leg's duration — then the next leg's clock starts.
    Once it runs, this leg counts as finished when the next leg's clock reaches this
    leg's remaining time (half way through the blend).
    """
    prev.move(dt, pos, vel, acc, True)
    this.move(dt, pos, vel, acc, False)
    this_curve, next_curve = this.curve, nxt.curve
    s_finished = this_curve.finished()
    remaining = this_curve.time_remaining()
    next_idle = abs(next_curve.time) < FLT_EPS
    if version == "4.5":
        window = (
            this_curve.time >= this_curve.time_turn_out() - next_curve.time_turn_in()
            and this_curve.position_sq >= this.half_sq
        )
    else:
        window = (
            this_curve.time >= this_curve.time_turn_out()
            and remaining <= next_curve.time_accel_end()
        )
    if fast and next_idle and window:
        mid_pos = [-this.track[0], -this.track[1], -this.track[2]]
        mid_vel = [0.0, 0.0, 0.0]
        mid_acc = [0.0, 0.0, 0.0]
        this.at(this_curve.time + 0.5 * remaining, mid_pos, mid_vel, mid_acc)
        nxt.at(0.5 * remaining, mid_pos, mid_vel, mid_acc)
        speed_min = min(this_curve.vel_max, next_curve.vel_max)
        near = math.sqrt(mid_pos[0] ** 2 + mid_pos[1] ** 2 + mid_pos[2] ** 2) < radius
        acc_ok = math.hypot(mid_acc[0], mid_acc[1]) < accel_c
        if version == "4.5":
            ok = (
                remaining < 0.5 * next_curve.time_end()
                and near
                and math.hypot(mid_vel[0], mid_vel[1]) < speed_min
                and acc_ok
            )
        else:
            speed3 = math.sqrt(mid_vel[0] ** 2 + mid_vel[1] ** 2 + mid_vel[2] ** 2)
            ok = near and speed3 < speed_min and acc_ok and abs(mid_acc[2]) < accel_z
        if ok:
            nxt.move(dt, pos, vel, acc, False)
    elif not next_idle:
        nxt.move(dt, pos, vel, acc, False)
        if next_curve.time >= this_curve.time_remaining():
            s_finished = True
    return s_finished


def fly_legs(
    points_m,
    params: WPNavParams | None = None,
    *,
    leg_speeds_ms=None,
    fast: Sequence[bool] | None = None,
    speed_changes: Sequence[tuple[float, float, float, float]] = (),
    dt_s: float | None = None,
    version: str = "4.5",
    t_max_s: float | None = None,
) -> FlownLegs:
    """Fly straight legs through ``points_m`` from rest at ``points_m[0]``: the position
    controller's target as ArduCopter's AC_WPNav steps it, one loop tick at a time.

    Leg i goes ``points_m[i] -> points_m[i+1]`` and is built (``SCurve::calculate_track``)
    with ``leg_speeds_ms[i]`` = (horizontal, up, down) m/s (default: the parameters') —
    the speeds in force when ArduCopter built it (``set_wp_destination_next`` for a leg
    after a fly-through waypoint, ``set_wp_destination`` otherwise), and the parameters'
    accelerations and :func:`scurve_jerk_snap`. ``fast[i]`` says waypoint i+1 is flown
    through (default: all but the last); the last always stops.

    Each step of ``dt_s`` (default 1/SCHED_LOOP_RATE): first the mission (a reached
    waypoint makes the next leg current: previous <- this, this <- the blended next leg
    if it is not finished, else a fresh build; ``AC_WPNav::set_wp_destination``), then any
    ``speed_changes`` entry (time_s, xy, up, down) now due is applied with
    ``SCurve::set_speed_max`` to this and the next leg
    (``AC_WPNav::update_track_with_speed_accel_limits``), then the target advances
    (:func:`_advance`). A waypoint is reached in the step whose advance finishes its leg
    (fast: at once; a stop: the vehicle is taken to be on its target, so within
    WPNAV_RADIUS). Runs until the last waypoint is reached (or ``t_max_s``).

    Parameters
    ----------
    points_m : (n_legs + 1, 3) float array, metres, z up
        The waypoints, the first where the vehicle stands.
    params : WPNavParams or None
        The waypoint parameters (None: ArduCopter 4.5's defaults).
    leg_speeds_ms : (n_legs, 3) or (3,) float array, m/s, or None
        Per leg (horizontal, up, down) speed when it is built (None: the parameters').
    fast : sequence of bool, n_legs long, or None
        ``fast[i]``: waypoint i+1 is flown through (None: all but the last; the last always
        stops).
    speed_changes : sequence of (time_s, xy_ms, up_ms, down_ms)
        DO_CHANGE_SPEEDs reaching the legs in flight, seconds from the start, m/s.
    dt_s : float or None
        The step, seconds (None: 1 / SCHED_LOOP_RATE).
    version : str
        "4.5" or "4.6": whose fly-through blend test (``_advance``).
    t_max_s : float or None
        Stop after this many seconds (None: a bound far past any sane flight of the legs).

    Returns
    -------
    FlownLegs
        ``t_s`` (n_steps,) s; ``pos_m``, ``vel_ms``, ``accel_mss`` (n_steps, 3) the target
        in metres, m/s, m/s² (z up); per leg (n_legs,) ``leg_start_s``, ``clock_start_s``,
        ``reached_s`` in seconds (NaN: not within the run).

    Raises
    ------
    ValueError
        Fewer than two points.
    """
    p = params or WPNavParams()
    pts = np.asarray(points_m, dtype=float)
    n_legs = pts.shape[0] - 1
    if n_legs < 1:
        raise ValueError("need at least two points")
    speeds = np.broadcast_to(
        np.asarray(
            leg_speeds_ms
            if leg_speeds_ms is not None
            else (p.speed_xy_ms, p.speed_up_ms, p.speed_down_ms),
            dtype=float,
        ),
        (n_legs, 3),
    )
    fast_f = [True] * (n_legs - 1) + [False] if fast is None else [bool(x) for x in fast]
    fast_f[-1] = False
    dt = p.dt_s if dt_s is None else float(dt_s)
    jerk, snap = scurve_jerk_snap(p)
    accel_xy, accel_z = p.wp_accel_mss, p.accel_z_mss
    radius = max(p.radius_m, WPNAV_RADIUS_MIN_M)
    accel_c = corner_accel_mss(p)

    def build(i: int) -> _Leg:
        speed_xy, speed_up, speed_down = speeds[i]
        return _Leg(
            SCurve.calculate_track(
                pts[i], pts[i + 1], speed_xy, speed_up, speed_down, accel_xy, accel_z, snap, jerk
            )
        )

    empty = _Leg(SCurve())
    prev, this = empty.copy(), build(0)
    nxt = build(1) if fast_f[0] else empty.copy()
    leg = 0
    origin = pts[0].tolist()
    reached = False
    leg_start = np.full(n_legs, np.nan)
    clock_start = np.full(n_legs, np.nan)
    reached_s = np.full(n_legs, np.nan)
    leg_start[0] = 0.0
    clock_start[0] = 0.0
    changes = sorted(speed_changes)
    next_change = 0
    total = sum(float(np.linalg.norm(pts[i + 1] - pts[i])) for i in range(n_legs))
    horizon = t_max_s if t_max_s is not None else 60.0 + 10.0 * n_legs + 4.0 * total / 0.1
    t_out = [0.0]
    pos_out = [list(origin)]
    vel_out = [[0.0, 0.0, 0.0]]
    acc_out = [[0.0, 0.0, 0.0]]
    k = 0
    while True:
        k += 1
        t = k * dt
        if t > horizon + 0.5 * dt:
            break
        if reached:
            if leg == n_legs - 1:
                break
            was_fast = fast_f[leg]
            leg += 1
            prev = this
            this = nxt if (was_fast and not nxt.curve.finished()) else build(leg)
            if math.isnan(clock_start[leg]) or abs(this.curve.time) < FLT_EPS:
                clock_start[leg] = t - dt
            nxt = build(leg + 1) if fast_f[leg] else empty.copy()
            origin = pts[leg].tolist()
            leg_start[leg] = t - dt
            reached = False
        while next_change < len(changes) and changes[next_change][0] <= t - dt + 1e-12:
            _, speed_xy, speed_up, speed_down = changes[next_change]
            this.curve.set_speed_max(speed_xy, speed_up, speed_down)
            nxt.curve.set_speed_max(speed_xy, speed_up, speed_down)
            this, nxt = _Leg(this.curve), _Leg(nxt.curve)  # an invalid re-plan leaves an empty path
            next_change += 1
        pos = list(origin)
        vel = [0.0, 0.0, 0.0]
        acc = [0.0, 0.0, 0.0]
        n_was_idle = abs(nxt.curve.time) < FLT_EPS
        done = _advance(
            this, prev, nxt, radius, accel_c, accel_z, fast_f[leg], dt, pos, vel, acc, version
        )
        if n_was_idle and abs(nxt.curve.time) >= FLT_EPS and leg + 1 < n_legs:
            clock_start[leg + 1] = t - dt
        if done and not reached:
            reached = True
            reached_s[leg] = t
        t_out.append(t)
        pos_out.append(pos)
        vel_out.append(vel)
        acc_out.append(acc)
    return FlownLegs(
        t_s=np.asarray(t_out),
        pos_m=np.asarray(pos_out),
        vel_ms=np.asarray(vel_out),
        accel_mss=np.asarray(acc_out),
        leg_start_s=leg_start,
        clock_start_s=clock_start,
        reached_s=reached_s,
    )
