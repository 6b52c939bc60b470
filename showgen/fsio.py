"""Atomic file and folder writes: a failed or interrupted write leaves the old version whole."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

# Staging folders being written now: a file inside one needs no fsync of its own, since the
# folder is synced once, as a whole, before it replaces the old one (thousands of missions
# would otherwise cost thousands of disk flushes).
_ACTIVE_STAGES: set[Path] = set()


def _in_stage(path: Path) -> bool:
    return any(stage in path.parents for stage in _ACTIVE_STAGES)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename."""
    path = Path(path).absolute()
    path.parent.mkdir(parents=True, exist_ok=True)
    durable = not _in_stage(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            if durable:
                f.flush()
                os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; missions and reports are for the crew to read
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False, allow_nan=False) + "\n")


@contextlib.contextmanager
def staged_folder(final: Path) -> Iterator[Path]:
    """Yield an empty staging folder beside ``final``; on success it replaces ``final`` whole.

    On any exception (Ctrl-C included) the staging folder is removed and ``final`` is untouched.
    The swap is two renames on one file system; the old folder is kept until the new one is in.
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{final.name}.building.", dir=final.parent)).absolute()
    os.chmod(stage, 0o755)  # mkdtemp makes 0700; the crew reads missions from other accounts
    _ACTIVE_STAGES.add(stage)
    try:
        yield stage
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    finally:
        _ACTIVE_STAGES.discard(stage)
    os.sync()  # everything written into the stage is on disk before it becomes the show
    old = None
    if final.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{final.name}.old.", dir=final.parent))
        os.rmdir(old)
        os.replace(final, old)
    try:
        os.replace(stage, final)
    except BaseException:
        if old is not None:
            os.replace(old, final)
        shutil.rmtree(stage, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
