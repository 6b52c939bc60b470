"""load_show: show.yaml -> Show, every section read and checked."""

from __future__ import annotations

from pathlib import Path

from ..errors import ConfigError
from .reader import Node, read_text, read_yaml, shown
from .schema import SHOW_FORMAT_VERSION, RehearsalSettings, ReportSettings, Show, Timing, Wind
from .sections import (
    SQRT2,
    parse_utc,
    read_choreography,
    read_displays,
    read_fleet,
    read_launch,
    read_limits,
    read_mission,
    read_site,
)


def load_show(path: str | Path) -> Show:
    """Read and validate show.yaml; raise ConfigError with key, line and what is allowed.

    Parameters
    ----------
    path : str or Path
        The show.yaml: a regular UTF-8 file of at most ``MAX_SHOW_BYTES``. Display images
        and ``output`` are resolved against its folder.

    Returns
    -------
    Show
        The validated, frozen show in SI units: metres (site altitude above mean sea
        level; show-frame east/north/up from the origin on the ground), seconds, m/s, m/s²;
        degrees only for the site's latitude, longitude and heading and the displays'
        viewing angles; the liftoff as a tz-aware UTC datetime; ``output`` the absolute
        folder ``<output>/<name>``.

    Raises
    ------
    ConfigError
        One line: ``<file>:<line>: <dotted.key>: <what is wrong and what is allowed>``.
    """
    path = Path(path)
    file = str(path)
    text = read_text(path, file)
    data, lines = read_yaml(text, file)
    if not isinstance(data, dict):
        raise ConfigError(f"{file}: must be a YAML mapping with version, name, site, displays, ...")
    root = Node(data, "", None, lines, file)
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
            f"{SHOW_FORMAT_VERSION}), got {shown(version)}",
            "version",
        )
    name = root.string("name")
    if len(name) > 100 or not all(ch.isascii() and (ch.isalnum() or ch in "-_") for ch in name):
        raise root.fail(
            "must be at most 100 ASCII letters, digits, '-' and '_' (it names a folder), "
            f"got {shown(name)}",
            "name",
        )
    limits = read_limits(root)
    fleet = read_fleet(root)
    launch = read_launch(root, limits.min_separation_m)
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
        raise root.fail(f"must be a folder path, got {shown(output)}", "output")
    output = root.string("output", "missions")
    base_dir = path.resolve().parent
    return Show(
        version=SHOW_FORMAT_VERSION,
        name=name,
        source=path.resolve(),
        site=read_site(root),
        fleet=fleet,
        launch=launch,
        limits=limits,
        formation_spacing_m=spacing,
        displays=read_displays(root, base_dir),
        choreography=read_choreography(root),
        timing=Timing(start_utc=parse_utc(timing, "start_utc")),
        mission=read_mission(root, fleet.firmware),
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
