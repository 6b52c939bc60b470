"""The CLI's console: the one place the stages' lines are printed (a terminal gets one line
a stage, anything else two), what a command says on stderr and its result on stdout."""

from __future__ import annotations

import io

import pytest

from showgen.cli.console import Console
from showgen.pipeline import timed_stage


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def _two_stages(console: Console) -> None:
    timings: dict[str, float] = {}
    with timed_stage("formations", console, timings):
        pass
    with timed_stage("choreography", console, timings):
        pass
    assert set(timings) == {"formations", "choreography"}


def test_stage_lines_off_a_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    err = io.StringIO()
    monkeypatch.setattr("sys.stderr", err)
    _two_stages(Console(total=8))
    lines = err.getvalue().splitlines()
    assert lines[0] == "[1/8] formations ..."
    assert lines[1].startswith("[1/8] formations done in ") and lines[1].endswith(" s")
    assert lines[2] == "[2/8] choreography ..."
    assert len(lines) == 4


def test_stage_lines_on_a_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    err = _Tty()
    monkeypatch.setattr("sys.stderr", err)
    _two_stages(Console(total=5))
    lines = err.getvalue().splitlines()
    assert len(lines) == 2
    assert lines[0].startswith("[1/5] formations ... ") and lines[0].endswith(" s")


def test_quiet_drops_the_stages_only(capsys: pytest.CaptureFixture[str]) -> None:
    console = Console(total=8, quiet=True)
    _two_stages(console)
    console.say("showgen build: a note")
    console.result("small-show: 20 drones")
    out, err = capsys.readouterr()
    assert err == "showgen build: a note\n"
    assert out == "small-show: 20 drones\n"


def test_a_stage_that_raises_is_neither_done_nor_timed(
    capsys: pytest.CaptureFixture[str],
) -> None:
    timings: dict[str, float] = {}
    with pytest.raises(RuntimeError), timed_stage("export", Console(total=2), timings):
        raise RuntimeError("disk full")
    assert timings == {}
    assert capsys.readouterr().err == "[1/2] export ...\n"
