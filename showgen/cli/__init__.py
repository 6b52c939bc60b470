"""showgen build | validate | upload | rehearse | report.

The CLI is an edge and the only place that knows argparse: each command's module
(``build``, ``validate``, ``report``, ``upload``, ``rehearse``) turns its arguments into
plain calls (``pipeline.build_show``, ``pipeline.publish_show``, ``rehearse.rehearse``, the
uploader) and their results into output and an exit code; ``main`` turns every ShowgenError
into one clear line on stderr and a non-zero exit.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Callable
from typing import Any

from ..errors import ShowgenError
from ..pipeline import BUDGET_ENV
from . import build, rehearse, report, upload, validate
from .common import (
    EXIT_ERROR,
    EXIT_FAILED,
    EXIT_INTERNAL,
    EXIT_OK,
    KEPT,
    Interrupted,
    install_signal_handlers,
    interrupted_line,
    kept,
    load_checked_show,
)

__all__ = [
    "EXIT_ERROR",
    "EXIT_FAILED",
    "EXIT_INTERNAL",
    "EXIT_OK",
    "build_parser",
    "interrupted_line",
    "kept",
    "load_checked_show",
    "main",
]


class _Parser(argparse.ArgumentParser):
    """argparse with its error in one line (the usage is one ``--help`` away)."""

    def error(self, message: str) -> Any:
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())}; see {self.prog} --help\n")


def build_parser() -> argparse.ArgumentParser:
    """The ``showgen`` parser: one subcommand a module of this package."""
    p = _Parser(
        prog="showgen", description="Images to a drone light show on stock ArduPilot and PX4."
    )
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _common(build.add_parser(sub))
    _common(validate.add_parser(sub))
    upload.add_parser(sub)
    _common(rehearse.add_parser(sub))
    _common(report.add_parser(sub), start=False)
    return p


def _common(p: argparse.ArgumentParser, start: bool = True) -> None:
    if start:
        p.add_argument(
            "--allow-past-start",
            action="store_true",
            help="accept a timing.start_utc in the past or too close for an upload (a replay)",
        )
    p.add_argument(
        "--memory-budget",
        help=f"most memory a plan may take: 4G, 512M or 50%% of RAM (default {BUDGET_ENV} or 50%%)",
    )


def main(argv: list[str] | None = None) -> int:
    """Run one command: ShowgenError and OS errors one line on stderr and exit 2; SIGINT,
    SIGTERM and SIGHUP clean up, say what was kept, and exit 128 + the signal."""
    from ..fsio import os_error_line

    KEPT.clear()
    budget_env = os.environ.get(BUDGET_ENV)
    previous = install_signal_handlers()
    command = "?"
    try:
        args = build_parser().parse_args(argv)
        command = args.command
        if getattr(args, "memory_budget", None):
            from ..pipeline import machine_ram_bytes, parse_budget

            parse_budget(args.memory_budget, machine_ram_bytes())  # refused here if malformed
            os.environ[BUDGET_ENV] = args.memory_budget  # the rehearsal's build inherits it
        func: Callable[[argparse.Namespace], int] = args.func
        return func(args)
    except ShowgenError as exc:
        print(f"showgen {command}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_ERROR
    except OSError as exc:
        print(f"showgen {command}: error: {os_error_line(exc)}", file=sys.stderr)
        return EXIT_ERROR
    except MemoryError:
        print(
            f"showgen {command}: error: out of memory; lower the work (choreography.sample_s "
            f"up, fewer drones) or --memory-budget",
            file=sys.stderr,
        )
        return EXIT_ERROR
    except KeyboardInterrupt as exc:
        signum = exc.signum if isinstance(exc, Interrupted) else int(signal.SIGINT)
        if not getattr(exc, "already_said", False):
            print(interrupted_line(command, signum), file=sys.stderr)
        return 128 + signum
    except Exception as exc:  # a bug: one line for the operator, the traceback on request
        if os.environ.get("SHOWGEN_DEBUG"):
            raise
        print(
            f"showgen {command}: internal error: {type(exc).__name__}: {_one_line(exc)[:300]} "
            "(a bug in showgen; SHOWGEN_DEBUG=1 shows the traceback for the report)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    finally:
        if budget_env is None:  # a caller (a test) gets its own environment back
            os.environ.pop(BUDGET_ENV, None)
        else:
            os.environ[BUDGET_ENV] = budget_env
        for sig, handler in previous.items():  # and its own signal handlers
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())
