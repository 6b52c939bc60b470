"""Shared builders: the default show cut down to a small fleet, and a real choreography of it.

``make_show`` is show.yaml (site, limits, timing, mission settings, the three displays'
names and holds) with a fleet of ``n_side``² drones on an ``n_side`` x ``n_side`` launch grid;
``make_choreography`` flies it through ``showgen.choreograph.choreograph`` on hand-made
displays laid out like the default show's (vertical, facing the audience), so the result
carries the timed ``moves`` the mission builder encodes.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

from choreo_helpers import display, vertical_grid, vertical_ring

from showgen import choreograph
from showgen.config import Show, load_show
from showgen.model import Choreography

ROOT = Path(__file__).resolve().parents[1]


@functools.lru_cache(maxsize=1)
def _default_show() -> Show:
    return load_show(ROOT / "show.yaml")


def make_show(
    dialect: str = "ardupilot", *, n_side: int = 2, planner: str = "straight", **mission
) -> Show:
    """show.yaml with ``n_side``² drones, the given planner and mission settings."""
    show = _default_show()
    return dataclasses.replace(
        show,
        fleet=dataclasses.replace(show.fleet, count=n_side * n_side),
        launch=dataclasses.replace(show.launch, rows=n_side, cols=n_side),
        choreography=dataclasses.replace(show.choreography, planner=planner),
        mission=dataclasses.replace(show.mission, dialect=dialect, **mission),
    )


def hand_displays(n: int, spacing: float = 2.4) -> tuple:
    """The default show's three displays by name (dragon, uestc, firework), made by hand:
    a grid, a ring and a wider grid in vertical planes in front of the audience."""
    grid = vertical_grid(n, spacing=spacing, y=30.0, base=15.0)
    ring = vertical_ring(n, spacing=spacing, y=30.0, centre_z=25.0)
    wide = vertical_grid(n, spacing=spacing * 1.5, y=34.0, base=18.0)
    return (
        display("dragon", grid, color=(255, 0, 0)),
        display("uestc", ring, color=(0, 0, 255)),
        display("firework", wide, color=(0, 255, 0)),
    )


@functools.lru_cache(maxsize=8)
def _choreography(show_key: tuple, n: int) -> Choreography:
    show = _SHOWS[show_key]
    return choreograph.choreograph(show, hand_displays(n))


_SHOWS: dict[tuple, Show] = {}


def make_choreography(show: Show) -> Choreography:
    """The show's real choreography (``choreograph``) on ``hand_displays``; cached per
    fleet size and planner (the choreography does not depend on the mission settings)."""
    n = int(show.fleet.count)
    key = (n, show.launch.rows, show.launch.cols, show.choreography.planner)
    _SHOWS.setdefault(key, show)
    return _choreography(key, n)
