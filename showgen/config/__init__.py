"""show.yaml -> Show: a validated, frozen description of the show.

Every error names the key (dotted path), the line where the YAML parser knows it, and
what is allowed. Defaults and where they come from are documented in README.md
("show.yaml, key by key").

- ``reader``: show.yaml's text and YAML, with the line of every key, and ``Node``, the
  checked reads whose errors name key and line;
- ``schema``: the Show dataclasses;
- ``sections``: each section of show.yaml read into its dataclass, its values checked;
- ``load``: ``load_show``, the whole file;
- ``start_time``: whether the liftoff is far enough ahead for an upload.
"""

from __future__ import annotations

from .load import load_show
from .schema import (
    SHOW_FORMAT_VERSION,
    Apf,
    Choreography,
    Display,
    Fleet,
    Geofence,
    Launch,
    Lights,
    Limits,
    MissionSettings,
    RehearsalSettings,
    ReportSettings,
    Show,
    Site,
    Timing,
    Wind,
)
from .start_time import check_start_time, upload_lead_s

__all__ = [
    "SHOW_FORMAT_VERSION",
    "Apf",
    "Choreography",
    "Display",
    "Fleet",
    "Geofence",
    "Launch",
    "Lights",
    "Limits",
    "MissionSettings",
    "RehearsalSettings",
    "ReportSettings",
    "Show",
    "Site",
    "Timing",
    "Wind",
    "check_start_time",
    "load_show",
    "upload_lead_s",
]
