"""Plain data that travels between the stages (DESIGN.md, "The data that travels").

Conventions shared by every stage:
- Show frame: local ENU, metres, x east, y north, z up, origin on the ground at the show origin.
- Drones are indexed 0..N-1 by launch slot (row-major over the launch grid). Every array
  whose first axis is N is in drone order unless its docstring says "slot order".
- Time: seconds after the show's absolute start (``Show.timing.start_utc``), t = 0 is liftoff.
  Every transition starts at a whole second (ArduPilot's NAV_DELAY has one-second resolution).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

EDGE_OPERATORS: tuple[str, ...] = ("sobel", "roberts", "prewitt", "laplacian", "canny")


@dataclass(frozen=True)
class Formation:
    """One picture in the sky: slot positions (slot order), their colours and which are lit.

    ``positions`` (N, 3) float64 show-frame metres; ``colors`` (N, 3) uint8 RGB;
    ``lit`` (N,) bool, False for spare drones parked out of the picture (lights off).
    """

    name: str
    positions: np.ndarray
    colors: np.ndarray
    lit: np.ndarray


@dataclass(frozen=True)
class DisplayFormation:
    """The formation stage's result for one display, with what the report quotes."""

    formation: Formation
    operator: str  # the operator used (one of EDGE_OPERATORS)
    operator_rule: str  # why: "configured" or the auto rule's words
    edge_pixel_counts: dict[str, int]  # all five operators
    edge_maps: dict[str, np.ndarray]  # operator -> (H, W) bool, for the report figure
    image_rgb: np.ndarray  # (H, W, 3) uint8, the source image
    point_count: int  # lit points (the picture); spare drones are the rest
    plane: str  # "horizontal" | "vertical"
    altitude_m: float | None  # horizontal plane: altitude of the plane
    distance_m: float | None  # vertical plane: audience distance
    extent_m: float  # largest extent AB of the picture
    viewing_angle_deg: float
    spacing_m: float  # formation spacing the sampler kept
    min_pairwise_distance_m: float  # measured over all slots, spare ones included
    capacity: int  # the most points the edges hold at spacing_m
    binding_limit: str  # which limit bounds this display's size, in words
    nn_spread: dict[str, float] = field(default_factory=dict)  # nearest-neighbour stats
    fleet_rule: str = ""  # how N was chosen: "configured" or the auto rule with numbers


@dataclass(frozen=True)
class Transition:
    """One move from a formation (drone order) to the next formation's slots."""

    name: str
    from_name: str
    to_name: str
    assignment: np.ndarray  # (N,) int: drone i goes to slot assignment[i] of the target
    planner: str  # "straight" | "apf" (what actually ran)
    objective: str  # "squared" | "distance" | "bottleneck"
    assignment_cost: float
    longest_flight_m: float
    solve_s: float
    t_start_s: float
    duration_s: float
    details: dict = field(default_factory=dict)  # planner/solver facts for report.json


@dataclass(frozen=True)
class Segment:
    """A stretch of the show's time line: takeoff, transition, hold or landing."""

    name: str
    kind: str  # "takeoff" | "transition" | "hold" | "landing"
    t_start_s: float
    t_end_s: float
    k_start: int  # keyframe index in Trajectories.t where it starts
    k_end: int  # keyframe index where it ends (inclusive)


@dataclass(frozen=True)
class Trajectories:
    """Every drone's timed path: piecewise linear between keyframes.

    ``t`` (K,) seconds; ``positions`` (N, K, 3) show-frame metres;
    ``colors`` (N, K, 3) uint8 (0, 0, 0 = lights off); ``segments`` in time order.
    """

    t: np.ndarray
    positions: np.ndarray
    colors: np.ndarray
    segments: tuple[Segment, ...]


@dataclass(frozen=True)
class Choreography:
    """The whole show from ground to ground."""

    launch_positions: np.ndarray  # (N, 3) on the ground, drone order
    landing_positions: np.ndarray  # (N, 3) on the ground, drone order
    transitions: tuple[Transition, ...]
    trajectories: Trajectories
    #: each move as the autopilot flies it (``moves.ScheduledMove``), in time order: what
    #: the mission builder encodes
    moves: tuple = ()


@dataclass(frozen=True)
class Violation:
    """One broken limit, with who, when, where and by how much."""

    kind: str  # "separation" | "speed_h" | "speed_v" | "accel" | "altitude" | "geofence" | ...
    drones: tuple[int, ...]
    t_s: float
    value: float
    limit: float
    message: str


@dataclass(frozen=True)
class ValidationResult:
    min_separation_m: float
    min_separation_at: tuple[int, int, float]  # (drone index a, drone index b, t s), 0-based
    max_speed_h_ms: float
    max_speed_v_ms: float
    max_accel_ms2: float
    max_altitude_m: float
    violations: tuple[Violation, ...]

    @property
    def ok(self) -> bool:
        return not self.violations


@dataclass(frozen=True)
class MissionItem:
    """One MAVLink MISSION_ITEM_INT, fields as the wire carries them.

    ``x``/``y`` are latitude/longitude in degrees × 1e7 (int) for global frames,
    ``z`` altitude in metres (relative to home for MAV_FRAME_GLOBAL_RELATIVE_ALT_INT).
    """

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = 0


@dataclass(frozen=True)
class DroneMission:
    """One drone's mission: its identity, timed waypoints (show frame) and MAVLink items."""

    drone_id: int  # 1-based, as in file names drone_0001
    network: int  # 0-based network index
    sysid: int  # 1..250
    waypoints_t: np.ndarray  # (M,) seconds: the simplified timed path the items encode
    waypoints: np.ndarray  # (M, 3) show-frame metres
    items: tuple[MissionItem, ...]
