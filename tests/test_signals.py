"""SIGINT, SIGTERM and SIGHUP in build, upload, rehearse and the forked workers: exit
128 + signal, one line saying what was kept, no traceback, no staging folder, lock file,
temp folder or fake fleet left behind."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SMALL = REPO / "tests" / "shows" / "small.yaml"


def _show(folder: Path) -> Path:
    text = SMALL.read_text().replace("../../shows/images/", f"{REPO}/shows/images/")
    text = text.replace("output: ../../missions", f"output: {folder / 'missions'}")
    path = folder / "small.yaml"
    path.write_text(text)
    return path


def _env(tmp: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["TMPDIR"] = str(tmp)  # the temp folders a command makes land where the test looks
    env["PYTHONPATH"] = str(REPO)
    return env


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except FileNotFoundError:
        return False


def _children(pid: int) -> list[int]:
    try:
        return [int(k) for k in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except FileNotFoundError:
        return []


def _wait_for(cond, timeout: float = 60.0, step: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(step)
    return False


def _finish(proc: subprocess.Popen, timeout: float = 60.0) -> tuple[int, list[str]]:
    try:
        _, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    lines = [ln for ln in err.decode(errors="replace").splitlines() if ln.strip()]
    return proc.returncode, lines


def _no_traceback(lines: list[str]) -> None:
    text = "\n".join(lines)
    assert "Traceback" not in text and "ForkPoolWorker" not in text, text


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("signals")
    show = _show(folder)
    rc = subprocess.run(
        [sys.executable, "-m", "showgen.cli", "build", str(show), "--quiet", "--force"],
        env=_env(folder),
        capture_output=True,
    ).returncode
    assert rc == 0
    return show


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_build_stopped_in_export_leaves_the_old_set_and_no_staging(built, sig) -> None:
    folder = built.parent
    missions = folder / "missions"
    before = sorted(p.name for p in (missions / "small-show").iterdir())
    proc = subprocess.Popen(
        [sys.executable, "-m", "showgen.cli", "build", str(built), "--quiet", "--force"],
        env=_env(folder),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    staging = lambda: [p for p in missions.iterdir() if ".building." in p.name]  # noqa: E731
    assert _wait_for(lambda: bool(staging()) or proc.poll() is not None)
    assert proc.poll() is None, "the build ended before its staging folder was seen"
    time.sleep(0.2)  # inside the export or the report
    proc.send_signal(sig)
    rc, lines = _finish(proc)
    assert rc == 128 + sig, lines
    _no_traceback(lines)
    assert len(lines) == 1 and f"stopped by {sig.name}" in lines[0], lines
    assert "is as it was" in lines[0]
    assert sorted(p.name for p in missions.iterdir()) == ["small-show"]  # no stage, no lock
    assert sorted(p.name for p in (missions / "small-show").iterdir()) == before


def test_forked_workers_print_no_traceback_on_ctrl_c(tmp_path: Path) -> None:
    """Ctrl-C goes to the whole process group: the workers ignore it, the parent ends them."""
    script = tmp_path / "work.py"
    script.write_text(
        textwrap.dedent(
            """
            import sys, time
            from showgen import parallel
            from showgen.cli import common as cli

            def slow(payload, a):
                time.sleep(30)
                return a

            def main(argv=None):
                print("ready", flush=True)
                parallel.fork_map(slow, None, [1, 2, 3, 4])
                return 0

            cli.install_signal_handlers()
            try:
                main()
            except KeyboardInterrupt as exc:
                print(cli.interrupted_line("validate", exc.signum), file=sys.stderr)
                sys.exit(128 + exc.signum)
            """
        )
    )
    env = _env(tmp_path)
    env["SHOWGEN_WORKERS"] = "2"
    proc = subprocess.Popen(
        [sys.executable, str(script)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,  # its own group, as a terminal gives a command
    )
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == b"ready"
    assert _wait_for(lambda: len(_children(proc.pid)) >= 2, 20)
    workers = _children(proc.pid)
    time.sleep(0.3)
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
    rc, lines = _finish(proc, 30)
    assert rc == 130, lines
    _no_traceback(lines)
    assert len(lines) == 1 and "stopped by SIGINT" in lines[0], lines
    assert _wait_for(lambda: not any(_alive(w) for w in workers), 10)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_rehearse_stopped_ends_the_fleet_and_removes_its_temp_folder(
    built, tmp_path: Path, sig
) -> None:
    missions = built.parent / "missions" / "small-show"
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    proc = subprocess.Popen(
        [sys.executable, "-m", "showgen.cli", "rehearse", str(missions), "--speed", "1",
         "--out", str(tmp_path)],
        env=_env(tmp),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )  # fmt: skip
    fleet: list[int] = []

    def fleet_up() -> bool:
        for k in _children(proc.pid):
            try:
                if b"sitl" in Path(f"/proc/{k}/cmdline").read_bytes():
                    fleet.append(k)
                    return True
            except FileNotFoundError:
                pass
        return proc.poll() is not None

    if not (_wait_for(fleet_up, 60) and fleet):
        rc, lines = _finish(proc)
        pytest.fail(f"the rehearsal never started its fleet (exit {rc}): {lines[-3:]}")
    assert any(p.name.startswith("showgen-rehearse-") for p in tmp.iterdir())
    time.sleep(1.0)  # into the upload
    proc.send_signal(sig)
    rc, lines = _finish(proc)
    assert rc == 128 + sig, lines
    _no_traceback(lines)
    said = [ln for ln in lines if f"stopped by {sig.name}" in ln]
    assert len(said) == 1, lines
    assert _wait_for(lambda: not _alive(fleet[0]), 10), "the fake fleet was left running"
    assert list(tmp.iterdir()) == [], "a temp folder was left behind"
    assert not (tmp_path / "rehearsal.json").exists()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_upload_stopped_is_one_line_and_exit_128_plus_signal(built, tmp_path: Path, sig) -> None:
    missions = built.parent / "missions" / "small-show"
    fleet_yaml = tmp_path / "fleet.yaml"
    port = 24000 + os.getpid() % 4000
    sitl = subprocess.Popen(
        [sys.executable, "-m", "sitl", "--manifest", str(missions / "manifest.json"),
         "--fleet-out", str(fleet_yaml), "--base-port", str(port), "--loss", "0.6"],
        env=_env(tmp_path),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )  # fmt: skip
    try:
        assert _wait_for(lambda: fleet_yaml.exists() or sitl.poll() is not None, 60)
        assert sitl.poll() is None
        proc = subprocess.Popen(
            [sys.executable, "-m", "showgen.cli", "upload", str(missions),
             "--fleet", str(fleet_yaml), "--heartbeat-timeout", "20"],
            env=_env(tmp_path),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )  # fmt: skip
        time.sleep(2.5)  # into the transfers (60 % loss keeps them going)
        proc.send_signal(sig)
        rc, lines = _finish(proc)
        if rc in (0, 1):
            pytest.skip("the upload finished before the signal")
        assert rc == 128 + sig, lines
        _no_traceback(lines)
        stopped = [ln for ln in lines if "interrupted" in ln or "stopped by" in ln]
        assert len(stopped) == 1, lines
        assert "nothing half-written" not in "\n".join(lines)
    finally:
        sitl.terminate()
        sitl.wait(10)
