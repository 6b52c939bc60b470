"""A drone's mission as AUTO flies it: the stored commands, the records of a flight, the
state AUTO keeps while flying (the position controller's speeds and overrides), and how
the DO commands between two NAVs run (``AP_Mission::advance_current_do_cmd``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from . import tracks, vertical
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
class Speeds:
    """The position controller's limits and ModeAuto's overrides (m/s)."""

    xy: float
    up: float
    dn: float
    override_xy: float = 0.0
    override_up: float = 0.0
    override_dn: float = 0.0

    @classmethod
    def initial(cls, p: CopterParams) -> Speeds:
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
class FlightState:
    params: CopterParams
    corner: Corner
    epoch_ms: int
    t: float
    pos: np.ndarray
    speeds: Speeds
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


def next_nav(commands: Sequence[Command], start: int) -> Command | None:
    for cmd in commands[start:]:
        if cmd.is_nav:
            return cmd
    return None


def target_of(cmd: Command, default: np.ndarray) -> np.ndarray:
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


def run_do(st: FlightState, cmd: Command) -> None:
    if cmd.command == MAV_CMD_DO_CHANGE_SPEED:
        st.speeds.change(cmd)


def later_dos_run(
    st: FlightState, later: list[Command], t_nav: float, t_end: float
) -> list[Command]:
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


#: The ground under every drone is the show frame's z = 0 (a flat site; launch slots on it).
def ground_z(st: FlightState) -> float:
    return 0.0
