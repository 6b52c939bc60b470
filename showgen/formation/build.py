"""build_displays, the stage: every display's formation with one fleet size N."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from ..errors import ShowgenError
from ..model import DisplayFormation, Formation
from .placement import (
    binding_limit,
    check_airspace,
    display_geometry,
    spare_slots,
    to_show_frame,
)
from .prepare import Prepared, _where, prepare_display
from .sampling import linspace_sample, nn_stats, sample_colors, sample_points


def _fleet_size(show: Any, prepared: Sequence[Prepared]) -> tuple[int, str]:
    """N and the rule in words."""
    grid = show.launch.rows * show.launch.cols
    if show.fleet.count is not None:
        return show.fleet.count, f"configured: fleet.count {show.fleet.count}"
    fixed = [show.displays[p.index].points for p in prepared]
    free = [p for p, f in zip(prepared, fixed, strict=True) if f is None]
    if free:
        low = min(free, key=lambda p: p.capacity)
        n = min(low.capacity, grid)
        why = (
            f"auto: display {show.displays[low.index].name!r} holds {low.capacity} points at "
            f"{show.formation_spacing_m:g} m, the fewest"
        )
    else:
        n = min(max(f for f in fixed if f is not None), grid)
        why = "auto: the most points any display lights"
    if n == grid and (not free or low.capacity > grid):
        why += f"; capped at the launch grid's {grid} slots"
    return n, why


def build_displays(show: Any) -> tuple[DisplayFormation, ...]:
    """Every display's formation with exactly N slots (N = fleet.count or auto).

    Parameters
    ----------
    show : Show
        The validated show.yaml: displays (images read here, the stage's only I/O), site
        heading, launch grid, limits and the formation spacing (metres).

    Returns
    -------
    tuple of DisplayFormation, one per display in show.yaml's order
        Each ``formation.positions`` (N, 3) float array, show-frame ENU metres (the lit
        points first, then the parked spares), ``colors`` (N, 3) uint8, ``lit`` (N,) bool;
        with the edge maps, the operator and its rule, the geometry and the spread figures.

    Raises
    ------
    ShowgenError
        One line naming the display: an unreadable image, no edges, too few points at the
        spacing, a display above the ceiling or outside the geofence.
    """
    spacing = show.formation_spacing_m
    prepared = [prepare_display(show, i) for i in range(len(show.displays))]
    n, why_n = _fleet_size(show, prepared)
    out: list[DisplayFormation] = []
    for p in prepared:
        i, d = p.index, show.displays[p.index]
        where = _where(show, i)
        points = d.points
        n_lit = n if points is None else points
        if n_lit > n:
            raise ShowgenError(
                f"{where}: points {n_lit} is more than the fleet's {n} drones; lower "
                "displays[].points or raise fleet.count"
            )
        if p.capacity < n_lit:
            need = "points" if points is not None else "fleet.count"
            size = (
                f"size_m {d.size_m:g}"
                if d.size_m is not None
                else f"pixel_scale_m {d.pixel_scale_m:g}"
            )
            raise ShowgenError(
                f"{where}: its edges hold only {p.capacity} points at formation.spacing_m "
                f"{spacing:g} m, fewer than the {n_lit} drones it must place; raise {size} "
                f"(capacity grows with it), lower formation.spacing_m (not below "
                f"limits.min_separation_m {show.limits.min_separation_m:g}), or lower {need} "
                "(or set fleet.count: auto)"
            )
        if n_lit == p.capacity:
            lit_xy, used = p.full_points, spacing
        else:
            lit_xy, used = sample_points(p.paths_m, n_lit, spacing)
        geo = display_geometry(show, d, p)
        lit_pos = to_show_frame(lit_xy, geo)
        spare_pos = spare_slots(n - n_lit, d, geo, spacing)
        positions = np.concatenate([lit_pos, spare_pos], axis=0)
        check_airspace(show, i, d, positions, geo)
        colors = np.zeros((n, 3), np.uint8)
        colors[:n_lit] = sample_colors(p.image_rgb, lit_xy / p.scale_m)
        lit = np.zeros(n, bool)
        lit[:n_lit] = True
        if n >= 2:
            dmin = float(cKDTree(positions).query(positions, k=2)[0][:, 1].min())
        else:
            dmin = math.inf
        spread = nn_stats(lit_xy, p.edge_xy_m)
        spread["spacing_used_m"] = float(used)
        base_lin = linspace_sample(p.maps[p.operator], n_lit) * p.scale_m
        lin = nn_stats(base_lin, p.edge_xy_m)
        spread.update({f"linspace_{k}": v for k, v in lin.items()})
        out.append(
            DisplayFormation(
                formation=Formation(name=d.name, positions=positions, colors=colors, lit=lit),
                operator=p.operator,
                operator_rule=p.rule,
                edge_pixel_counts=dict(p.counts),
                edge_maps=p.maps,
                image_rgb=p.image_rgb,
                point_count=n_lit,
                plane=d.plane,
                altitude_m=geo["h"] if d.plane == "horizontal" else None,
                distance_m=geo["h"] if d.plane == "vertical" else None,
                extent_m=geo["extent"],
                viewing_angle_deg=d.viewing_angle_deg,
                spacing_m=spacing,
                min_pairwise_distance_m=dmin,
                capacity=p.capacity,
                binding_limit=binding_limit(show, d, geo, lit_pos, p.capacity, n_lit),
                nn_spread=spread,
                fleet_rule=why_n,
            )
        )
    return tuple(out)
