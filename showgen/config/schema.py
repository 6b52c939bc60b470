"""The Show dataclasses: show.yaml once validated, frozen, in SI units.

``load_show`` (``showgen.config.load``) builds them; every stage reads them.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
from dataclasses import dataclass, field
from pathlib import Path

SHOW_FORMAT_VERSION = 1


@dataclass(frozen=True)
class Site:
    """Where the show is: the origin on the ground (WGS84) and the audience's heading."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    heading_deg: float  # the direction the audience faces (towards the show), clockwise from north


@dataclass(frozen=True)
class Fleet:
    """How many drones fly, on which firmware, and how they are reached."""

    count: int | None  # None = auto: the most points every display holds
    firmware: str  # "ardupilot" | "px4"
    drones_per_network: int  # <= 250 (MAVLink sysids are 8 bits; 251..255 for ground stations)
    base_port: int  # network k is reached on UDP base_port + k (sitl and fleet.yaml)


@dataclass(frozen=True)
class Launch:
    """The launch grid on the ground, the takeoff layers and where drones land."""

    rows: int
    cols: int
    spacing_m: float
    takeoff_altitude_m: float  # lowest takeoff layer, metres above ground
    takeoff_layer_m: float  # vertical step between takeoff layers (downwash)
    takeoff_layers: int  # number of layers drones are spread over
    landing: str  # "own_slot" | "nearest_free"

    @property
    def area_m2(self) -> float:
        return max(self.rows - 1, 0) * self.spacing_m * max(self.cols - 1, 0) * self.spacing_m


@dataclass(frozen=True)
class Geofence:
    """The air space: a polygon in the show frame between two altitudes (metres)."""

    kind: str  # "box" | "polygon"
    polygon_en_m: tuple[tuple[float, float], ...]  # (east, north) corners, show frame
    min_altitude_m: float
    max_altitude_m: float


@dataclass(frozen=True)
class Limits:
    """What the validator holds every trajectory to (metres, m/s, m/s²)."""

    min_separation_m: float
    max_speed_h_ms: float
    max_speed_v_ms: float
    max_accel_ms2: float
    max_altitude_m: float
    geofence: Geofence
    # What timing plans under, per axis, when the autopilot accelerates more gently than the
    # limit (ArduPilot WPNAV_ACCEL / WPNAV_ACCEL_Z): None = max_accel_ms2. Validation keeps
    # checking max_accel_ms2; these only keep the plan flyable by a stock autopilot.
    plan_accel_h_ms2: float | None = None
    plan_accel_v_ms2: float | None = None

    def timing_limits(self, accel_h_ms2: float, accel_v_ms2: float) -> Limits:
        """These limits with the planning accelerations capped at the autopilot's."""
        return dataclasses.replace(
            self,
            plan_accel_h_ms2=min(self.max_accel_ms2, accel_h_ms2),
            plan_accel_v_ms2=min(self.max_accel_ms2, accel_v_ms2),
        )


@dataclass(frozen=True)
class Display:
    """One picture and how it is shown."""

    name: str
    image: Path  # resolved against show.yaml's folder
    operator: str  # one of EDGE_OPERATORS or "auto"
    plane: str  # "horizontal" | "vertical"
    viewing_angle_deg: float
    size_m: float | None  # largest extent AB in metres, or None when pixel_scale_m is given
    pixel_scale_m: float | None  # metres per pixel, or None when size_m is given
    base_altitude_m: float  # vertical plane: altitude of the picture's lowest edge
    hold_s: float
    line: int  # line in show.yaml, for messages
    points: int | None = None  # lit points; None = every drone lights the picture, else spares park


@dataclass(frozen=True)
class Apf:
    """The improved artificial potential field (the paper's values as defaults)."""

    k_attract: float  # k_a
    d_goal_star_m: float  # attraction capped beyond this distance to goal
    k_repulse: float  # k_r
    n: float  # exponent on the distance to goal
    radius_m: float  # R: repulsion acts inside this distance
    step_m: float  # l at the start
    decay: float  # step multiplier once within d_goal_star of the goal
    min_step_m: float
    perturbation_m: float  # random kick out of local minima
    converge_m: float  # arrival tolerance
    max_iterations: int | None  # None = derived from distance and step
    seed: int
    schedule: str = "fixed"  # "fixed" (constant step, shrinking near goal) | "paper" (l·decay^k)
    path_tolerance_m: float | None = None  # path thinning tolerance; None = 5% of min separation
    keep_apart_m: float | None = None  # step limiter distance; None = 1.2 x min separation, 0 off


@dataclass(frozen=True)
class Choreography:
    """How the transitions are assigned, planned and sampled."""

    objective: str  # "squared" | "distance" | "bottleneck"
    planner: str  # "auto" | "straight" | "apf"
    apf: Apf
    sample_s: float  # keyframe spacing of the trajectories


@dataclass(frozen=True)
class Timing:
    """When the show lifts off."""

    start_utc: dt.datetime  # liftoff, whole second, tz-aware UTC


@dataclass(frozen=True)
class Lights:
    """How the drones' lights are driven: DO_SET_SERVO outputs and their PWM range."""

    mode: str  # "off" | "servo" | "script"
    servo_channels: tuple[int, int, int]  # R, G, B servo outputs for DO_SET_SERVO
    pwm_min: int
    pwm_max: int


@dataclass(frozen=True)
class MissionSettings:
    """How the missions are written, and the autopilot's settings they assume."""

    dialect: str  # "ardupilot" | "px4"
    capacity_items: int
    wp_accel_ms2: float  # the autopilot's horizontal acceleration (ArduPilot WPNAV_ACCEL)
    acceptance_radius_m: float
    end: str  # "land" | "rtl"
    lights: Lights
    wp_accel_z_ms2: float = 1.0  # the autopilot's vertical acceleration (ArduPilot WPNAV_ACCEL_Z)
    land_speed_ms: float = 0.5  # the autopilot's final descent (ArduCopter LAND_SPEED, below 10 m)


@dataclass(frozen=True)
class Wind:
    """The bounded random wind of the sensitivity study."""

    max_force_ms2: float  # bound on the random wind acceleration
    gust_s: float  # correlation time of the wind
    runs: int
    seed: int
    track_omega_rad_s: float = 1.5  # position-hold bandwidth of the drones' controller
    common_fraction: float = 0.0  # 0 = each drone its own gusts (worst case), 1 = one wind for all


@dataclass(frozen=True)
class ReportSettings:
    """What the report draws, and the battery endurance it compares against."""

    enabled: bool
    animation: bool
    animation_fps: int
    animation_seconds: float
    flight_time_s: float  # battery endurance the memo compares against


@dataclass(frozen=True)
class RehearsalSettings:
    """What a rehearsal tolerates between the fleet and the plan (metres)."""

    max_deviation_m: float
    arrival_tolerance_m: float
    min_separation_m: float | None  # None = limits.min_separation_m


@dataclass(frozen=True)
class Show:
    """The validated show.yaml, every section in its dataclass."""

    version: int
    name: str
    source: Path  # the show.yaml this came from
    site: Site
    fleet: Fleet
    launch: Launch
    limits: Limits
    formation_spacing_m: float
    displays: tuple[Display, ...]
    choreography: Choreography
    timing: Timing
    mission: MissionSettings
    wind: Wind
    report: ReportSettings
    rehearsal: RehearsalSettings
    output: Path  # the show's own folder: <output>/<name>
    raw: dict = field(repr=False, compare=False, default_factory=dict)
    raw_lines: dict = field(repr=False, compare=False, default_factory=dict)  # key -> line
