"""Publishing missions/<show>: atomic exchange, never absent, one build at a time, a file
in the way refused and left alone, a failed write leaves the old set and no staging."""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from pathlib import Path

import pytest

from showgen import fsio
from showgen.errors import ShowgenError


def _fill(stage: Path, tag: str) -> None:
    for i in range(5):
        (stage / f"f{i}.txt").write_text(tag)


def test_exchange_swaps_two_folders(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "x").write_text("a")
    (b / "x").write_text("b")
    assert fsio.exchange(a, b)  # Linux with renameat2 (this machine's file systems have it)
    assert (a / "x").read_text() == "b" and (b / "x").read_text() == "a"


def _publisher(final: str, rounds: int, tag: str, errors: multiprocessing.Queue) -> None:
    done = 0
    while done < rounds:
        try:
            with fsio.staged_folder(Path(final)) as stage:
                _fill(stage, tag)
            done += 1
        except ShowgenError as exc:
            if "another showgen" not in str(exc):
                errors.put(str(exc))
                return
            time.sleep(0.001)


def test_concurrent_publishes_never_leave_the_folder_absent(tmp_path: Path) -> None:
    final = tmp_path / "missions" / "show"
    with fsio.staged_folder(final) as stage:
        _fill(stage, "first")
    errors: multiprocessing.Queue = multiprocessing.Queue()
    ctx = multiprocessing.get_context("fork")
    procs = [
        ctx.Process(target=_publisher, args=(str(final), 60, f"p{k}", errors)) for k in range(3)
    ]
    absent = 0
    partial = 0
    looks = 0
    for p in procs:
        p.start()
    while any(p.is_alive() for p in procs):
        looks += 1
        if not final.is_dir():
            absent += 1
            continue
        try:
            names = sorted(os.listdir(final))
        except FileNotFoundError:
            absent += 1
            continue
        if names and names != [f"f{i}.txt" for i in range(5)]:
            partial += 1
    for p in procs:
        p.join(60)
    assert errors.empty(), errors.get()
    assert looks > 100
    # the path names a folder at every instant; a listing that began in the old set just
    # before the exchange may see that set being removed (a reader holding the old folder),
    # which is rare and never the path missing
    assert absent == 0, (absent, partial, looks)
    assert partial < looks / 100, (absent, partial, looks)
    left = sorted(p.name for p in final.parent.iterdir())
    assert left == ["show"], left  # no staging folder, no old set, no lock file
    assert {(final / f"f{i}.txt").read_text() for i in range(5)} <= {"p0", "p1", "p2"}


def test_a_second_build_of_the_same_show_is_refused_clearly(tmp_path: Path) -> None:
    final = tmp_path / "show"
    entered = threading.Event()
    release = threading.Event()

    def hold() -> None:
        with fsio.staged_folder(final) as stage:
            _fill(stage, "holder")
            entered.set()
            release.wait(10)

    t = threading.Thread(target=hold)
    t.start()
    assert entered.wait(10)
    try:
        with pytest.raises(ShowgenError, match=r"another showgen \(pid \d+\) is building"):
            with fsio.staged_folder(final):
                pass
    finally:
        release.set()
        t.join()
    assert (final / "f0.txt").read_text() == "holder"


def test_a_file_where_the_folder_goes_is_refused_not_moved(tmp_path: Path) -> None:
    final = tmp_path / "show"
    final.write_text("not mine to move")
    with pytest.raises(ShowgenError, match="not a folder"):
        with fsio.staged_folder(final) as stage:
            _fill(stage, "x")
    assert final.read_text() == "not mine to move"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["show"]
    link = tmp_path / "link"
    (tmp_path / "real").mkdir()
    link.symlink_to(tmp_path / "real")
    with pytest.raises(ShowgenError, match="symbolic link"):
        with fsio.staged_folder(link):
            pass
    assert link.is_symlink()


def test_a_full_disk_is_one_line_and_the_old_set_stays(tmp_path: Path) -> None:
    final = tmp_path / "show"
    with fsio.staged_folder(final) as stage:
        _fill(stage, "old")
    with pytest.raises(ShowgenError) as info:
        with fsio.staged_folder(final) as stage:
            raise OSError(28, "No space left on device", str(stage / "drone_0001.plan"))
    msg = str(info.value)
    assert "\n" not in msg and "No space left on device" in msg and "free some space" in msg
    assert "is as it was" in msg
    assert (final / "f0.txt").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["show"]


def test_the_fallback_without_exchange_says_what_it_did(tmp_path: Path, monkeypatch) -> None:
    final = tmp_path / "show"
    with fsio.staged_folder(final) as stage:
        _fill(stage, "old")
    monkeypatch.setattr(fsio, "exchange", lambda a, b: False)
    with fsio.staged_folder(final) as stage:
        _fill(stage, "new")
    assert "did not exist" in fsio.LAST_PUBLISH["method"]
    assert (final / "f0.txt").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["show"]


def test_output_checks_name_the_path_and_cause(tmp_path: Path) -> None:
    with pytest.raises(ShowgenError, match="is a folder"):
        fsio.check_output_file(tmp_path, "--json file")
    with pytest.raises(ShowgenError, match="/proc"):
        fsio.check_output_folder(Path("/proc/self/task/none"))
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ShowgenError, match="not a folder"):
        fsio.check_output_folder(blocker / "sub" / "deeper")
    assert fsio.check_output_folder(tmp_path / "new" / "deep") == tmp_path / "new" / "deep"
    assert not (tmp_path / "new").exists()  # checked, nothing made
