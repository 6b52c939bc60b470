"""``formation_<name>.json``: the document of one display's formation, its writer and reader."""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ShowgenError
from ..model import DisplayFormation, Formation

FORMATION_FORMAT_VERSION = 1


def formation_document(df: DisplayFormation) -> dict[str, Any]:
    """The JSON document of one display's formation (``version`` first)."""
    f = df.formation
    return {
        "version": FORMATION_FORMAT_VERSION,
        "name": f.name,
        "frame": "show ENU, metres, origin on the ground at the show origin",
        "plane": df.plane,
        "operator": df.operator,
        "operator_rule": df.operator_rule,
        "edge_pixel_counts": dict(df.edge_pixel_counts),
        "point_count": int(df.point_count),
        "slot_count": int(len(f.positions)),
        "altitude_m": df.altitude_m,
        "distance_m": df.distance_m,
        "extent_m": float(df.extent_m),
        "viewing_angle_deg": float(df.viewing_angle_deg),
        "spacing_m": float(df.spacing_m),
        "min_pairwise_distance_m": (
            float(df.min_pairwise_distance_m) if math.isfinite(df.min_pairwise_distance_m) else None
        ),
        "capacity": int(df.capacity),
        "binding_limit": df.binding_limit,
        "nn_spread": {k: float(v) for k, v in df.nn_spread.items()},
        "fleet_rule": df.fleet_rule,
        "positions_m": [[round(float(c), 6) for c in p] for p in f.positions],
        "colors_rgb": [[int(c) for c in rgb] for rgb in f.colors],
        "lit": [bool(v) for v in f.lit],
    }


def write_formations(folder: Path, displays: Iterable[DisplayFormation]) -> None:
    """One ``formation_<name>.json`` per display in ``folder`` (atomic writes)."""
    from ..fsio import atomic_write_json  # the exporter's I/O, kept out of the stage

    folder = Path(folder)
    for df in displays:
        atomic_write_json(folder / f"formation_{df.formation.name}.json", formation_document(df))


def read_formation(path: Path) -> Formation:
    """Read a ``formation_<name>.json``; ShowgenError on a wrong version or shape."""
    import json

    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ShowgenError(f"{path}: no such formation file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ShowgenError(f"{path}: not a readable formation JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("version") != FORMATION_FORMAT_VERSION:
        got = doc.get("version") if isinstance(doc, dict) else None
        raise ShowgenError(
            f"{path}: formation version {got!r}, this showgen reads version "
            f"{FORMATION_FORMAT_VERSION}; rebuild with showgen build"
        )
    try:
        pos = np.asarray(doc["positions_m"], dtype=np.float64).reshape(-1, 3)
        col = np.asarray(doc["colors_rgb"], dtype=np.int64).reshape(-1, 3)
        lit = np.asarray(doc["lit"], dtype=bool).reshape(-1)
        name = str(doc["name"])
    except (KeyError, ValueError, TypeError) as exc:
        raise ShowgenError(f"{path}: formation file is malformed ({exc})") from None
    if (
        not (len(pos) == len(col) == len(lit))
        or not np.isfinite(pos).all()
        or col.min(initial=0) < 0
        or col.max(initial=0) > 255
    ):
        raise ShowgenError(
            f"{path}: positions_m (finite metres), colors_rgb (0..255) and lit must have one "
            "entry per slot"
        )
    return Formation(name=name, positions=pos, colors=col.astype(np.uint8), lit=lit)
