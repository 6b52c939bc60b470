"""What every command shares: exit codes, signals and what a stopped command kept on disk,
the show loaded and checked before any work."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from typing import Any

from ..config import Show
from ..pipeline import load_checked_show as _load_checked_show

EXIT_OK = 0
EXIT_ERROR = 2  # bad input or an unsafe show
EXIT_FAILED = 1  # the job ran but did not succeed (an upload not verified, a rehearsal off plan)
EXIT_INTERNAL = 70  # a bug (EX_SOFTWARE): said in one line, SHOWGEN_DEBUG=1 for the traceback


# ---------------------------------------------------------------- signals and what was kept


class Interrupted(KeyboardInterrupt):
    """SIGINT, SIGTERM or SIGHUP: raised where the program is, so every ``finally`` and
    context manager on the way out cleans up (staging folder, fake fleet, temp folders).
    A KeyboardInterrupt, so the code that already handles Ctrl-C handles all three."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


#: What a command leaves on disk if it is stopped now (set as it goes; main prints it).
KEPT: dict[str, str] = {}
FIRED: list[int] = []
HANDLED_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def _on_signal(signum: int, frame: Any) -> None:
    if FIRED:  # cleaning up after the first one: the rest wait for the exit
        return
    FIRED.append(signum)
    # what asyncio would log about the tasks this ends ("Task exception was never
    # retrieved", with a traceback) is noise: the command is stopping, and says so in a line
    logging.getLogger("asyncio").disabled = True
    raise Interrupted(signum)


def install_signal_handlers() -> dict[int, Any]:
    """SIGTERM and SIGHUP end a command exactly as Ctrl-C does (exit 128 + signal).
    Returns the handlers they replace (none off the main thread, where Python has none)."""
    FIRED.clear()
    previous: dict[int, Any] = {}
    try:
        for sig in HANDLED_SIGNALS:
            previous[sig] = signal.signal(sig, _on_signal)
    except ValueError:  # not the main thread
        pass
    return previous


def kept(text: str) -> None:
    """Say what is left on disk should the command be stopped from now on."""
    KEPT["now"] = text


def interrupted_line(command: str, signum: int) -> str:
    """The one line a command stopped by ``signum`` ends with: what it kept on disk."""
    name = signal.Signals(signum).name
    what = KEPT.get("now") or {
        "build": "the staging folder was removed; nothing was written",
        "validate": "nothing was written",
        "report": "the staging folder was removed; the previous report is as it was",
        "rehearse": "nothing was written",
        "upload": "nothing was sent",
    }.get(command, "nothing was written")
    return f"showgen {command}: stopped by {name}; {what}"


# ---------------------------------------------------------------- shared checks


def load_checked_show(args: argparse.Namespace, drones: int | None = None) -> Show:
    """show.yaml loaded, its start time checked against now (``--allow-past-start``), and
    the output folder checked before any work. Prints the replay line when one applies."""
    show, said = _load_checked_show(
        args.show,
        allow_past_start=bool(getattr(args, "allow_past_start", False)),
        drones=drones,
        check_output=False,
    )
    if said:
        print(f"showgen {args.command}: {said}", file=sys.stderr)
    if getattr(args, "check_output", True):
        from ..fsio import check_show_folder

        check_show_folder(show.output)
    return show
