"""showgen rehearse: fly a built show on the fake fleet (sitl) over loopback, flown vs planned.

``rehearse(target, RehearsalOptions(...)) -> (report dict, exit code)``; the CLI entry is
``run_rehearse_cli(args)``. The comparison itself is pure: ``showgen.rehearsal_compare``.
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
    run_rehearse_cli,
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
    "run_rehearse_cli",
    "summary_text",
]
