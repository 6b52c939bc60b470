"""showgen build | validate | upload | rehearse | report.

The CLI is an edge: it reads files, calls the stages in order, writes through the exporters,
and turns every ShowgenError into one clear line on stderr and a non-zero exit.
"""

from __future__ import annotations

import argparse
import datetime as dt
import logging
import os
import signal
import sys
from collections.abc import Callable
from typing import Any

from .errors import ShowgenError, UnsafeShowError
from .pipeline import BUDGET_ENV, Progress, fly_show, plan_show

__all__ = ["Progress", "build_parser", "fly_show", "load_checked_show", "main", "plan_show"]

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
_FIRED: list[int] = []
HANDLED_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def _on_signal(signum: int, frame: Any) -> None:
    if _FIRED:  # cleaning up after the first one: the rest wait for the exit
        return
    _FIRED.append(signum)
    # what asyncio would log about the tasks this ends ("Task exception was never
    # retrieved", with a traceback) is noise: the command is stopping, and says so in a line
    logging.getLogger("asyncio").disabled = True
    raise Interrupted(signum)


def install_signal_handlers() -> dict[int, Any]:
    """SIGTERM and SIGHUP end a command exactly as Ctrl-C does (exit 128 + signal).
    Returns the handlers they replace (none off the main thread, where Python has none)."""
    _FIRED.clear()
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


def _interrupted_line(command: str, signum: int) -> str:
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


def load_checked_show(args: argparse.Namespace, drones: int | None = None) -> Any:
    """show.yaml loaded, its start time checked against now (``--allow-past-start``), and
    the output folder checked before any work. Prints the replay line when one applies."""
    from .config import check_start_time, load_show
    from .fsio import check_show_folder

    show = load_show(args.show)
    said = check_start_time(
        show,
        dt.datetime.now(dt.UTC),
        allow_past=bool(getattr(args, "allow_past_start", False)),
        drones=drones,
    )
    if said:
        print(f"showgen {args.command}: {said}", file=sys.stderr)
    if getattr(args, "check_output", True):
        check_show_folder(show.output)
    return show


def cmd_build(args: argparse.Namespace) -> int:
    from . import mission, report, sensitivity, validate
    from .formation import write_formations
    from .fsio import LAST_PUBLISH, atomic_write_json, staged_folder

    show = load_checked_show(args)
    progress = Progress(total=8, quiet=args.quiet)
    notes: list[str] = []
    planned = plan_show(show, progress, force=args.force, notes=notes)
    for line in notes:
        print(f"showgen build: {line}", file=sys.stderr)
    choreo, check = planned["choreography"], planned["validation"]
    if not check.ok and not args.force:
        raise UnsafeShowError(
            validate.describe(check) + "; missions not written (--force to override)"
        )
    flight = fly_show(show, choreo, progress, check_wind=False)
    missions, check_flown = flight["missions"], flight["validation"]
    if not check_flown.ok and not args.force:
        raise UnsafeShowError(
            "the missions as the autopilot flies them: "
            + validate.describe(check_flown)
            + "; missions not written (--force to override)"
        )
    if flight["spread_failures"] and not args.force:
        raise UnsafeShowError(
            flight["spread_failures"][0]
            + f" ({len(flight['spread_failures'])} corners of the parameter spread fail); "
            "missions not written (--force to override)"
        )
    if show.mission.dialect == "px4":
        print(
            "showgen build: PX4 missions are timed on ArduCopter's model; their timing is "
            "unverified against PX4's own controller",
            file=sys.stderr,
        )
    with progress.stage("wind sensitivity"):
        wind = sensitivity.wind_sensitivity(show, choreo)
    kept(f"the staging folder was removed; {show.output} is as it was")
    with staged_folder(show.output) as stage:
        with progress.stage("export"):
            write_formations(stage, planned["displays"])
            mission.write_mission_set(stage, show, missions)
            summary = report.summarize(
                show,
                planned["displays"],
                choreo,
                check,
                check_flown,
                missions,
                wind,
                progress.timings,
                spread=flight["spread"],
            )
            from .rehearse.run import settings_for_report

            summary["rehearsal"] = settings_for_report(show)  # what a folder rehearsal judges by
            atomic_write_json(stage / "report.json", summary)
        with progress.stage("report"):
            if show.report.enabled and not args.no_report:
                report.write_report(stage / "report", show, planned["displays"], choreo, summary)
    kept(f"{show.output} was published whole")
    if LAST_PUBLISH["method"] != "exchange":
        print(f"showgen build: {LAST_PUBLISH['method']}", file=sys.stderr)
    print(report.one_line(summary, show.output))
    return EXIT_OK


def cmd_validate(args: argparse.Namespace) -> int:
    from . import sensitivity, validate

    args.check_output = False  # validate writes nothing
    show = load_checked_show(args)
    if args.runs is not None and not 1 <= args.runs <= 1000:
        raise ShowgenError(f"--runs {args.runs}: give 1..1000 wind replays")
    progress = Progress(total=5 + (1 if args.wind else 0), quiet=args.quiet)
    planned = plan_show(show, progress)
    check = planned["validation"]
    flight = fly_show(show, planned["choreography"], progress, check_wind=False)
    print(validate.summary_text(flight["validation"], show.limits))
    for line in flight["spread_failures"]:
        print(f"FAIL {line}")
    if not flight["spread_failures"] and flight["spread"]:
        worst = min(flight["spread"], key=lambda c: c.min_separation_m)
        print(
            f"parameter spread: {len(flight['spread'])} autopilots hold the show (least "
            f"separation {worst.min_separation_m:.2f} m, {worst.corner})"
        )
    if args.wind:
        with progress.stage("wind sensitivity"):
            wind = sensitivity.wind_sensitivity(show, planned["choreography"], runs=args.runs)
        print(sensitivity.summary_text(wind))
    ok = check.ok and flight["validation"].ok and not flight["spread_failures"]
    return EXIT_OK if ok else EXIT_ERROR


#: The most drones one --only may name (fleet.count's own bound).
MAX_DRONE_ID = 100_000


def check_only(text: str | None) -> None:
    """``--only``: every id and range end a whole number 1..MAX_DRONE_ID, before the
    uploader expands the ranges (``1-99999999999`` would be a list of 10^11 ids)."""
    if text is None:
        return
    for part in text.split(","):
        for end in part.strip().split("-", 1):
            end = end.strip()
            if end.isdigit() and int(end) > MAX_DRONE_ID:
                raise ShowgenError(
                    f"--only {text[:60]!r}: {end[:20]} is not a drone id (1..{MAX_DRONE_ID}); "
                    "write e.g. --only 3,17,20-25"
                )


class _WatchStderr:
    """sys.stderr, noting whether the uploader printed its own line about an interruption."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.said_interrupted = False

    def write(self, text: str) -> int:
        if "interrupted" in text:
            self.said_interrupted = True
        return self.inner.write(text)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def cmd_upload(args: argparse.Namespace) -> int:
    from pathlib import Path

    from . import link
    from .fsio import check_output_file

    check_only(args.only)
    if args.json_out:
        check_output_file(Path(args.json_out), "--json file")
    kept("nothing was sent")
    watch = _WatchStderr(sys.stderr)
    sys.stderr = watch
    try:
        code = link.run_upload_cli(args)
        if code == 130 and _FIRED:  # the uploader said it was interrupted; by which signal
            return 128 + _FIRED[0]
        return code
    except KeyboardInterrupt as exc:
        if watch.said_interrupted:
            exc.already_said = True  # type: ignore[attr-defined]
        raise
    finally:
        sys.stderr = watch.inner


def cmd_rehearse(args: argparse.Namespace) -> int:
    from pathlib import Path

    from . import rehearse
    from .fsio import check_output_folder

    if args.out is not None:
        check_output_folder(Path(args.out), "--out folder")
    return rehearse.run_rehearse_cli(args)


def cmd_report(args: argparse.Namespace) -> int:
    from . import report

    return report.run_report_cli(args)


class _Parser(argparse.ArgumentParser):
    """argparse with its error in one line (the usage is one ``--help`` away)."""

    def error(self, message: str) -> Any:
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())}; see {self.prog} --help\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="showgen", description="Images to a drone light show on stock ArduPilot and PX4."
    )
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    b = sub.add_parser("build", help="plan, validate and write missions/<show>/")
    b.add_argument("show", help="the show.yaml")
    b.add_argument(
        "--force",
        action="store_true",
        help="write missions even if validation fails or the show outlasts the batteries",
    )
    b.add_argument("--no-report", action="store_true", help="skip figures, animation and memo")
    b.add_argument("--quiet", action="store_true", help="no per-stage progress lines")
    _common(b)
    b.set_defaults(func=cmd_build)

    v = sub.add_parser("validate", help="plan and check the show; write nothing")
    v.add_argument("show")
    v.add_argument("--wind", action="store_true", help="replay with bounded random wind")
    v.add_argument("--runs", type=int, default=None, help="wind replays (default: show.yaml)")
    v.add_argument("--quiet", action="store_true")
    _common(v)
    v.set_defaults(func=cmd_validate)

    u = sub.add_parser("upload", help="upload missions/<show> to a fleet, verified by read-back")
    u.add_argument("missions", help="the built missions folder, missions/<show>")
    u.add_argument("--fleet", help="fleet.yaml: how to reach each network")
    u.add_argument("--only", help="drone ids to (re-)upload, e.g. 3,17,250")
    u.add_argument("--dry-run", action="store_true", help="check manifest, files and fleet only")
    u.add_argument("--json", dest="json_out", help="write the result table as JSON here")
    u.add_argument("--signing-key", help="file with the 32-byte MAVLink 2 signing key (hex)")
    u.add_argument("--force-armed", action="store_true", help="upload to armed vehicles too")
    u.add_argument("--fence", action="store_true", help="upload and verify the geofence too")
    u.add_argument("--concurrency", type=int, default=32, help="transfers in flight per network")
    u.add_argument("--heartbeat-timeout", type=float, default=10.0, help="seconds to wait")
    u.set_defaults(func=cmd_upload)

    r = sub.add_parser("rehearse", help="fly the show on a fake fleet on loopback")
    r.add_argument("show", help="show.yaml or a built missions/<show> folder")
    r.add_argument("--speed", type=float, default=None, help="clock multiple of real time")
    r.add_argument("--loss", type=float, default=0.0, help="packet loss fraction, 0..1")
    r.add_argument("--kill", type=int, default=0, help="drones that stop answering mid-show")
    r.add_argument("--wind", action="store_true", help="fake vehicles feel bounded wind")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--out", help="where rehearsal.json goes (default: the missions folder)")
    _common(r)
    r.set_defaults(func=cmd_rehearse)

    rp = sub.add_parser("report", help="figures, animation and memo for a show")
    rp.add_argument("show", help="the show.yaml")
    rp.add_argument("--quiet", action="store_true")
    _common(rp, start=False)
    rp.set_defaults(func=cmd_report)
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
    from .fsio import os_error_line

    KEPT.clear()
    budget_env = os.environ.get(BUDGET_ENV)
    previous = install_signal_handlers()
    command = "?"
    try:
        args = build_parser().parse_args(argv)
        command = args.command
        if getattr(args, "memory_budget", None):
            from .pipeline import machine_ram_bytes, parse_budget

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
            print(_interrupted_line(command, signum), file=sys.stderr)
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


if __name__ == "__main__":
    sys.exit(main())
