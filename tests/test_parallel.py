"""Stages shared between forked workers give what one process gives, byte for byte."""

from __future__ import annotations

import hashlib
import os
import threading

import numpy as np
import pytest
from conftest import make_choreography, make_show

from showgen import parallel, validate
from showgen.files import export as export_mod
from showgen.files import write_mission_set
from showgen.fsio import staged_folder
from showgen.mission import build_missions, reconstruct_trajectories


def _pid(_payload, _arg) -> int:
    return os.getpid()


def _square(payload, arg) -> int:
    return payload * arg * arg


def test_fork_map_runs_in_workers_and_keeps_order(monkeypatch):
    monkeypatch.setenv("SHOWGEN_WORKERS", "2")
    assert parallel.fork_map(_square, 3, list(range(7))) == [3 * i * i for i in range(7)]
    seen = []
    assert parallel.fork_map(_square, 1, [1, 2, 3], then=lambda r: seen.append(r) or -r) == [
        -1,
        -4,
        -9,
    ]
    assert seen == [1, 4, 9]
    if threading.active_count() == 1:
        assert os.getpid() not in parallel.fork_map(_pid, None, [0, 1])
    monkeypatch.setenv("SHOWGEN_WORKERS", "1")
    assert parallel.fork_map(_pid, None, [0, 1]) == [os.getpid()] * 2
    assert parallel.split(10, 3) == [(0, 3), (3, 7), (7, 10)]
    assert parallel.split(2, 5) == [(0, 1), (1, 2)]


def test_jobs_share_one_pool_each_with_its_payload(monkeypatch):
    """Two stages' pieces in one pool: each piece sees its own job's payload, each job's
    results come back in its order and through its ``finish``; in workers, not here."""
    monkeypatch.setenv("SHOWGEN_WORKERS", "2")
    jobs = [
        parallel.Job(_square, 10, [1, 2], finish=sum),
        parallel.Job(_square, 1, [3, 4, 5]),
        parallel.Job(_pid, None, [0, 1, 2]),
    ]
    total, squares, pids = parallel.run_jobs(jobs)
    assert total == 10 + 40 and squares == [9, 16, 25]
    if threading.active_count() == 1:
        assert os.getpid() not in pids
    monkeypatch.setenv("SHOWGEN_WORKERS", "1")
    assert parallel.run_jobs(jobs)[:2] == [50, [9, 16, 25]]


def _digest(missions) -> str:
    h = hashlib.sha256()
    for m in missions:
        h.update(repr(m.items).encode())
        h.update(m.waypoints_t.tobytes())
        h.update(m.waypoints.tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
def test_every_stage_in_workers_equals_one_process(monkeypatch, tmp_path, dialect):
    if threading.active_count() > 1:
        pytest.skip("threads alive: fork_map runs in this process")
    show = make_show(dialect, n_side=3)
    choreo = make_choreography(show)  # 9 drones: pieces of 1 or 2 drones
    monkeypatch.setenv("SHOWGEN_WORKERS", "1")
    one = build_missions(show, choreo)
    flown_one = reconstruct_trajectories(show, one, choreo)
    check_one = validate.validate(flown_one, show.limits)
    with staged_folder(tmp_path / "one") as stage:
        write_mission_set(stage, show, one)

    monkeypatch.setenv("SHOWGEN_WORKERS", "2")
    monkeypatch.setattr(export_mod, "PARALLEL_MIN_MISSIONS", 1)
    monkeypatch.setattr(validate, "PARALLEL_MIN_VALUES", 1)
    many = build_missions(show, choreo)
    assert _digest(many) == _digest(one)
    flown = reconstruct_trajectories(show, many, choreo)
    assert np.array_equal(flown.positions, flown_one.positions)
    assert validate.validate(flown, show.limits) == check_one
    with staged_folder(tmp_path / "many") as stage:
        write_mission_set(stage, show, many)
    for f in (tmp_path / "one").iterdir():
        assert f.read_bytes() == (tmp_path / "many" / f.name).read_bytes(), f.name
