"""showgen rehearse: fly a built show on the fake fleet (sitl) over loopback, flown vs planned.

``rehearse(target, RehearsalOptions(...)) -> (report dict, exit code)``; the command is
``showgen.cli.rehearse``, whose console is the ``Listener`` that hears the rehearsal as it
goes (this package prints nothing). The built show a rehearsal flies, what the flight is
compared with and the tolerances it is judged by: ``rehearsed_show``; the comparison itself is
pure: ``showgen.rehearsal_compare``.
"""

from __future__ import annotations

from .options import Listener, RehearsalOptions
from .rehearsed_show import RehearsedShow, load_rehearsed_show
from .run import REHEARSAL_VERSION, default_speed, judge, rehearse, summary_text

__all__ = [
    "REHEARSAL_VERSION",
    "Listener",
    "RehearsalOptions",
    "RehearsedShow",
    "default_speed",
    "judge",
    "load_rehearsed_show",
    "rehearse",
    "summary_text",
]
