"""What ArduCopter 4.5 in AUTO does with a mission: the sequence of commands, in time.

Input: one drone's mission as AP_Mission stores it (``Command``: the canonical fields, the
location already in the show frame), a ``Corner`` (parameters and liftoff delay), the
mission's start time and the UTC epoch of t = 0. Output: a ``Flight``, a time line of
pieces (hold, S-curve leg, takeoff climb, landing descent) with a record of every NAV
command, every NAV_DELAY and every leg's speeds as built (``fly_missions``, ``fly_mission``).
``positions_at`` turns flights into positions at given times.

Rules, each from the firmware:
- ``AP_Mission::update`` / ``advance_current_nav_cmd``: when a NAV command completes, the
  commands after it are walked: the first DO found starts right away, *before* the next NAV
  command starts (same loop); the NAV starts; later DOs start one at a time,
  ``advance_current_do_cmd`` at every other loop tick (a DO is started in one tick and
  verified complete in the next), so DO k (k >= 2) starts 2k-3 ticks after the NAV. When the
  NAV completes first, DOs not yet started are dropped (the walk resets ``_do_cmd``).
- ``ModeAuto::init``: ``wp_and_spline_init`` (speeds back to WPNAV_SPEED, _UP, _DN) and
  ``desired_speed_override`` cleared.
- ``ModeAuto::do_change_speed``: speed > 0 only; type 2 climb, 3 descent, else horizontal
  (``AC_WPNav::set_speed_xy`` ignores < WPNAV_WP_SPEED_MIN, 20 cm/s); each also recorded
  as an override. It reaches the leg in flight through ``update_track_with_speed_accel_
  limits`` -> ``SCurve::set_speed_max``, which changes nothing on a leg already past its
  constant-speed phase (a finished leg) and rebuilds a leg whose time is still 0.
- ``ModeAuto::wp_start``: when wp_nav is not active (no wp_run in the last 200 ms: after
  a takeoff or from the ground), ``wp_and_spline_init`` with the override's horizontal speed
  (clamped to 20 cm/s) and the override's climb/descent speeds; else the speeds in force.
- ``AC_WPNav::set_wp_destination``: a fast waypoint's pre-built next leg is used as it was
  built (with the speeds in force when the previous leg started); otherwise
  ``SCurve::calculate_track`` now, with the position controller's speeds, WPNAV_ACCEL,
  WPNAV_ACCEL_Z and the S-curve jerk and snap (``calc_scurve_jerk_and_snap``).
- ``ModeAuto::set_next_wp``: a waypoint with hold 0 whose next NAV is a waypoint is a fast
  waypoint (the next leg is built now); any other next command (NAV_DELAY, NAV_LAND,
  takeoff, RTL) makes the vehicle stop.
- ``ModeAuto::verify_nav_wp``: reached (S-curve finished, within WPNAV_RADIUS), then the
  hold: complete when whole seconds elapsed >= p1.
- ``ModeAuto::do_takeoff`` / ``takeoff_start``: the horizontal target is where the vehicle
  is; the altitude at least 1 m above it on the ground; ``_AutoTakeoff::run`` spools up
  (MOT_SPOOL_TIME), waits for liftoff (the corner's delay), climbs (``vertical``).
- ``ModeAuto::do_land``: with a location, first fly there at the current altitude (a leg),
  then ``land_start`` and the descent (``vertical.land_descent``); complete on touchdown.
- NAV_DELAY: ``clock``. NAV_RETURN_TO_LAUNCH: ``ModeRTL`` (``_fly_rtl``).
Perfect tracking: the vehicle is on its position target (the S-curve's time runs at real
time: ``_track_scalar_dt`` and the speed offset scaler stay 1).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from . import clock, tracks, vertical, wpnav
from .params import LOOP_DT_S, WP_SPEED_MIN_MS, CopterParams, Corner

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LOITER_UNLIM = 17
MAV_CMD_NAV_LOITER_TIME = 19
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_NAV_DELAY = 93
MAV_CMD_DO_CHANGE_SPEED = 178
#: AP_Mission::is_nav_cmd: every command id up to MAV_CMD_NAV_LAST (95) is a NAV command.
MAV_CMD_NAV_LAST = 95

#: A touchdown is declared after the land detector's trigger time (land_detector.cpp,
#: LAND_DETECTOR_TRIGGER_SEC 1 s) and the mission then ends.
LAND_DETECT_S = 1.0


@dataclass(frozen=True)
class Command:
    """One stored mission command; ``position_m`` in the show frame, NaN where the stored
    field is 0 ("here": lat/lon 0, or altitude 0 = the current altitude)."""

    seq: int
    command: int
    p1: float = 0.0
    p2: float = 0.0
    p3: float = 0.0
    p4: float = 0.0
    position_m: tuple[float, float, float] = (math.nan, math.nan, math.nan)

    @property
    def is_nav(self) -> bool:
        return self.command <= MAV_CMD_NAV_LAST


@dataclass(frozen=True)
class Piece:
    """A stretch of the flight from ``t0_s`` to ``t1_s``: kind "hold" (at ``start_m``),
    "leg" (``track`` index into the flight's tracks), "climb"/"descent" (``profile``),
    "run" (a fly-through run sampled at the loop rate: ``run_t_s`` from ``t0_s``,
    ``run_m`` (T, 3))."""

    kind: str
    t0_s: float
    t1_s: float
    start_m: tuple[float, float, float]
    end_m: tuple[float, float, float]
    track: int = -1
    profile: vertical.VerticalProfile | None = None
    run_t_s: np.ndarray | None = None
    run_m: np.ndarray | None = None


@dataclass(frozen=True)
class NavRecord:
    seq: int
    command: int
    t_start_s: float
    t_end_s: float


@dataclass(frozen=True)
class DelayRecord:
    """A NAV_DELAY as flown: its start, the wait the firmware set, and what kind it was."""

    seq: int
    t_start_s: float
    wait_s: float
    t_end_s: float
    absolute: bool
    announced: str  # the STATUSTEXT "Delaying N sec"


@dataclass(frozen=True)
class LegRecord:
    """A waypoint leg as built: the speeds (m/s) in force then and what the track got."""

    seq: int
    t_start_s: float
    duration_s: float
    length_m: float
    speed_xy_ms: float
    speed_up_ms: float
    speed_dn_ms: float
    track_speed_ms: float
    fast: bool  # flown through (a pre-built next leg blends in)
    late_speed_change: bool  # a DO_CHANGE_SPEED reached it while it was flying


@dataclass(frozen=True)
class Flight:
    pieces: tuple[Piece, ...]
    tracks: tracks.TrackSet
    navs: tuple[NavRecord, ...]
    delays: tuple[DelayRecord, ...]
    legs: tuple[LegRecord, ...]
    end_s: float
    problems: tuple[str, ...] = ()
    specs: tuple[tracks.TrackSpec, ...] = ()  # each leg's inputs to calculate_track


@dataclass
class _Speeds:
    """The position controller's limits and ModeAuto's overrides (m/s)."""

    xy: float
    up: float
    dn: float
    override_xy: float = 0.0
    override_up: float = 0.0
    override_dn: float = 0.0

    @classmethod
    def initial(cls, p: CopterParams) -> _Speeds:
        return cls(max(p.wpnav_speed_ms, WP_SPEED_MIN_MS), p.wpnav_speed_up_ms, p.wpnav_speed_dn_ms)

    def wp_and_spline_init(self, p: CopterParams, speed_xy: float = 0.0) -> None:
        """``AC_WPNav::wp_and_spline_init``: horizontal speed given or WPNAV_SPEED, vertical
        the parameters."""
        self.xy = max(speed_xy if speed_xy > 0.0 else p.wpnav_speed_ms, WP_SPEED_MIN_MS)
        self.up, self.dn = p.wpnav_speed_up_ms, p.wpnav_speed_dn_ms

    def change(self, cmd: Command) -> bool:
        """``ModeAuto::do_change_speed``; True if a limit of the position controller changed."""
        speed_type, target = int(cmd.p1), float(cmd.p2)
        if not target > 0.0:
            return False
        before = (self.xy, self.up, self.dn)
        if speed_type == 2:
            self.up = self.override_up = target
        elif speed_type == 3:
            self.dn = self.override_dn = target
        else:
            if target >= WP_SPEED_MIN_MS:
                self.xy = target
            self.override_xy = target
        return before != (self.xy, self.up, self.dn)


@dataclass
class _State:
    params: CopterParams
    corner: Corner
    epoch_ms: int
    t: float
    pos: np.ndarray
    speeds: _Speeds
    landed: bool = True
    wp_active: bool = False  # wp_run ran within 200 ms (submode WP)
    pieces: list[Piece] = field(default_factory=list)
    legs: list[LegRecord] = field(default_factory=list)
    leg_specs: list[tracks.TrackSpec] = field(default_factory=list)
    navs: list[NavRecord] = field(default_factory=list)
    delays: list[DelayRecord] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    known: tuple[np.ndarray, int, list[tracks.TrackSpec]] | None = None
    home: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def legs_specs(self) -> list[tracks.TrackSpec]:
        return self.leg_specs

    def hold_until(self, t1: float) -> None:
        if t1 > self.t:
            p = tuple(self.pos)
            self.pieces.append(Piece("hold", self.t, t1, p, p))
            self.t = t1


def _next_nav(commands: Sequence[Command], start: int) -> Command | None:
    for cmd in commands[start:]:
        if cmd.is_nav:
            return cmd
    return None


def _target(cmd: Command, default: np.ndarray) -> np.ndarray:
    """``ModeAuto::loc_from_cmd``: lat/lon 0 -> the default's, altitude 0 -> the default's."""
    p = np.array(cmd.position_m, dtype=np.float64)
    if math.isnan(p[0]) or math.isnan(p[1]):
        p[0], p[1] = default[0], default[1]
    if math.isnan(p[2]):
        p[2] = default[2]
    return p


@dataclass(frozen=True)
class Start:
    """Where a mission run starts when not from the ground at home: the first command
    (``seq``; AUTO resumes at the current item), the vehicle's position (m) and whether it
    is flying (then wp_nav is not active: the first leg is built as after a takeoff)."""

    seq: int = 1
    position_m: tuple[float, float, float] | None = None
    airborne: bool = False


def fly_missions(
    missions: Sequence[Sequence[Command]],
    homes_m: np.ndarray,
    corner: Corner,
    mission_start_s: float,
    epoch_ms: int,
    start: Start | None = None,
    first_pass: Sequence[tracks.TrackSpec] | None = None,
) -> list[Flight]:
    """Fly many drones' stored missions (seq 0 = home is skipped) from ``mission_start_s``
    (AUTO entered, armed, on the ground at the home) with one autopilot ``corner``; t = 0
    is ``epoch_ms`` UTC.

    Parameters
    ----------
    missions : sequence of (sequence of Command), n_drones long
        Per drone, the stored commands in seq order, seq 0 (home) first; ``position_m``
        in show-frame ENU metres.
    homes_m : (n_drones, 3) float array, show-frame ENU metres
        The launch slots, where each drone stands when AUTO starts.
    corner : Corner
        The autopilot's parameters (``CopterParams``) and its liftoff delay (s).
    mission_start_s : float
        When AUTO starts, seconds on the show's time line (t = 0 at ``epoch_ms``).
    epoch_ms : int
        The UTC of t = 0, milliseconds since the Unix epoch (what absolute NAV_DELAYs are
        measured against).
    start : Start or None
        Resume at another item, position or in the air, the same for every mission given
        (None: seq 1, on the ground at home).
    first_pass : sequence of TrackSpec or None
        The legs' specs of an earlier call on the same missions and start with an
        autopilot that differs only in jerk and snap (``Flight.specs``); they are given this
        corner's jerk and snap and the first pass is skipped.

    Returns
    -------
    list of Flight, n_drones long
        Per drone the time line (``pieces``, seconds on the show's time line; ``end_s``
        when its mission ended), the NAV, NAV_DELAY and leg records and any problems; all
        flights share one ``TrackSet`` of every leg.

    Two passes: the legs' speeds do not depend on the clock, so every leg of every drone is
    built first and its S-curve computed in one vectorised call; then each time line is
    laid with those durations (a DO whose turn comes after its NAV ended is checked then).
    """
    homes = np.asarray(homes_m, dtype=np.float64).reshape(-1, 3)
    jerk, snap = tracks.jerk_and_snap(corner.params)
    if first_pass is not None:
        specs = [replace(s, jerk_msss=jerk, snap_mssss=snap) for s in first_pass]
    else:
        specs = []
        for cmds, home in zip(missions, homes, strict=True):
            specs.extend(
                _fly(cmds, home, corner, mission_start_s, epoch_ms, None, start).legs_specs
            )
    track_set = tracks.TrackSet.build(specs)
    durations = track_set.durations_s()
    out = []
    at = 0
    for cmds, home in zip(missions, homes, strict=True):
        st = _fly(cmds, home, corner, mission_start_s, epoch_ms, (durations, at, specs), start)
        at += len(st.leg_specs)
        out.append(
            Flight(
                pieces=tuple(st.pieces),
                tracks=track_set,
                navs=tuple(st.navs),
                delays=tuple(st.delays),
                legs=tuple(st.legs),
                end_s=st.t,
                problems=tuple(st.problems),
                specs=tuple(st.leg_specs),
            )
        )
    return out


def fly_mission(
    commands: Sequence[Command],
    home_m: np.ndarray,
    corner: Corner,
    mission_start_s: float,
    epoch_ms: int,
) -> Flight:
    """One drone's flight (``fly_missions`` of one).

    Parameters
    ----------
    commands : sequence of Command
        The stored commands in seq order, seq 0 (home) first.
    home_m : (3,) float array, show-frame ENU metres
        The launch slot.
    corner : Corner
        The autopilot's parameters and its liftoff delay (s).
    mission_start_s : float
        When AUTO starts, seconds on the show's time line.
    epoch_ms : int
        The UTC of t = 0, milliseconds since the Unix epoch.

    Returns
    -------
    Flight
        The time line, the NAV, NAV_DELAY and leg records and any problems.
    """
    return fly_missions([commands], np.asarray(home_m)[None, :], corner, mission_start_s, epoch_ms)[
        0
    ]


def _fly(
    commands: Sequence[Command],
    home_m: np.ndarray,
    corner: Corner,
    mission_start_s: float,
    epoch_ms: int,
    known: tuple[np.ndarray, int, list[tracks.TrackSpec]] | None,
    start: Start | None = None,
) -> _State:
    """Sequence one mission. ``known`` = (durations of all legs, this drone's first leg
    index, their specs) in the second pass; None in the first (legs' durations unknown)."""
    p = corner.params
    st = _State(
        p,
        corner,
        int(epoch_ms),
        float(mission_start_s),
        np.array(home_m, float),
        _Speeds.initial(p),
    )
    st.known = known
    st.home = np.array(home_m, dtype=float)
    start = start or Start()
    if start.position_m is not None:
        st.pos = np.array(start.position_m, dtype=np.float64)
    st.landed = not start.airborne
    jerk, snap = tracks.jerk_and_snap(p)
    cmds = [c for c in commands if c.seq >= max(1, start.seq)]
    i = 0
    while True:
        # advance_current_nav_cmd: the DOs before the next NAV; the first runs before it starts
        group: list[Command] = []
        while i < len(cmds) and not cmds[i].is_nav:
            group.append(cmds[i])
            i += 1
        if group:
            _run_do(st, group[0])
        if i >= len(cmds):
            break
        nav = cmds[i]
        i += 1
        if nav.command == MAV_CMD_NAV_WAYPOINT and _is_fast(nav, cmds, i):
            i = _fly_run(st, cmds, i - 1, group[1:])
            continue
        t_nav = st.t
        st_end = _run_nav(st, nav, cmds, i, jerk, snap, group[1:])
        st.navs.append(NavRecord(nav.seq, nav.command, t_nav, st_end))
        if nav.command in (MAV_CMD_NAV_LAND, MAV_CMD_NAV_RETURN_TO_LAUNCH) and st.landed:
            break
    return st


def _run_do(st: _State, cmd: Command) -> None:
    if cmd.command == MAV_CMD_DO_CHANGE_SPEED:
        st.speeds.change(cmd)


def _later_dos_run(st: _State, later: list[Command], t_nav: float, t_end: float) -> list[Command]:
    """The later DOs of a group that start before the NAV ends (2k-3 ticks after it starts)."""
    ran = []
    for k, cmd in enumerate(later, start=2):
        if t_nav + (2 * k - 3) * LOOP_DT_S < t_end:
            ran.append(cmd)
        else:
            st.problems.append(
                f"seq {cmd.seq}: the command never runs (its NAV completes before its turn)"
            )
    return ran


def _run_nav(
    st: _State,
    nav: Command,
    cmds: list[Command],
    next_index: int,
    jerk: float,
    snap: float,
    later: list[Command],
) -> float:
    """Start one NAV command and fly it to completion; returns its completion time."""
    p = st.params
    t_nav = st.t
    if nav.command == MAV_CMD_NAV_DELAY:
        now_ms = st.epoch_ms + int(math.floor(st.t * 1000.0))
        wait_ms = clock.nav_delay_ms(nav.p1, nav.p2, nav.p3, nav.p4, now_ms)
        t_end = clock.nav_delay_end_s(st.t, wait_ms, LOOP_DT_S)
        st.delays.append(
            DelayRecord(
                nav.seq,
                st.t,
                wait_ms / 1000.0,
                t_end,
                clock.nav_delay_is_absolute(nav.p1),
                f"Delaying {wait_ms // 1000} sec",
            )
        )
        for cmd in _later_dos_run(st, later, t_nav, t_end):
            _run_do(st, cmd)
        st.hold_until(t_end)
        return t_end

    if nav.command == MAV_CMD_NAV_TAKEOFF:
        target = _target(nav, st.pos)
        z_goal = max(target[2], st.pos[2] + (1.0 if st.landed else 0.0))
        # later DOs run at once (the climb lasts longer than a few ticks)
        for cmd in _later_dos_run(st, later, t_nav, math.inf):
            _run_do(st, cmd)
        if st.landed:
            st.hold_until(st.t + p.mot_spool_time_s + st.corner.liftoff_s)
            st.landed = False
        climb = z_goal - st.pos[2]
        if climb > 0.0:
            prof = vertical.takeoff_climb(climb, st.speeds.up, p)
            start = tuple(st.pos)
            st.pos = st.pos + np.array([0.0, 0.0, prof.dz_m[-1]])
            st.pieces.append(
                Piece("climb", st.t, st.t + prof.duration_s, start, tuple(st.pos), profile=prof)
            )
            st.t += prof.duration_s
        st.wp_active = False
        return st.t

    if nav.command == MAV_CMD_NAV_WAYPOINT:
        target = _target(nav, st.pos)
        fast = False  # a fly-through waypoint is flown by _fly_run
        _fly_leg(st, nav.seq, target, jerk, snap, later, fast)
        st.hold_until(st.t + max(0, int(nav.p1)))
        return st.t

    if nav.command == MAV_CMD_NAV_LAND:
        x, y = nav.position_m[0], nav.position_m[1]
        if not (math.isnan(x) or math.isnan(y)):
            # FlyToLocation at the current altitude (shift_alt_to_current_alt)
            _fly_leg(st, nav.seq, np.array([x, y, st.pos[2]]), jerk, snap, later, False)
            later = []
        for cmd in _later_dos_run(st, later, t_nav, math.inf):
            _run_do(st, cmd)
        _land(st)
        return st.t

    if nav.command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
        _fly_rtl(st, nav.seq)
        return st.t

    st.problems.append(f"seq {nav.seq}: command {nav.command} is not modelled")
    return st.t


#: ModeRTL: RTL_ALT_MIN 200 cm, RTL_MIN_CONE_SLOPE 0.5.
RTL_ALT_MIN_M = 2.0
RTL_MIN_CONE_SLOPE = 0.5


def _fly_rtl(st: _State, seq: int) -> None:
    """NAV_RETURN_TO_LAUNCH as ``ModeRTL`` flies it: ``compute_return_target`` (at least
    RTL_ALT, never under RTL_ALT_MIN or the current altitude plus RTL_CLIMB_MIN, capped by
    the cone RTL_CONE_SLOPE x the return distance), the climb above the stopping point with
    the return leg blended in (``climb_start``: set_wp_destination + _next, speeds of
    ``wp_and_spline_init(RTL_SPEED)``), RTL_LOIT_TIME over home, then the landing descent
    (RTL_ALT_FINAL 0)."""
    p = st.params
    home = st.home
    dist = float(np.hypot(*(home[:2] - st.pos[:2])))
    z_home = float(home[2])
    curr = float(st.pos[2]) - z_home
    min_alt = max(RTL_ALT_MIN_M, curr + max(0.0, p.rtl_climb_min_m))
    target = max(p.rtl_alt_m, min_alt)
    if p.rtl_cone_slope >= RTL_MIN_CONE_SLOPE:
        target = min(target, max(dist * p.rtl_cone_slope, min_alt))
    sp = st.speeds
    sp.wp_and_spline_init(p, p.rtl_speed_ms)
    st.wp_active = True
    climb = np.array([st.pos[0], st.pos[1], z_home + target])
    ret = np.array([home[0], home[1], z_home + target])
    points = [np.array(st.pos)]
    for q in (climb, ret):
        if np.linalg.norm(q - points[-1]) > 1e-6:
            points.append(q)
    if len(points) == 3:
        run = wpnav.fly_legs(
            np.array(points),
            tracks.wpnav_params(p),
            leg_speeds_ms=np.array([(sp.xy, sp.up, sp.dn)] * 2),
            dt_s=LOOP_DT_S,
        )
        st.pieces.append(
            Piece(
                "run",
                st.t,
                st.t + float(run.t_s[-1]),
                tuple(points[0]),
                tuple(points[-1]),
                run_t_s=run.t_s,
                run_m=run.pos_m,
            )
        )
        st.t += float(run.t_s[-1])
        st.pos = points[-1].copy()
    elif len(points) == 2:
        jerk, snap = tracks.jerk_and_snap(p)
        _fly_leg(st, seq, points[1], jerk, snap, [], False)
    st.hold_until(st.t + p.rtl_loit_time_s)
    _land(st)


def _land(st: _State) -> None:
    """``land_start`` and the descent to the ground (``vertical.land_descent``), then the
    land detector's trigger time; the vehicle is landed."""
    height = st.pos[2] - _ground_z(st)
    if height > 0.0:
        prof = vertical.land_descent(height, st.params)
        start = tuple(st.pos)
        st.pos = st.pos + np.array([0.0, 0.0, prof.dz_m[-1]])
        st.pieces.append(
            Piece("descent", st.t, st.t + prof.duration_s, start, tuple(st.pos), profile=prof)
        )
        st.t += prof.duration_s
    st.hold_until(st.t + LAND_DETECT_S)
    st.landed = True
    st.wp_active = False


_FLY_ON = (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LOITER_UNLIM, MAV_CMD_NAV_LOITER_TIME)


def _is_fast(nav: Command, cmds: list[Command], next_index: int) -> bool:
    """``ModeAuto::set_next_wp``: a waypoint without a hold whose next NAV is a waypoint
    (or a loiter) is flown through: the next leg is built at once."""
    nxt = _next_nav(cmds, next_index)
    return nav.p1 <= 0 and nxt is not None and nxt.command in _FLY_ON


def _fly_run(st: _State, cmds: list[Command], first: int, later: list[Command]) -> int:
    """A run of fly-through waypoints from ``cmds[first]`` to the first that stops, flown as
    ArduCopter blends them (``wpnav.fly_legs``: ``SCurve::advance_target_along_track``
    with the previous and next legs). Leg k+1 is built when leg k starts, with the speeds in
    force then (``set_wp_destination_next``); a DO_CHANGE_SPEED inside the run reaches a
    pre-built leg in flight, so it only counts from the next build (and is recorded as a
    problem: its effect on the leg in flight is set_speed_max's, not modelled here).
    Returns the index of the command after the run."""
    p = st.params
    sp = st.speeds
    _wp_start(st)
    for cmd in _later_dos_run(st, later, st.t, math.inf):
        if cmd.command == MAV_CMD_DO_CHANGE_SPEED and sp.change(cmd):
            st.problems.append(
                f"seq {cmd.seq}: DO_CHANGE_SPEED reaches a fly-through leg in flight"
            )
    points = [np.array(st.pos)]
    speeds = [(sp.xy, sp.up, sp.dn)]  # leg 0, built now
    navs: list[Command] = []
    i = first
    while True:
        nav = cmds[i]
        navs.append(nav)
        points.append(_target(nav, points[-1]))
        i += 1
        if not _is_fast(nav, cmds, i):
            break
        # the next leg is built now, at this waypoint's start, with the speeds in force
        speeds.append((sp.xy, sp.up, sp.dn))
        while i < len(cmds) and not cmds[i].is_nav:
            if cmds[i].command == MAV_CMD_DO_CHANGE_SPEED and sp.change(cmds[i]):
                st.problems.append(
                    f"seq {cmds[i].seq}: DO_CHANGE_SPEED inside a fly-through run reaches a "
                    "leg in flight (SCurve::set_speed_max); counted from the next leg built"
                )
            i += 1
    pts = np.array(points)
    moving = np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-6
    if moving.any() and len(pts) > 2:
        run = wpnav.fly_legs(
            pts, tracks.wpnav_params(p), leg_speeds_ms=np.array(speeds), dt_s=LOOP_DT_S
        )
        t0 = st.t
        st.pieces.append(
            Piece(
                "run",
                t0,
                t0 + float(run.t_s[-1]),
                tuple(pts[0]),
                tuple(pts[-1]),
                run_t_s=run.t_s,
                run_m=run.pos_m,
            )
        )
        starts = [t0, *(t0 + float(r) for r in run.reached_s[:-1])]
        for k, nav in enumerate(navs):
            end = t0 + float(run.reached_s[k])
            st.navs.append(NavRecord(nav.seq, nav.command, starts[k], end))
            st.legs.append(
                LegRecord(
                    nav.seq,
                    starts[k],
                    end - starts[k],
                    float(np.linalg.norm(pts[k + 1] - pts[k])),
                    *speeds[k],
                    0.0,
                    k < len(navs) - 1,
                    False,
                )
            )
        st.t = t0 + float(run.t_s[-1])
    else:  # one leg after all (or nothing to fly): a leg from rest
        jerk, snap = tracks.jerk_and_snap(p)
        for nav, target in zip(navs, points[1:], strict=True):
            t_nav = st.t
            _fly_leg(st, nav.seq, target, jerk, snap, [], False)
            st.navs.append(NavRecord(nav.seq, nav.command, t_nav, st.t))
    st.pos = pts[-1].copy()
    last = navs[-1]
    st.hold_until(st.t + max(0, int(last.p1)))
    if st.navs:
        rec = st.navs[-1]
        st.navs[-1] = NavRecord(rec.seq, rec.command, rec.t_start_s, st.t)
    return i


#: The ground under every drone is the show frame's z = 0 (a flat site; launch slots on it).
def _ground_z(st: _State) -> float:
    return 0.0


def _wp_start(st: _State) -> None:
    """``ModeAuto::wp_start``: wp_nav not active (after a takeoff, from the ground) is
    initialised with the override's horizontal speed, then the override's climb and
    descent speeds."""
    if st.wp_active:
        return
    sp = st.speeds
    sp.wp_and_spline_init(st.params, sp.override_xy)
    if sp.override_up > 0.0:
        sp.up = sp.override_up
    if sp.override_dn > 0.0:
        sp.dn = sp.override_dn
    st.wp_active = True


def _fly_leg(
    st: _State,
    seq: int,
    target: np.ndarray,
    jerk: float,
    snap: float,
    later: list[Command],
    fast: bool,
) -> None:
    """``wp_start`` + ``set_wp_destination``: build the leg with the speeds in force, fly it."""
    p = st.params
    sp = st.speeds
    _wp_start(st)
    spec = tracks.TrackSpec(
        origin_m=tuple(st.pos),
        destination_m=tuple(target),
        speed_xy_ms=sp.xy,
        speed_up_ms=sp.up,
        speed_dn_ms=sp.dn,
        accel_xy_mss=p.wpnav_accel_mss,
        accel_z_mss=p.wpnav_accel_z_mss,
        jerk_msss=jerk,
        snap_mssss=snap,
    )
    index = len(st.leg_specs)
    if st.known is None:
        duration = 0.0  # first pass: only the speeds matter
    else:
        durations, first, specs = st.known
        if specs[first + index] == spec:
            duration = float(durations[first + index])
        else:  # a DO dropped in this pass changed the speeds: build this leg alone
            duration = tracks.duration_s(spec)

    # later DOs of the group start after the leg has started: a speed change then reaches
    # the leg in flight (set_speed_max), which our missions never rely on
    late = False
    dos_until = math.inf if st.known is None else st.t + duration
    for cmd in _later_dos_run(st, later, st.t, dos_until):
        if cmd.command == MAV_CMD_DO_CHANGE_SPEED and sp.change(cmd):
            late = True
            st.problems.append(
                f"seq {cmd.seq}: DO_CHANGE_SPEED reaches leg {seq} in flight; "
                "SCurve::set_speed_max, not the commanded speed, decides that leg"
            )
    st.leg_specs.append(spec)
    start = tuple(st.pos)
    st.legs.append(
        LegRecord(
            seq=seq,
            t_start_s=st.t,
            duration_s=duration,
            length_m=float(np.linalg.norm(target - st.pos)),
            speed_xy_ms=spec.speed_xy_ms,
            speed_up_ms=spec.speed_up_ms,
            speed_dn_ms=spec.speed_dn_ms,
            track_speed_ms=tracks.track_speed_ms(spec),
            fast=fast,
            late_speed_change=late,
        )
    )
    global_index = index + (st.known[1] if st.known is not None else 0)
    st.pieces.append(Piece("leg", st.t, st.t + duration, start, tuple(target), track=global_index))
    st.t += duration
    st.pos = np.array(target, dtype=np.float64)


def positions_at(flights: Sequence[Flight], t_s: np.ndarray) -> np.ndarray:
    """Where each flight is at the times ``t_s``: before its first piece at that piece's
    start, after its last at its end.

    Every piece's keyframe range is found in one vectorised search and the legs of all
    flights are sampled in one call per shared ``TrackSet``.

    Parameters
    ----------
    flights : sequence of Flight, n_drones long
        ``fly_missions``' result (or any flights).
    t_s : (n_samples,) float array, seconds on the show's time line, increasing

    Returns
    -------
    positions : (n_drones, n_samples, 3) float array, show-frame ENU metres
        NaN for a flight without pieces.
    """
    t_s = np.asarray(t_s, dtype=np.float64)
    out = np.full((len(flights), len(t_s), 3), np.nan)
    rows = [(d, p) for d, f in enumerate(flights) for p in f.pieces]
    if not rows:
        return out
    t0 = np.array([p.t0_s for _, p in rows])
    t1 = np.array([p.t1_s for _, p in rows])
    los = np.searchsorted(t_s, t0, side="left")
    his = np.searchsorted(t_s, t1, side="right")
    for d, f in enumerate(flights):
        if f.pieces:
            out[d] = f.pieces[0].start_m
            out[d, t_s > f.pieces[-1].t1_s] = f.pieces[-1].end_m
    legs: dict[int, list[tuple[int, int, int, float, int]]] = {}
    sets: dict[int, tracks.TrackSet] = {}
    for (d, piece), lo, hi in zip(rows, los.tolist(), his.tolist(), strict=True):
        if hi <= lo:
            continue
        if piece.kind == "hold":
            out[d, lo:hi] = piece.start_m
        elif piece.kind == "run":
            assert piece.run_t_s is not None and piece.run_m is not None
            tau = t_s[lo:hi] - piece.t0_s
            for axis in range(3):
                out[d, lo:hi, axis] = np.interp(tau, piece.run_t_s, piece.run_m[:, axis])
        elif piece.kind == "leg":
            key = id(flights[d].tracks)
            sets[key] = flights[d].tracks
            legs.setdefault(key, []).append((d, lo, hi, piece.t0_s, piece.track))
        else:
            assert piece.profile is not None
            out[d, lo:hi] = piece.start_m
            out[d, lo:hi, 2] = piece.start_m[2] + piece.profile.at(t_s[lo:hi] - piece.t0_s)
    for key, found in legs.items():
        width = max(hi - lo for _, lo, hi, _, _ in found)
        index = np.array([r[4] for r in found])
        tau = np.zeros((len(found), width))
        for m, (_, lo, hi, t0_leg, _) in enumerate(found):
            tau[m, : hi - lo] = t_s[lo:hi] - t0_leg
        pts = sets[key].points(index, tau)
        for m, (d, lo, hi, _, _) in enumerate(found):
            out[d, lo:hi] = pts[m, : hi - lo]
    return out
