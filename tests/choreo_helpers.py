"""Small shows for the choreography, timing and validation tests (no images needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from showgen.config import Show, load_show
from showgen.model import DisplayFormation, Formation

SMALL_YAML = """\
version: 1
name: tiny-show
site:
  origin: {{lat_deg: 30.75, lon_deg: 103.93, alt_amsl_m: 500.0}}
fleet: {{count: {n}}}
launch:
  rows: {rows}
  cols: {cols}
  spacing_m: 3.0
  takeoff_altitude_m: 5.0
  takeoff_layer_m: 2.0
  takeoff_layers: 2
  landing: {landing}
limits:
  min_separation_m: 1.5
  max_speed_h_ms: 10.0
  max_speed_v_ms: 2.0
  max_accel_ms2: 4.0
  max_altitude_m: 150.0
  geofence: {{box_m: 400.0, min_altitude_m: 0.0}}
displays:
  - {{name: grid, image: a.png, plane: vertical, size_m: 10, hold_s: 3}}
  - {{name: ring, image: b.png, plane: vertical, size_m: 10, hold_s: 2.5}}
choreography:
  objective: squared
  planner: {planner}
  sample_s: 0.5
timing:
  start_utc: "2026-12-31T20:00:00Z"
"""


def small_show(
    tmp_path: Path,
    *,
    n: int = 16,
    rows: int = 4,
    cols: int = 4,
    planner: str = "straight",
    landing: str = "own_slot",
) -> Show:
    path = tmp_path / "show.yaml"
    path.write_text(
        SMALL_YAML.format(n=n, rows=rows, cols=cols, planner=planner, landing=landing),
        encoding="utf-8",
    )
    return load_show(path)


def display(
    name: str,
    positions: np.ndarray,
    lit: np.ndarray | None = None,
    color: tuple[int, int, int] = (255, 0, 0),
) -> DisplayFormation:
    """A DisplayFormation made by hand (the formation stage's result, without the image)."""
    n = len(positions)
    lit = np.ones(n, dtype=bool) if lit is None else lit
    colors = np.tile(np.array(color, dtype=np.uint8), (n, 1))
    d = np.sqrt(((positions[:, None] - positions[None]) ** 2).sum(-1))
    d[np.arange(n), np.arange(n)] = np.inf
    return DisplayFormation(
        formation=Formation(name=name, positions=positions, colors=colors, lit=lit),
        operator="canny",
        operator_rule="configured",
        edge_pixel_counts={},
        edge_maps={},
        image_rgb=np.zeros((1, 1, 3), dtype=np.uint8),
        point_count=int(lit.sum()),
        plane="vertical",
        altitude_m=None,
        distance_m=30.0,
        extent_m=float(np.ptp(positions, axis=0).max()),
        viewing_angle_deg=25.0,
        spacing_m=2.13,
        min_pairwise_distance_m=float(d.min()),
        capacity=n,
        binding_limit="test",
    )


def vertical_grid(n: int, spacing: float = 2.13, y: float = 30.0, base: float = 20.0) -> np.ndarray:
    """n slots on a square-ish grid in the vertical plane y = const, facing the audience."""
    cols = int(np.ceil(np.sqrt(n)))
    r, c = np.divmod(np.arange(n), cols)
    return np.stack([(c - (cols - 1) / 2) * spacing, np.full(n, y), base + r * spacing], axis=1)


def vertical_ring(
    n: int, spacing: float = 2.13, y: float = 30.0, centre_z: float = 30.0
) -> np.ndarray:
    """n slots on a circle in the vertical plane y = const, neighbours ``spacing`` apart."""
    radius = spacing / (2 * np.sin(np.pi / n))
    a = 2 * np.pi * np.arange(n) / n
    return np.stack([radius * np.cos(a), np.full(n, y), centre_z + radius * np.sin(a)], axis=1)


def small_displays(n: int = 16) -> tuple[DisplayFormation, ...]:
    return (
        display("grid", vertical_grid(n), color=(255, 0, 0)),
        display("ring", vertical_ring(n), color=(0, 0, 255)),
    )
