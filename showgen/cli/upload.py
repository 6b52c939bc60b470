"""``showgen upload missions/<show>``: the mission set to a fleet, verified by read-back."""

from __future__ import annotations

import argparse
import asyncio
import datetime as dt
import sys
from pathlib import Path
from typing import Any

from ..errors import ShowgenError
from ..fsio import atomic_write_json
from ..link.prepare import PARAMS_MODES, dry_run_text, id_ranges, prepare_upload
from ..link.progress import UploadProgress, format_table, report_dict, summary_line
from ..link.upload import DroneResult, UploadTimings, upload_jobs_async
from ..link.wire import read_signing_key
from .common import FIRED, kept

EXIT_OK = 0
EXIT_FAILED = 1

#: The most drones one --only may name (fleet.count's own bound).
MAX_DRONE_ID = 100_000


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """``showgen upload``'s arguments, on the CLI's subcommand parsers ``sub``."""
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
    u.add_argument(
        "--params",
        choices=PARAMS_MODES,
        default="set",
        help="the parameter sheet (params.parm): set and verify it on every drone (default), "
        "only check it, or skip it",
    )
    u.add_argument(
        "--allow-unsigned",
        action="store_true",
        help="with --signing-key: accept unsigned packets from vehicles (not recommended)",
    )
    u.set_defaults(func=run)
    return u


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


def run(args: argparse.Namespace) -> int:
    """``showgen upload``: check the options, then ``_upload``; the exit code (128 + the
    signal's number when a signal interrupted the upload)."""
    from ..fsio import check_output_file

    check_only(args.only)
    if args.json_out:
        check_output_file(Path(args.json_out), "--json file")
    kept("nothing was sent")
    watch = _WatchStderr(sys.stderr)
    sys.stderr = watch
    try:
        code = _upload(args)
        if code == 130 and FIRED:  # the uploader said it was interrupted; by which signal
            return 128 + FIRED[0]
        return code
    except KeyboardInterrupt as exc:
        if watch.said_interrupted:
            exc.already_said = True  # type: ignore[attr-defined]
        raise
    finally:
        sys.stderr = watch.inner


def _finite(name: str, value: float, minimum: float = 0.0) -> float:
    import math

    if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= minimum:
        raise ShowgenError(f"{name} {value} must be a finite number more than {minimum:g}")
    return float(value)


def _upload(args: argparse.Namespace) -> int:
    """``showgen upload``: 0 if every drone is verified, 1 otherwise (ShowgenError: bad input)."""
    _finite("--heartbeat-timeout", args.heartbeat_timeout)
    if args.heartbeat_timeout > 3600:
        raise ShowgenError(f"--heartbeat-timeout {args.heartbeat_timeout} s is over an hour")
    if args.concurrency < 1:
        raise ShowgenError(f"--concurrency {args.concurrency} must be at least 1")
    # ``--params`` comes from add_upload_options; a parser without it sets the sheet when
    # the mission set has one and says so when it has none
    params_mode = getattr(args, "params", None)
    if params_mode is None:
        from ..files import read_manifest as _rm

        folder = Path(args.missions)
        has_sheet = folder.is_dir() and getattr(_rm(folder), "params", None) is not None
        params_mode = "set" if has_sheet else "skip"
        if not has_sheet:
            print(
                "showgen upload: the mission set has no parameter sheet (params.parm); "
                "the drones' parameters are not set",
                file=sys.stderr,
            )
    allow_unsigned = bool(getattr(args, "allow_unsigned", False))
    prepared = prepare_upload(args.missions, args.fleet, args.only, args.fence, params_mode)
    key = read_signing_key(args.signing_key) if args.signing_key else None
    if allow_unsigned and key is None:
        raise ShowgenError("--allow-unsigned needs --signing-key (it loosens signing)")
    if allow_unsigned:
        print(
            "showgen upload: --allow-unsigned: unsigned packets from vehicles are accepted; "
            "an unsigned impostor with the fleet's sysids could answer",
            file=sys.stderr,
        )
    if args.dry_run:
        print(dry_run_text(prepared, key is not None))
        return EXIT_OK
    started = dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    progress = UploadProgress(len(prepared.jobs))
    timings = UploadTimings()
    finished: dict[int, DroneResult] = {}

    def on_result(r: DroneResult) -> None:
        finished[r.drone_id] = r
        progress(r)

    try:
        results = asyncio.run(
            upload_jobs_async(
                list(prepared.jobs),
                prepared.fleet,
                signing_key=key,
                force_armed=args.force_armed,
                concurrency=args.concurrency,
                heartbeat_timeout_s=args.heartbeat_timeout,
                on_result=on_result,
                timings=timings,
                allow_unsigned=allow_unsigned,
            )
        )
    except KeyboardInterrupt:
        # one line, and no second one from showgen.cli: the exit code says interrupted
        progress.close()
        done = sorted(d for d, r in finished.items() if r.verified)
        rest = [j.drone_id for j in prepared.jobs if j.drone_id not in done]
        print(
            f"showgen upload: interrupted after {len(done)} of {len(prepared.jobs)} drones were "
            "verified; the others may hold a partial mission (ArduPilot replaces items as they "
            f"arrive). Run again (--only {id_ranges(rest) or 'none'}) to upload and verify them.",
            file=sys.stderr,
        )
        return 130
    finally:
        progress.close()
    print(format_table(results))
    print(summary_line(results, timings.wall_s))
    if args.json_out:
        atomic_write_json(
            Path(args.json_out),
            report_dict(
                results,
                show=prepared.show,
                missions=str(prepared.folder),
                fleet=prepared.fleet.path,
                started_utc=started,
                wall_s=timings.wall_s,
                signed=key is not None,
                fence=prepared.fence_items is not None,
            ),
        )
    failed: list[DroneResult] = [r for r in results if not r.verified]
    for r in failed:
        print(
            f"showgen upload: drone {r.drone_id} (network {r.network}, sysid {r.sysid}) "
            f"not verified: {r.reason}",
            file=sys.stderr,
        )
    if failed:
        ids = id_ranges([r.drone_id for r in failed])
        print(f"showgen upload: re-run just these with --only {ids}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK
