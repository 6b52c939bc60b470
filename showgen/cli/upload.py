"""``showgen upload missions/<show>``: the mission set to a fleet, verified by read-back."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ..errors import ShowgenError
from .common import FIRED, kept

#: The most drones one --only may name (fleet.count's own bound).
MAX_DRONE_ID = 100_000


def add_parser(sub: Any) -> argparse.ArgumentParser:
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
    from pathlib import Path

    from .. import link
    from ..fsio import check_output_file

    check_only(args.only)
    if args.json_out:
        check_output_file(Path(args.json_out), "--json file")
    kept("nothing was sent")
    watch = _WatchStderr(sys.stderr)
    sys.stderr = watch
    try:
        code = link.run_upload_cli(args)
        if code == 130 and FIRED:  # the uploader said it was interrupted; by which signal
            return 128 + FIRED[0]
        return code
    except KeyboardInterrupt as exc:
        if watch.said_interrupted:
            exc.already_said = True  # type: ignore[attr-defined]
        raise
    finally:
        sys.stderr = watch.inner
