"""showgen rehearse: fly a built show on the fake fleet (sitl) over loopback, flown vs planned.

``rehearse(target, RehearsalOptions(...)) -> (report dict, exit code)``; the command is
``showgen.cli.rehearse``, whose console is the ``Listener`` that hears the rehearsal as it
goes (this package prints nothing). What the flight is compared with: ``plan``; the
comparison itself is pure: ``showgen.rehearsal_compare``.
"""

from __future__ import annotations

from .options import Listener, RehearsalOptions
from .plan import Plan, load_plan
from .run import REHEARSAL_VERSION, default_speed, judge, rehearse, summary_text

__all__ = [
    "REHEARSAL_VERSION",
    "Listener",
    "Plan",
    "RehearsalOptions",
    "default_speed",
    "judge",
    "load_plan",
    "rehearse",
    "summary_text",
]
