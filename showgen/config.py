"""show.yaml -> Show: a validated, frozen description of the show.

Every error names the key (dotted path), the line where the YAML parser knows it, and
what is allowed. Defaults and where they come from are documented in README.md
("show.yaml, key by key").
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import math
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .errors import ConfigError
from .model import EDGE_OPERATORS

SHOW_FORMAT_VERSION = 1
SQRT2 = math.sqrt(2.0)

MAX_SHOW_BYTES = 4_000_000  # a show.yaml is a few kB; a long geofence polygon is still < 1 MB
MAX_YAML_NODES = 200_000  # values in show.yaml, aliases expanded
MAX_YAML_DEPTH = 50
MAX_INTEGER = 10**15  # larger than any count, port, seed or length show.yaml holds
MAX_TEXT = 1000  # a name, an image path

# Physical bounds: values no show drone flies, refused before any planning. They are wide
# on purpose (an operator may fly a slow show or a racing quad), and they keep the plan's
# size finite: the show lasts roughly distance / speed, and its keyframes are that over
# choreography.sample_s.
# - Horizontal speed 0.1..30 m/s: under 0.1 m/s a 100 m move takes 17 minutes, a hover
#   for practical purposes; ArduCopter's WPNAV_SPEED tops out at 20 m/s (2000 cm/s) and no
#   show airframe flies 30.
# - Vertical speed 0.1..10 m/s: ArduCopter's WPNAV_SPEED_UP allows up to 10 m/s
#   (1000 cm/s), WPNAV_SPEED_DN 5 m/s.
# - Acceleration 0.1..20 m/s²: ArduCopter's WPNAV_ACCEL is 0.5..10 m/s² (50..1000 cm/s²);
#   20 m/s² is a tilt of ~64°, past any show airframe's angle limit.
# - Keyframe spacing 0.01..10 s: below 10 ms the plan would be finer than ArduCopter's
#   position controller updates (400 Hz main loop, 2.5 ms, but waypoint navigation and
#   GPS at 5..50 Hz); above 10 s a transition is too coarsely sampled to validate.
SPEED_H_BOUNDS = (0.1, 30.0)
SPEED_V_BOUNDS = (0.1, 10.0)
ACCEL_BOUNDS = (0.1, 20.0)
SAMPLE_S_BOUNDS = (0.01, 10.0)


# ---------------------------------------------------------------- the Show dataclasses


@dataclass(frozen=True)
class Site:
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    heading_deg: float  # the direction the audience faces (towards the show), clockwise from north


@dataclass(frozen=True)
class Fleet:
    count: int | None  # None = auto: the most points every display holds
    firmware: str  # "ardupilot" | "px4"
    drones_per_network: int  # <= 250 (MAVLink sysids are 8 bits; 251..255 for ground stations)
    base_port: int  # network k is reached on UDP base_port + k (sitl and fleet.yaml)


@dataclass(frozen=True)
class Launch:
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
    kind: str  # "box" | "polygon"
    polygon_en_m: tuple[tuple[float, float], ...]  # (east, north) corners, show frame
    min_altitude_m: float
    max_altitude_m: float


@dataclass(frozen=True)
class Limits:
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
    objective: str  # "squared" | "distance" | "bottleneck"
    planner: str  # "auto" | "straight" | "apf"
    apf: Apf
    sample_s: float  # keyframe spacing of the trajectories


@dataclass(frozen=True)
class Timing:
    start_utc: dt.datetime  # liftoff, whole second, tz-aware UTC


@dataclass(frozen=True)
class Lights:
    mode: str  # "off" | "servo" | "script"
    servo_channels: tuple[int, int, int]  # R, G, B servo outputs for DO_SET_SERVO
    pwm_min: int
    pwm_max: int


@dataclass(frozen=True)
class MissionSettings:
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
    max_force_ms2: float  # bound on the random wind acceleration
    gust_s: float  # correlation time of the wind
    runs: int
    seed: int
    track_omega_rad_s: float = 1.5  # position-hold bandwidth of the drones' controller
    common_fraction: float = 0.0  # 0 = each drone its own gusts (worst case), 1 = one wind for all


@dataclass(frozen=True)
class ReportSettings:
    enabled: bool
    animation: bool
    animation_fps: int
    animation_seconds: float
    flight_time_s: float  # battery endurance the memo compares against


@dataclass(frozen=True)
class RehearsalSettings:
    max_deviation_m: float
    arrival_tolerance_m: float
    min_separation_m: float | None  # None = limits.min_separation_m


@dataclass(frozen=True)
class Show:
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


# ---------------------------------------------------------------- reading YAML with lines


class _Node:
    """A YAML value with its dotted key path and line, read with checks that name both."""

    def __init__(self, value: Any, path: str, line: int | None, lines: dict[str, int], file: str):
        self.value = value
        self.path = path
        self.line = line
        self._lines = lines
        self._file = file

    def fail(self, what: str, path: str | None = None) -> ConfigError:
        p = path or self.path
        line = self._lines.get(p, self.line)
        where = f"{self._file}:{line}" if line else self._file
        return ConfigError(f"{where}: {p}: {what}")

    def child(self, key: str) -> _Node:
        path = f"{self.path}.{key}" if self.path else key
        value = self.value.get(key) if isinstance(self.value, dict) else None
        return _Node(value, path, self._lines.get(path, self.line), self._lines, self._file)

    def section(self, key: str, allowed: set[str], required: bool = False) -> _Node:
        node = self.child(key)
        if node.value is None:
            if required:
                raise self.fail(f"is missing; add a '{key}:' section", node.path)
            node.value = {}
        if not isinstance(node.value, dict):
            raise node.fail(f"must be a mapping of keys ({', '.join(sorted(allowed))})")
        node.check_keys(allowed)
        return node

    def check_keys(self, allowed: set[str]) -> None:
        for key in self.value:
            if key not in allowed:
                path = f"{self.path}.{key}" if self.path else str(key)
                raise self.fail(f"unknown key; allowed here: {', '.join(sorted(allowed))}", path)

    def number(
        self,
        key: str,
        default: float | None = None,
        *,
        gt: float | None = None,
        ge: float | None = None,
        le: float | None = None,
        lt: float | None = None,
        integer: bool = False,
        required: bool = False,
    ) -> float:
        node = self.child(key)
        v = node.value
        if v is None:
            if required or default is None:
                raise self.fail("is missing; give a number", node.path)
            return default
        kind = "a whole number" if integer else "a number"
        bounds = []
        if gt is not None:
            bounds.append(f"> {gt:g}")
        if ge is not None:
            bounds.append(f">= {ge:g}")
        if lt is not None:
            bounds.append(f"< {lt:g}")
        if le is not None:
            bounds.append(f"<= {le:g}")
        want = kind + (" " + " and ".join(bounds) if bounds else "")
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise node.fail(f"must be {want}, got {_shown(v)}")
        if isinstance(v, int) and abs(v) > MAX_INTEGER:
            # a float() of a 400-digit integer overflows; no show.yaml value is this large
            raise node.fail(f"must be {want}, got a {len(str(abs(v)))}-digit number")
        if not math.isfinite(v):
            raise node.fail(f"must be {want}, got {v!r}")
        if integer and not float(v).is_integer():
            raise node.fail(f"must be {want}, got {v!r}")
        if (
            (gt is not None and not v > gt)
            or (ge is not None and not v >= ge)
            or (lt is not None and not v < lt)
            or (le is not None and not v <= le)
        ):
            raise node.fail(f"must be {want}, got {v!r}")
        return int(v) if integer else float(v)

    def integer(self, key: str, default: int | None = None, **bounds: float) -> int:
        return int(self.number(key, default, integer=True, **bounds))

    def choice(self, key: str, allowed: tuple[str, ...], default: str | None = None) -> str:
        node = self.child(key)
        v = node.value
        if v is None:
            if default is None:
                raise self.fail(f"is missing; one of: {', '.join(allowed)}", node.path)
            return default
        if v is False and "off" in allowed:  # YAML 1.1 reads a bare `off` as False
            return "off"
        if not isinstance(v, str) or v not in allowed:
            raise node.fail(f"must be one of: {', '.join(allowed)}; got {_shown(v)}")
        return v

    def string(self, key: str, default: str | None = None) -> str:
        node = self.child(key)
        v = node.value
        if v is None:
            if default is None:
                raise self.fail("is missing; give a text value", node.path)
            return default
        if not isinstance(v, str) or not v.strip():
            raise node.fail(f"must be a non-empty text, got {_shown(v)}")
        if len(v) > MAX_TEXT or any(ord(ch) < 32 or ord(ch) == 127 for ch in v):
            raise node.fail(
                f"must be a text of at most {MAX_TEXT} printable characters (no control "
                f"characters), got {_shown(v)}"
            )
        return v

    def boolean(self, key: str, default: bool) -> bool:
        node = self.child(key)
        if node.value is None:
            return default
        if not isinstance(node.value, bool):
            raise node.fail(f"must be true or false, got {_shown(node.value)}")
        return node.value


def _shown(v: Any) -> str:
    """A value as a message quotes it: repr, cut to one short line."""
    text = repr(v)
    text = text.replace("\n", "\\n")
    return text if len(text) <= 60 else text[:57] + "..."


def one_line(text: str) -> str:
    """A message (a parser's, a library's) folded onto one line."""
    return " ".join(str(text).split())


def _read_yaml(text: str, file: str) -> tuple[Any, dict[str, int]]:
    """Parse show.yaml once: (data, dotted key path -> 1-based line).

    Refused with one line each: a syntax error (with its line), a key given twice in one
    mapping (both lines), a key that is not text, more than MAX_YAML_NODES values counted
    with every alias expanded (an alias bomb), nesting deeper than the parser's stack, and an
    integer too long to convert."""
    lines: dict[str, int] = {}
    loader = yaml.SafeLoader(text)
    try:
        try:
            root = loader.get_single_node()
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f"{file}:{mark.line + 1}" if mark else file
            problem = getattr(exc, "problem", None) or str(exc)
            raise ConfigError(
                f"{where}: not valid YAML ({one_line(problem)}); fix the syntax there"
            ) from None
        except RecursionError:
            raise ConfigError(
                f"{file}: nested too deeply to be a show.yaml; write it as plain sections"
            ) from None
        if root is None:
            return None, lines
        visited = 0

        def walk(node: yaml.Node, path: str, depth: int) -> None:
            nonlocal visited
            visited += 1
            if visited > MAX_YAML_NODES or depth > MAX_YAML_DEPTH:
                raise ConfigError(
                    f"{file}: more than {MAX_YAML_NODES} values or {MAX_YAML_DEPTH} levels "
                    "(anchors and aliases counted expanded); a show.yaml is far smaller"
                )
            if isinstance(node, yaml.MappingNode):
                seen: dict[str, int] = {}
                for k, v in node.value:
                    line = k.start_mark.line + 1
                    if not isinstance(k, yaml.ScalarNode):
                        raise ConfigError(
                            f"{file}:{line}: {path or 'top level'}: a key must be text"
                        )
                    key = str(k.value)
                    p = f"{path}.{key}" if path else key
                    if key in seen and key != "<<":
                        raise ConfigError(
                            f"{file}:{line}: {p}: given twice (lines {seen[key]} and {line}); "
                            "keep one"
                        )
                    seen[key] = line
                    lines[p] = line
                    walk(v, p, depth + 1)
            elif isinstance(node, yaml.SequenceNode):
                for i, v in enumerate(node.value):
                    p = f"{path}[{i}]"
                    lines[p] = v.start_mark.line + 1
                    walk(v, p, depth + 1)

        walk(root, "", 0)
        try:
            data = loader.construct_document(root)
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f"{file}:{mark.line + 1}" if mark else file
            problem = getattr(exc, "problem", None) or str(exc)
            raise ConfigError(
                f"{where}: not valid YAML ({one_line(problem)}); fix the value there"
            ) from None
        except (ValueError, OverflowError) as exc:  # an integer of > 4300 digits, a bad date
            raise ConfigError(
                f"{file}: a value cannot be read ({one_line(exc)[:120]}); give plain numbers "
                "of ordinary size"
            ) from None
    finally:
        loader.dispose()
    return data, lines


def _parse_utc(node: _Node, key: str) -> dt.datetime:
    """The liftoff time: ISO 8601 in UTC ('Z' or +00:00), a whole second, a sane year.

    A time without an offset, or with another offset, is refused: the missions count UTC
    seconds (ArduPilot's NAV_DELAY), and a local time read as UTC moves the show by hours."""
    child = node.child(key)
    v = child.value
    example = "2026-12-31T20:00:00Z"
    if v is None:
        raise node.fail(
            f"is missing; give the liftoff time as ISO 8601 UTC, e.g. {example}", child.path
        )
    if isinstance(v, dt.datetime):
        t = v
    elif isinstance(v, str) and len(v) <= 40:
        try:
            t = dt.datetime.fromisoformat(v.strip().replace("Z", "+00:00").replace("z", "+00:00"))
        except ValueError:
            raise child.fail(
                f"must be an ISO 8601 UTC time such as {example}, got {_shown(v)}"
            ) from None
    else:
        raise child.fail(f"must be an ISO 8601 UTC time such as {example}, got {_shown(v)}")
    offset = t.utcoffset()
    if offset is None:
        raise child.fail(
            f"has no UTC offset ({_shown(str(v))}); end it with Z for UTC, e.g. {example}"
        )
    if offset != dt.timedelta(0):
        raise child.fail(
            f"is not in UTC (offset {t.strftime('%z')}); give the same instant in UTC with Z, "
            f"e.g. {t.astimezone(dt.UTC).strftime('%Y-%m-%dT%H:%M:%SZ')}"
        )
    t = t.astimezone(dt.UTC)
    if t.microsecond:
        raise child.fail("must be a whole second (ArduPilot's NAV_DELAY counts whole seconds)")
    if not 2000 <= t.year <= 2200:
        raise child.fail(f"year {t.year} is not a show's; give the liftoff time, e.g. {example}")
    return t


def upload_lead_s(drones: int) -> float:
    """Seconds a show's start must lie ahead of now for the fleet to be uploaded, checked and
    started in time: 5 minutes, and 1 s a drone beyond 300 (the uploader verified 900 drones
    on loopback in well under that; a real radio link and a crew's checks take longer)."""
    return 300.0 + max(0, drones - 300) * 1.0


def check_start_time(
    show: Show, now: dt.datetime, *, allow_past: bool = False, drones: int | None = None
) -> str | None:
    """Refuse a start in the past or too soon for an upload (ConfigError naming the key and
    line); with ``allow_past`` (a replay or a rehearsal of an old show) return the sentence
    that says so instead. None when the start is fine."""
    start = show.timing.start_utc
    n = drones if drones is not None else (show.fleet.count or show.launch.rows * show.launch.cols)
    lead = upload_lead_s(n)
    ahead = (start - now).total_seconds()
    if ahead >= lead:
        return None
    when = start.strftime("%Y-%m-%dT%H:%M:%SZ")
    if ahead < 0:
        what = f"{when} is {_duration(-ahead)} in the past"
    else:
        what = f"{when} is only {_duration(ahead)} ahead, less than the {lead:.0f} s an upload of {n} drones needs"
    if allow_past:
        return f"timing.start_utc {what}; accepted for a replay (--allow-past-start)"
    line = show.raw_lines.get("timing.start_utc") if show.raw_lines else None
    where = f"{show.source}:{line}" if line else str(show.source)
    raise ConfigError(
        f"{where}: timing.start_utc: {what}; set a start at least {lead:.0f} s from now "
        "(or pass --allow-past-start for a replay)"
    )


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 172_800:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86_400:.0f} days"


# ---------------------------------------------------------------- the sections


def _site(root: _Node) -> Site:
    s = root.section("site", {"origin", "heading_deg"}, required=True)
    o = s.section("origin", {"lat_deg", "lon_deg", "alt_amsl_m"}, required=True)
    return Site(
        lat_deg=o.number("lat_deg", ge=-89.0, le=89.0, required=True),
        lon_deg=o.number("lon_deg", ge=-180.0, le=180.0, required=True),
        alt_amsl_m=o.number("alt_amsl_m", ge=-500.0, le=9000.0, required=True),
        heading_deg=s.number("heading_deg", 0.0, ge=0.0, lt=360.0),
    )


def _fleet(root: _Node) -> Fleet:
    f = root.section("fleet", {"count", "firmware", "drones_per_network", "base_port"})
    count_node = f.child("count")
    count: int | None
    if count_node.value in (None, "auto"):
        count = None
    else:
        count = f.integer("count", ge=1, le=100_000)
    return Fleet(
        count=count,
        firmware=f.choice("firmware", ("ardupilot", "px4"), "ardupilot"),
        drones_per_network=f.integer("drones_per_network", 250, ge=1, le=250),
        base_port=f.integer("base_port", 14550, ge=1024, le=65000),
    )


def _launch(root: _Node, min_sep: float) -> Launch:
    g = root.section(
        "launch",
        {
            "rows",
            "cols",
            "spacing_m",
            "takeoff_altitude_m",
            "takeoff_layer_m",
            "takeoff_layers",
            "landing",
        },
        required=True,
    )
    return Launch(
        rows=g.integer("rows", ge=1, le=1000, required=True),
        cols=g.integer("cols", ge=1, le=1000, required=True),
        spacing_m=g.number("spacing_m", round(SQRT2 * min_sep, 2), gt=0.0, le=1000.0),
        takeoff_altitude_m=g.number("takeoff_altitude_m", 5.0, gt=0.0, le=1000.0),
        takeoff_layer_m=g.number("takeoff_layer_m", 2.0, ge=0.0, le=100.0),
        takeoff_layers=g.integer("takeoff_layers", 2, ge=1, le=20),
        landing=g.choice("landing", ("own_slot", "nearest_free"), "own_slot"),
    )


def _limits(root: _Node) -> Limits:
    keys = {
        "min_separation_m",
        "max_speed_h_ms",
        "max_speed_v_ms",
        "max_accel_ms2",
        "max_altitude_m",
        "geofence",
    }
    lim = root.section("limits", keys)
    max_alt = lim.number("max_altitude_m", 150.0, gt=0.0, le=10_000.0)
    gf = lim.section("geofence", {"box_m", "polygon_en_m", "min_altitude_m"})
    if gf.child("box_m").value is not None and gf.child("polygon_en_m").value is not None:
        raise gf.fail("give either box_m or polygon_en_m, not both")
    poly_node = gf.child("polygon_en_m")
    if poly_node.value is not None:
        pts = poly_node.value
        ok = isinstance(pts, list) and 3 <= len(pts) <= 10_000
        ok = ok and all(
            isinstance(p, list)
            and len(p) == 2
            and all(
                isinstance(c, int | float)
                and not isinstance(c, bool)
                and abs(c) <= 100_000.0
                and math.isfinite(c)
                for c in p
            )
            for p in pts
        )
        if not ok:
            raise poly_node.fail(
                "must be a list of at least 3 (at most 10000) [east_m, north_m] corners, each a "
                "finite number of metres within 100 km of the origin"
            )
        area = 0.5 * abs(
            sum(
                float(pts[i][0]) * float(pts[i - 1][1]) - float(pts[i - 1][0]) * float(pts[i][1])
                for i in range(len(pts))
            )
        )
        if not area > 1.0:
            raise poly_node.fail(
                f"encloses {area:.3g} m²: the corners lie on a line or a point; give the "
                "corners of the show's air space in order"
            )
        polygon = tuple((float(e), float(n)) for e, n in pts)
        kind = "polygon"
    else:
        half = gf.number("box_m", 400.0, gt=0.0, le=100_000.0) / 2.0
        polygon = ((-half, -half), (half, -half), (half, half), (-half, half))
        kind = "box"
    return Limits(
        min_separation_m=lim.number("min_separation_m", 1.5, gt=0.0, le=100.0),
        max_speed_h_ms=lim.number(
            "max_speed_h_ms", 10.0, ge=SPEED_H_BOUNDS[0], le=SPEED_H_BOUNDS[1]
        ),
        max_speed_v_ms=lim.number(
            "max_speed_v_ms", 2.0, ge=SPEED_V_BOUNDS[0], le=SPEED_V_BOUNDS[1]
        ),
        max_accel_ms2=lim.number("max_accel_ms2", 4.0, ge=ACCEL_BOUNDS[0], le=ACCEL_BOUNDS[1]),
        max_altitude_m=max_alt,
        geofence=Geofence(
            kind=kind,
            polygon_en_m=polygon,
            min_altitude_m=gf.number("min_altitude_m", 0.0, ge=0.0, lt=max_alt),
            max_altitude_m=max_alt,
        ),
    )


def _displays(root: _Node, base_dir: Path) -> tuple[Display, ...]:
    node = root.child("displays")
    if not isinstance(node.value, list) or not node.value:
        raise node.fail("must be a list of at least one display (name, image, ...)")
    keys = {
        "name",
        "image",
        "operator",
        "plane",
        "viewing_angle_deg",
        "size_m",
        "pixel_scale_m",
        "base_altitude_m",
        "hold_s",
        "points",
    }
    out: list[Display] = []
    names: set[str] = set()
    for i, raw in enumerate(node.value):
        d = _Node(raw, f"displays[{i}]", node._lines.get(f"displays[{i}]"), node._lines, node._file)
        if not isinstance(raw, dict):
            raise d.fail("must be a mapping with name, image, plane, ...")
        d.check_keys(keys)
        name = d.string("name")
        if name in names:
            raise d.fail(f"duplicate display name {name!r}; names must be unique", f"{d.path}.name")
        names.add(name)
        image = base_dir / d.string("image")
        size_given = d.child("size_m").value is not None
        scale_given = d.child("pixel_scale_m").value is not None
        if size_given == scale_given:
            raise d.fail("give exactly one of size_m (largest extent, metres) or pixel_scale_m")
        out.append(
            Display(
                name=name,
                image=image,
                operator=d.choice("operator", (*EDGE_OPERATORS, "auto"), "auto"),
                plane=d.choice("plane", ("horizontal", "vertical"), "vertical"),
                viewing_angle_deg=d.number("viewing_angle_deg", 25.0, gt=1.0, lt=170.0),
                size_m=d.number("size_m", gt=0.0, le=10_000.0) if size_given else None,
                pixel_scale_m=d.number("pixel_scale_m", gt=0.0, le=100.0) if scale_given else None,
                base_altitude_m=d.number("base_altitude_m", 20.0, ge=0.0, le=10_000.0),
                hold_s=d.number("hold_s", 10.0, ge=0.0, le=3600.0),
                line=d.line or 0,
                points=None
                if d.child("points").value is None
                else d.integer("points", ge=1, le=100_000),
            )
        )
    return tuple(out)


def _choreography(root: _Node) -> Choreography:
    c = root.section("choreography", {"objective", "planner", "apf", "sample_s"})
    a = c.section(
        "apf",
        {
            "k_attract",
            "d_goal_star_m",
            "k_repulse",
            "n",
            "radius_m",
            "step_m",
            "decay",
            "min_step_m",
            "perturbation_m",
            "converge_m",
            "max_iterations",
            "seed",
            "schedule",
            "path_tolerance_m",
            "keep_apart_m",
        },
    )
    # the APF's steps bound its iterations (a path of L m takes about L / step_m of them)
    step = a.number("step_m", 0.5, ge=0.01, le=100.0)
    path_tol = a.child("path_tolerance_m").value
    keep_apart = a.child("keep_apart_m").value
    max_it = a.child("max_iterations").value
    return Choreography(
        objective=c.choice("objective", ("squared", "distance", "bottleneck"), "squared"),
        planner=c.choice("planner", ("auto", "straight", "apf"), "auto"),
        apf=Apf(
            k_attract=a.number("k_attract", 3.0, gt=0.0, le=1e6),
            d_goal_star_m=a.number("d_goal_star_m", 6.0 * step, gt=0.0, le=10_000.0),
            k_repulse=a.number("k_repulse", 10.0, ge=0.0, le=1e6),
            n=a.number("n", 2.0, ge=0.0, le=10.0),
            radius_m=a.number("radius_m", 3.0, gt=0.0, le=100.0),
            step_m=step,
            decay=a.number("decay", 0.99, gt=0.0, le=1.0),
            min_step_m=a.number("min_step_m", 0.05, ge=0.001, le=100.0),
            perturbation_m=a.number("perturbation_m", 0.1, ge=0.0, le=100.0),
            converge_m=a.number("converge_m", 0.05, ge=0.001, le=100.0),
            max_iterations=None
            if max_it is None
            else a.integer("max_iterations", ge=1, le=1_000_000),
            seed=a.integer("seed", 0, ge=0, le=2**32 - 1),
            schedule=a.choice("schedule", ("fixed", "paper"), "fixed"),
            path_tolerance_m=None if path_tol is None else a.number("path_tolerance_m", gt=0.0),
            keep_apart_m=None if keep_apart is None else a.number("keep_apart_m", ge=0.0),
        ),
        sample_s=c.number("sample_s", 0.5, ge=SAMPLE_S_BOUNDS[0], le=SAMPLE_S_BOUNDS[1]),
    )


def _mission(root: _Node, firmware: str) -> MissionSettings:
    m = root.section(
        "mission",
        {
            "dialect",
            "capacity_items",
            "wp_accel_ms2",
            "wp_accel_z_ms2",
            "land_speed_ms",
            "acceptance_radius_m",
            "end",
            "lights",
        },
    )
    dialect = m.choice("dialect", ("ardupilot", "px4"), firmware)
    li = m.section("lights", {"mode", "servo_channels", "pwm_min", "pwm_max"})
    ch_node = li.child("servo_channels")
    channels = ch_node.value if ch_node.value is not None else [9, 10, 11]
    if not (
        isinstance(channels, list)
        and len(channels) == 3
        and all(isinstance(c, int) and not isinstance(c, bool) and 1 <= c <= 16 for c in channels)
    ):
        raise ch_node.fail("must be three servo output numbers 1..16 for R, G, B, e.g. [9, 10, 11]")
    if len(set(channels)) != 3:
        raise ch_node.fail(
            f"gives one servo output to two colours ({channels}); R, G and B need three "
            "different outputs, e.g. [9, 10, 11]"
        )
    pwm_min = li.integer("pwm_min", 1000, ge=500, le=2500)
    pwm_max = li.integer("pwm_max", 2000, ge=500, le=2500)
    if pwm_min >= pwm_max:
        raise li.fail(
            f"pwm_min {pwm_min} must be below pwm_max {pwm_max} (the PWM of lights off and "
            "full on); swap them or fix one",
            f"{li.path}.pwm_min",
        )
    return MissionSettings(
        dialect=dialect,
        capacity_items=m.integer(
            "capacity_items", 700 if dialect == "ardupilot" else 500, ge=10, le=65535
        ),
        wp_accel_ms2=m.number("wp_accel_ms2", 2.5, ge=ACCEL_BOUNDS[0], le=ACCEL_BOUNDS[1]),
        wp_accel_z_ms2=m.number("wp_accel_z_ms2", 1.0, ge=ACCEL_BOUNDS[0], le=ACCEL_BOUNDS[1]),
        land_speed_ms=m.number("land_speed_ms", 0.5, ge=0.1, le=10.0),
        # WPNAV_RADIUS on every drone: ArduCopter drops a waypoint's own radius (param2);
        # WPNAV_WP_RADIUS_MIN is 5 cm (AC_WPNav::wp_and_spline_init)
        acceptance_radius_m=m.number("acceptance_radius_m", 0.5, ge=0.05, le=10.0),
        end=m.choice("end", ("land", "rtl"), "land"),
        lights=Lights(
            mode=li.choice("mode", ("off", "servo", "script"), "off"),
            servo_channels=(int(channels[0]), int(channels[1]), int(channels[2])),
            pwm_min=pwm_min,
            pwm_max=pwm_max,
        ),
    )


def _read_text(path: Path, file: str) -> str:
    """show.yaml's text: a regular file, at most MAX_SHOW_BYTES, UTF-8; else one line."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except FileNotFoundError:
        raise ConfigError(f"{file}: no such file; give the path of a show.yaml") from None
    except (OSError, ValueError) as exc:
        raise ConfigError(
            f"{file}: cannot be opened ({_os_cause(exc)}); give a readable show.yaml"
        ) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(f"{file}: is not a regular file; give the path of a show.yaml")
        if st.st_size > MAX_SHOW_BYTES:
            raise ConfigError(
                f"{file}: {st.st_size} bytes, more than a show.yaml holds "
                f"({MAX_SHOW_BYTES // 1_000_000} MB at most); give the show's YAML file"
            )
        with os.fdopen(os.dup(fd), "rb") as f:
            raw = f.read(MAX_SHOW_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{file}: cannot be read ({_os_cause(exc)})") from None
    finally:
        os.close(fd)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{file}: cannot be read as text (not UTF-8 at byte {exc.start}); save show.yaml "
            "as UTF-8"
        ) from None


def _os_cause(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return one_line(exc)


def load_show(path: str | Path) -> Show:
    """Read and validate show.yaml; raise ConfigError with key, line and what is allowed."""
    path = Path(path)
    file = str(path)
    text = _read_text(path, file)
    data, lines = _read_yaml(text, file)
    if not isinstance(data, dict):
        raise ConfigError(f"{file}: must be a YAML mapping with version, name, site, displays, ...")
    root = _Node(data, "", None, lines, file)
    root.check_keys(
        {
            "version",
            "name",
            "site",
            "fleet",
            "launch",
            "limits",
            "formation",
            "displays",
            "choreography",
            "timing",
            "mission",
            "wind",
            "report",
            "rehearsal",
            "output",
        }
    )
    version = root.child("version").value
    if type(version) is not int or version != SHOW_FORMAT_VERSION:  # True == 1 in Python
        raise root.fail(
            f"must be {SHOW_FORMAT_VERSION} (this showgen reads show.yaml version "
            f"{SHOW_FORMAT_VERSION}), got {_shown(version)}",
            "version",
        )
    name = root.string("name")
    if len(name) > 100 or not all(ch.isascii() and (ch.isalnum() or ch in "-_") for ch in name):
        raise root.fail(
            "must be at most 100 ASCII letters, digits, '-' and '_' (it names a folder), "
            f"got {_shown(name)}",
            "name",
        )
    limits = _limits(root)
    fleet = _fleet(root)
    launch = _launch(root, limits.min_separation_m)
    if fleet.count is not None and fleet.count > launch.rows * launch.cols:
        raise root.fail(
            f"{fleet.count} drones do not fit a {launch.rows} x {launch.cols} launch grid; "
            "raise launch.rows/cols or lower fleet.count",
            "fleet.count",
        )
    form = root.section("formation", {"spacing_m"})
    spacing = form.number("spacing_m", SQRT2 * limits.min_separation_m, gt=0.0, le=1000.0)
    if spacing < limits.min_separation_m:
        raise form.fail(
            f"must be at least limits.min_separation_m ({limits.min_separation_m:g} m); "
            f"the default is sqrt(2) x that = {SQRT2 * limits.min_separation_m:.2f} m",
            "formation.spacing_m",
        )
    timing = root.section("timing", {"start_utc"}, required=True)
    wind = root.section(
        "wind",
        {"max_force_ms2", "gust_s", "runs", "seed", "track_omega_rad_s", "common_fraction"},
    )
    rep = root.section(
        "report", {"enabled", "animation", "animation_fps", "animation_seconds", "flight_time_s"}
    )
    reh = root.section("rehearsal", {"max_deviation_m", "arrival_tolerance_m", "min_separation_m"})
    reh_sep = reh.child("min_separation_m").value
    output = root.child("output").value or "missions"
    if not isinstance(output, str):
        raise root.fail(f"must be a folder path, got {_shown(output)}", "output")
    output = root.string("output", "missions")
    base_dir = path.resolve().parent
    return Show(
        version=SHOW_FORMAT_VERSION,
        name=name,
        source=path.resolve(),
        site=_site(root),
        fleet=fleet,
        launch=launch,
        limits=limits,
        formation_spacing_m=spacing,
        displays=_displays(root, base_dir),
        choreography=_choreography(root),
        timing=Timing(start_utc=_parse_utc(timing, "start_utc")),
        mission=_mission(root, fleet.firmware),
        wind=Wind(
            max_force_ms2=wind.number("max_force_ms2", 0.5, ge=0.0, le=20.0),
            gust_s=wind.number("gust_s", 3.0, ge=0.1, le=600.0),
            runs=wind.integer("runs", 20, ge=1, le=1000),
            seed=wind.integer("seed", 0, ge=0, le=2**32 - 1),
            track_omega_rad_s=wind.number("track_omega_rad_s", 1.5, gt=0.0, le=20.0),
            common_fraction=wind.number("common_fraction", 0.0, ge=0.0, le=1.0),
        ),
        report=ReportSettings(
            enabled=rep.boolean("enabled", True),
            animation=rep.boolean("animation", True),
            animation_fps=rep.integer("animation_fps", 10, ge=1, le=60),
            animation_seconds=rep.number("animation_seconds", 30.0, gt=0.0, le=600.0),
            flight_time_s=rep.number("flight_time_s", 1200.0, gt=0.0, le=86_400.0),
        ),
        rehearsal=RehearsalSettings(
            max_deviation_m=reh.number("max_deviation_m", 2.0, gt=0.0, le=1000.0),
            arrival_tolerance_m=reh.number("arrival_tolerance_m", 1.0, gt=0.0, le=1000.0),
            min_separation_m=None
            if reh_sep is None
            else reh.number("min_separation_m", gt=0.0, le=100.0),
        ),
        output=(base_dir / output / name).resolve(),
        raw=data,
        raw_lines=lines,
    )
