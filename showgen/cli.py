"""showgen build | validate | upload | rehearse | report.

The CLI is an edge: it reads files, calls the stages in order, writes through the exporters,
and turns every ShowgenError into one clear line on stderr and a non-zero exit.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from .errors import ShowgenError, UnsafeShowError
from .pipeline import Progress, fly_show, plan_show

__all__ = ["Progress", "build_parser", "fly_show", "main", "plan_show"]

EXIT_OK = 0
EXIT_ERROR = 2  # bad input or an unsafe show
EXIT_FAILED = 1  # the job ran but did not succeed (an upload not verified, a rehearsal off plan)


def cmd_build(args: argparse.Namespace) -> int:
    from . import mission, report, sensitivity, validate
    from .config import load_show
    from .formation import write_formations
    from .fsio import atomic_write_json, staged_folder

    show = load_show(args.show)
    progress = Progress(total=7, quiet=args.quiet)
    planned = plan_show(show, progress)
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
    with progress.stage("wind sensitivity"):
        wind = sensitivity.wind_sensitivity(show, choreo)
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
            )
            atomic_write_json(stage / "report.json", summary)
        with progress.stage("report"):
            if show.report.enabled and not args.no_report:
                report.write_report(stage / "report", show, planned["displays"], choreo, summary)
    print(report.one_line(summary, show.output))
    return EXIT_OK


def cmd_validate(args: argparse.Namespace) -> int:
    from . import sensitivity, validate
    from .config import load_show

    show = load_show(args.show)
    progress = Progress(total=3 + (1 if args.wind else 0), quiet=args.quiet)
    planned = plan_show(show, progress)
    check = planned["validation"]
    print(validate.summary_text(check, show.limits))
    if args.wind:
        with progress.stage("wind sensitivity"):
            wind = sensitivity.wind_sensitivity(show, planned["choreography"], runs=args.runs)
        print(sensitivity.summary_text(wind))
    return EXIT_OK if check.ok else EXIT_ERROR


def cmd_upload(args: argparse.Namespace) -> int:
    from . import link

    return link.run_upload_cli(args)


def cmd_rehearse(args: argparse.Namespace) -> int:
    from . import rehearse

    return rehearse.run_rehearse_cli(args)


def cmd_report(args: argparse.Namespace) -> int:
    from . import report

    return report.run_report_cli(args)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="showgen", description="Images to a drone light show on stock ArduPilot and PX4."
    )
    sub = p.add_subparsers(dest="command", required=True)

    b = sub.add_parser("build", help="plan, validate and write missions/<show>/")
    b.add_argument("show", help="the show.yaml")
    b.add_argument("--force", action="store_true", help="write missions even if validation fails")
    b.add_argument("--no-report", action="store_true", help="skip figures, animation and memo")
    b.add_argument("--quiet", action="store_true", help="no per-stage progress lines")
    b.set_defaults(func=cmd_build)

    v = sub.add_parser("validate", help="plan and check the show; write nothing")
    v.add_argument("show")
    v.add_argument("--wind", action="store_true", help="replay with bounded random wind")
    v.add_argument("--runs", type=int, default=None, help="wind replays (default: show.yaml)")
    v.add_argument("--quiet", action="store_true")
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
    r.set_defaults(func=cmd_rehearse)

    rp = sub.add_parser("report", help="figures, animation and memo for a show")
    rp.add_argument("show", help="the show.yaml")
    rp.add_argument("--quiet", action="store_true")
    rp.set_defaults(func=cmd_report)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except ShowgenError as exc:
        print(f"showgen {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(
            f"showgen {args.command}: interrupted; nothing half-written was kept", file=sys.stderr
        )
        return 130


if __name__ == "__main__":
    sys.exit(main())
