"""showgen rehearse: fly a built show on the fake fleet (sitl) over loopback, flown vs planned.

``rehearse(target, RehearsalOptions(...)) -> (report dict, exit code)``; the command is
``showgen.cli.rehearse``. The comparison itself is pure: ``showgen.rehearsal_compare``.
"""

from __future__ import annotations

from .run import (
    REHEARSAL_VERSION,
    Plan,
    RehearsalOptions,
    default_speed,
    judge,
    load_plan,
    rehearse,
    summary_text,
)

__all__ = [
    "REHEARSAL_VERSION",
    "Plan",
    "RehearsalOptions",
    "default_speed",
    "judge",
    "load_plan",
    "rehearse",
    "summary_text",
]
