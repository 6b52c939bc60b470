"""The sections of show.yaml, each read into its dataclass with its values checked."""

from __future__ import annotations

import datetime as dt
import math
from pathlib import Path

from ..model import EDGE_OPERATORS
from .reader import Node, shown
from .schema import (
    Apf,
    Choreography,
    Display,
    Fleet,
    Geofence,
    Launch,
    Lights,
    Limits,
    MissionSettings,
    Site,
)

SQRT2 = math.sqrt(2.0)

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


def parse_utc(node: Node, key: str) -> dt.datetime:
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
                f"must be an ISO 8601 UTC time such as {example}, got {shown(v)}"
            ) from None
    else:
        raise child.fail(f"must be an ISO 8601 UTC time such as {example}, got {shown(v)}")
    offset = t.utcoffset()
    if offset is None:
        raise child.fail(
            f"has no UTC offset ({shown(str(v))}); end it with Z for UTC, e.g. {example}"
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


def read_site(root: Node) -> Site:
    """site: the show origin (WGS84 degrees, metres above mean sea level) and heading."""
    s = root.section("site", {"origin", "heading_deg"}, required=True)
    o = s.section("origin", {"lat_deg", "lon_deg", "alt_amsl_m"}, required=True)
    return Site(
        lat_deg=o.number("lat_deg", ge=-89.0, le=89.0, required=True),
        lon_deg=o.number("lon_deg", ge=-180.0, le=180.0, required=True),
        alt_amsl_m=o.number("alt_amsl_m", ge=-500.0, le=9000.0, required=True),
        heading_deg=s.number("heading_deg", 0.0, ge=0.0, lt=360.0),
    )


def read_fleet(root: Node) -> Fleet:
    """fleet: the drone count (or auto), firmware and network addressing."""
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


def read_launch(root: Node, min_sep: float) -> Launch:
    """launch: the grid (default spacing sqrt(2) x the separation), takeoff layers, landing."""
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


def read_limits(root: Node) -> Limits:
    """limits: separation, speeds, acceleration, ceiling and the geofence (box or polygon)."""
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


def read_displays(root: Node, base_dir: Path) -> tuple[Display, ...]:
    """displays: at least one, names unique, exactly one of size_m and pixel_scale_m each."""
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
        d = node.item(i)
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


def read_choreography(root: Node) -> Choreography:
    """choreography: assignment objective, planner, keyframe spacing and the APF's values."""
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


def read_mission(root: Node, firmware: str) -> MissionSettings:
    """mission: dialect, capacity, the autopilot's accelerations and radii, end, lights."""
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
