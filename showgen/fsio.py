"""Atomic file and folder writes: a failed or interrupted write leaves the old version whole.

Also the checks every command makes on its output paths before any work
(``check_output_folder``, ``check_show_folder``, ``check_output_file``), and the one-line
form of an OS error (``os_error_line``)."""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import json
import os
import shutil
import signal
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from .errors import ShowgenError, WriteError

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


def os_error_line(exc: OSError, path: Path | str | None = None, doing: str = "") -> str:
    """One line for an OS error: the path, what was being done, the cause, and a fix."""
    where = exc.filename if exc.filename is not None else path
    cause = exc.strerror or str(exc)
    fix = {
        errno.ENOSPC: "free some space on that disk",
        errno.EDQUOT: "free some space (disk quota)",
        errno.EROFS: "choose a folder on a writable disk",
        errno.EACCES: "choose a folder you may write, or fix its permissions",
        errno.EPERM: "choose a folder you may write, or fix its permissions",
        errno.ENOTDIR: "a part of the path is a file, not a folder",
        errno.EISDIR: "give a file name, not a folder",
        errno.ENAMETOOLONG: "use a shorter path",
    }.get(exc.errno or 0, "")
    text = f"{where}: {doing + ': ' if doing else ''}{cause}" + (f"; {fix}" if fix else "")
    return " ".join(text.split())


class OutputPathError(WriteError):
    """An output path that cannot be written: named with its cause before any work."""


def _nearest_existing(path: Path) -> Path:
    p = path
    while not os.path.lexists(p):
        if p.parent == p:
            break
        p = p.parent
    return p


def _probe_folder(folder: Path, what: str) -> None:
    """Create and remove a scratch folder in ``folder``: the way to know it takes writes
    (permissions, a read-only mount, /proc and the like all answer here)."""
    try:
        probe = tempfile.mkdtemp(prefix=".showgen-probe.", dir=folder)
    except OSError as exc:
        raise OutputPathError(os_error_line(exc, folder, f"{what} cannot be written")) from None
    with contextlib.suppress(OSError):
        os.rmdir(probe)


def check_output_folder(folder: Path | str, what: str = "output folder") -> Path:
    """Before any work: ``folder`` is a folder (or can be made one) that takes writes.

    Refused with one line: the path or a parent is a file, a symbolic link where the show's
    folder goes, unwritable, read-only. Nothing is created."""
    folder = Path(folder).absolute()
    if os.path.lexists(folder):
        if folder.is_symlink() and not folder.is_dir():
            raise OutputPathError(f"{folder}: {what} is a broken symbolic link; remove it")
        if not folder.is_dir():
            raise OutputPathError(
                f"{folder}: {what} exists and is not a folder; move it away or give another path"
            )
        _probe_folder(folder, what)
        return folder
    base = _nearest_existing(folder.parent)
    if not base.is_dir():
        raise OutputPathError(
            f"{folder}: {what} cannot be made, {base} is a file, not a folder; give another path"
        )
    _probe_folder(base, what)
    return folder


def check_show_folder(final: Path | str) -> Path:
    """``missions/<show>``: absent or a real folder (not a file, not a symbolic link), in a
    parent that takes writes. A file there is refused, never moved."""
    final = Path(final).absolute()
    if os.path.lexists(final):
        if final.is_symlink():
            raise OutputPathError(
                f"{final}: is a symbolic link, not a mission folder; showgen publishes a new "
                "set by exchanging folders: remove the link or set output: elsewhere"
            )
        if not final.is_dir():
            raise OutputPathError(
                f"{final}: exists and is not a folder (a file?); showgen does not move it: "
                "rename or remove it, or choose another name / output in show.yaml"
            )
    check_output_folder(final.parent, "output folder")
    return final


def check_output_file(path: Path | str, what: str = "output file") -> Path:
    """Before any work: ``path`` names a file that can be written (its folder exists, or
    can be made, and takes writes; it is not a folder)."""
    path = Path(path).absolute()
    if path.is_dir():
        raise OutputPathError(f"{path}: {what} is a folder; give a file name, e.g. {path}/out.json")
    if os.path.lexists(path) and not path.is_file():
        raise OutputPathError(f"{path}: {what} exists and is not a regular file; give another path")
    if path.is_file() and not os.access(path, os.W_OK):
        raise OutputPathError(
            f"{path}: {what} is not writable; fix its permissions or give another path"
        )
    check_output_folder(path.parent, f"the folder of the {what}")
    return path


# ---------------------------------------------------------------- publishing a folder

_RENAME_EXCHANGE = 2  # linux/fs.h
_AT_FDCWD = -100
_renameat2: Any = None


def _libc_renameat2() -> Any:
    global _renameat2
    if _renameat2 is None:
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            fn = libc.renameat2
            fn.argtypes = [
                ctypes.c_int,
                ctypes.c_char_p,
                ctypes.c_int,
                ctypes.c_char_p,
                ctypes.c_uint,
            ]
            fn.restype = ctypes.c_int
            _renameat2 = fn
        except (OSError, AttributeError):  # not Linux, or a libc before glibc 2.28
            _renameat2 = False
    return _renameat2


def exchange(a: Path, b: Path) -> bool:
    """Swap the folders at ``a`` and ``b`` in one atomic step (Linux renameat2 with
    RENAME_EXCHANGE): both names exist at every instant. False when the system or the
    file system does not offer it (ENOSYS, EINVAL: e.g. some network or FUSE file systems);
    any other error is raised as OSError."""
    fn = _libc_renameat2()
    if not fn:
        return False
    rc = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


#: How the last publish swapped the folders: "exchange" (atomic, renameat2) or a sentence
#: saying what the fallback did (the CLI prints it).
LAST_PUBLISH: dict[str, str] = {"method": ""}


class PublishLock:
    """``.<show>.lock`` beside the show's folder, held (flock) while one build writes and
    publishes it: a second build of the same show is refused at once, with the holder's pid.
    The lock file is removed by its holder (checked to be the same file it locked)."""

    def __init__(self, final: Path) -> None:
        self.path = final.parent / f".{final.name}.lock"
        self.fd: int | None = None

    def acquire(self) -> PublishLock:
        """Take the lock (flock on the lock file, our pid written in it) or fail at once
        naming the pid that holds it; retried when the holder removed the file meanwhile."""
        for _ in range(20):
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as exc:
                raise ShowgenError(os_error_line(exc, self.path, "lock file")) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = ""
                with contextlib.suppress(OSError, ValueError):
                    holder = os.pread(fd, 32, 0).decode().strip()
                os.close(fd)
                raise ShowgenError(
                    f"{self.path.parent / self.path.name[1:-5]}: another showgen "
                    f"(pid {holder or '?'}) is building this show now (lock {self.path}); "
                    "wait for it to finish, or build another show name"
                ) from None
            # the file may have been removed (and recreated) by the holder we waited on
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                os.ftruncate(fd, 0)
                os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
                self.fd = fd
                return self
            os.close(fd)
        raise ShowgenError(f"{self.path}: could not be locked; remove it if no build is running")

    def release(self) -> None:
        if self.fd is None:
            return
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)
        os.close(self.fd)
        self.fd = None


_SHIELDED = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Signals wait (blocked, then delivered) while the folders are swapped and the old set
    removed: an interrupted publish would leave the old set under its staging name."""
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, _SHIELDED)
    except (ValueError, OSError):  # not the main thread: nothing to hold
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def publish(stage: Path, final: Path) -> str:
    """Put the finished ``stage`` folder at ``final``; the previous set is removed.

    ``final`` never disappears: an existing set is exchanged with the stage in one atomic
    step (renameat2 RENAME_EXCHANGE), then removed under its staging name. Where the file
    system lacks the exchange, the old set is renamed aside and the new one renamed in (two
    renames: for an instant ``final`` is absent), which the returned sentence says."""
    with _signals_held():
        if not os.path.lexists(final):
            os.rename(stage, final)
            return "exchange"
        if not final.is_dir() or final.is_symlink():
            raise OutputPathError(
                f"{final}: exists and is not a folder; showgen does not move it: rename or "
                "remove it, or choose another name / output in show.yaml"
            )
        if exchange(stage, final):
            shutil.rmtree(stage, ignore_errors=True)
            return "exchange"
        old = Path(tempfile.mkdtemp(prefix=f".{final.name}.old.", dir=final.parent))
        os.rmdir(old)
        os.replace(final, old)
        try:
            os.replace(stage, final)
        except BaseException:
            os.replace(old, final)
            raise
        shutil.rmtree(old, ignore_errors=True)
        return (
            f"{final.parent} has no atomic folder exchange (renameat2 RENAME_EXCHANGE): the "
            "old set was renamed aside and the new one renamed in, so for an instant "
            f"{final} did not exist"
        )


@contextlib.contextmanager
def staged_folder(final: Path) -> Iterator[Path]:
    """Yield an empty staging folder beside ``final``; on success it replaces ``final`` whole.

    Checked first: ``final`` is absent or a folder (a file there is refused, not moved), its
    parent takes writes, and no other build of the same show holds its lock file. On any
    exception (Ctrl-C, SIGTERM, a full disk) the staging folder is removed and ``final`` is
    untouched; an OS error comes out as one ShowgenError line naming the path and cause.
    The swap is ``publish``: ``final`` exists at every instant."""
    final = check_show_folder(final)
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(os_error_line(exc, final.parent, "cannot make the folder")) from None
    lock = PublishLock(final).acquire()
    try:
        try:
            stage = Path(
                tempfile.mkdtemp(prefix=f".{final.name}.building.", dir=final.parent)
            ).absolute()
            os.chmod(
                stage, 0o755
            )  # mkdtemp makes 0700; the crew reads missions from other accounts
        except OSError as exc:
            raise OutputPathError(
                os_error_line(exc, final.parent, "cannot make a staging folder")
            ) from None
        _ACTIVE_STAGES.add(stage)
        try:
            yield stage
            os.sync()  # everything written into the stage is on disk before it becomes the show
            LAST_PUBLISH["method"] = publish(stage, final)
        except OSError as exc:
            if isinstance(exc, ShowgenError):
                raise
            raise WriteError(
                os_error_line(exc, stage, "writing the mission set")
                + f"; nothing was published, {final} is as it was"
            ) from None
        finally:
            _ACTIVE_STAGES.discard(stage)
            if os.path.lexists(stage):
                with _signals_held():
                    shutil.rmtree(stage, ignore_errors=True)
    finally:
        lock.release()
