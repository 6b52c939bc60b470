"""What a rehearsal is asked for (``RehearsalOptions``) and whom it tells as it goes
(``Listener``: the CLI's console prints it; the rehearsal itself prints nothing)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from ..pipeline import Progress


class Listener(Progress, Protocol):
    """Hears a rehearsal as it goes: the stages of a show.yaml's build (``Progress``), the
    lines it says and the build's one-line result (``showgen.cli.console.Console``)."""

    def say(self, text: str) -> None:
        """A line for the operator now: 'rehearse: uploaded 20/20 missions ...'."""

    def result(self, text: str) -> None:
        """The build's result line, as ``showgen build`` ends with it."""


@dataclass(frozen=True)
class RehearsalOptions:
    speed: float | None = None  # None: as fast as telemetry keeps up (default_speed)
    loss: float = 0.0
    kill: int = 0
    wind: bool = False
    seed: int = 0
    out: Path | None = None
    # the listener hears no build stages and no 'rehearse:' lines (the build's notes and
    # result still reach it)
    quiet: bool = False
    telemetry_interval_s: float | None = None  # None: from the speed and the budget
    allow_past_start: bool = False  # a replay of a show whose start has passed
    # hears what is left on disk should the rehearsal be stopped from then on (the CLI's kept)
    on_kept: Callable[[str], None] | None = None
    listener: Listener | None = None  # None: the rehearsal goes silently
