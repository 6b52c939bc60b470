"""Run independent pieces of a stage on the machine's cores (forked worker processes).

``fork_map(fn, payload, args)`` returns ``[fn(payload, a) for a in args]``, computed by up to
``workers()`` forked processes that inherit ``payload`` (a whole choreography, say) instead of
receiving it pickled; only ``args`` and the results cross the process boundary. It runs in
this process instead when there is one core, one piece, or other threads alive (a fork copies
their locks in whatever state they are), or when ``SHOWGEN_WORKERS=1``. ``run_jobs`` shares
one pool among the pieces of several such jobs (two stages' work side by side).
"""

from __future__ import annotations

import mmap
import multiprocessing
import os
import signal
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

_PAYLOADS: list[Any] = []


def workers() -> int:
    """Worker processes to use: ``SHOWGEN_WORKERS`` if set, else the cores this process may run on."""
    env = os.environ.get("SHOWGEN_WORKERS", "").strip()
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            pass
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class Job:
    """``fn(payload, a)`` for each of ``args``; ``finish`` makes the job's result of the list
    of their results (in order)."""

    fn: Callable[[Any, Any], Any]
    payload: Any
    args: Sequence[Any]
    finish: Callable[[list[Any]], Any] = list


def _run(task: tuple[int, Callable[[Any, Any], Any], Any]) -> Any:
    job, fn, arg = task
    return fn(_PAYLOADS[job], arg)


def fork_map(
    fn: Callable[[Any, Any], Any],
    payload: Any,
    args: Sequence[Any],
    then: Callable[[Any], Any] | None = None,
) -> list[Any]:
    """``[fn(payload, a) for a in args]``, in forked workers when that can help (module doc).

    ``then``: applied here to each result as it arrives, in order, while the workers go on
    with the next pieces (the list holds its returns instead).
    """
    return _fork([Job(fn, payload, args)], then)[0]


def run_jobs(jobs: Sequence[Job]) -> list[Any]:
    """Each job's result, the pieces of all of them computed by one pool of forked workers
    in the order given (the longest piece first keeps the cores busy to the end)."""
    return [job.finish(parts) for job, parts in zip(jobs, _fork(jobs, None), strict=True)]


def _fork(jobs: Sequence[Job], then: Callable[[Any], Any] | None) -> list[list[Any]]:
    global _PAYLOADS
    tasks = [(k, job.fn, a) for k, job in enumerate(jobs) for a in job.args]
    n = min(workers(), len(tasks))
    after = then if then is not None else _same
    out: list[list[Any]] = [[] for _ in jobs]
    if (
        n <= 1
        or threading.active_count() > 1
        or "fork" not in multiprocessing.get_all_start_methods()
    ):
        for k, fn, arg in tasks:
            out[k].append(after(fn(jobs[k].payload, arg)))
        return out
    _PAYLOADS = [job.payload for job in jobs]
    try:
        # the workers are born with SIGINT, SIGTERM and SIGHUP blocked (no handler of ours
        # runs in them before _worker_init), then ignore Ctrl-C and die quietly on SIGTERM:
        # this process handles the signal and ends the pool (terminate() sends SIGTERM)
        old = _block_signals()
        try:
            pool = multiprocessing.get_context("fork").Pool(n, initializer=_worker_init)
        finally:
            _restore_signals(old)
        with pool:
            for (k, _, _), r in zip(tasks, pool.imap(_run, tasks, chunksize=1), strict=True):
                out[k].append(after(r))
        return out
    finally:
        _PAYLOADS = []


_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def _block_signals() -> set[signal.Signals] | None:
    try:
        return signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
    except (ValueError, OSError):
        return None


def _restore_signals(old: set[signal.Signals] | None) -> None:
    if old is not None:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _worker_init() -> None:
    """In each forked worker: Ctrl-C is the parent's to handle (the terminal sends it to the
    whole process group); SIGTERM and SIGHUP end the worker without a traceback; the worker
    also ends when its parent dies (Linux PR_SET_PDEATHSIG)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)


def _same(result: Any) -> Any:
    return result


def shared_array(shape: tuple[int, ...], dtype: type = np.float64) -> np.ndarray:
    """A zeroed array in memory shared with the workers forked after it (an anonymous
    shared mapping): each writes its own rows, this process sees them, nothing is pickled."""
    size = int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize
    buf = mmap.mmap(-1, max(size, 1))  # MAP_SHARED | MAP_ANONYMOUS
    return np.frombuffer(buf, dtype=dtype, count=int(np.prod(shape, dtype=np.int64))).reshape(shape)


def split(n: int, parts: int) -> list[tuple[int, int]]:
    """``parts`` contiguous ranges (start, stop) covering 0..n, as even as possible."""
    parts = max(1, min(parts, n)) if n else 1
    bounds = [round(i * n / parts) for i in range(parts + 1)]
    return [(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]
