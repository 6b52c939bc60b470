"""``python -m sitl`` as a child process (``SitlProcess``): the fake fleet on 127.0.0.1, ended
with the rehearsal.

The child runs in its own process group and is ended by its pid (SIGTERM, then SIGKILL)
in ``close()``, which the rehearsal calls in a ``finally``: Ctrl-C or an error never leaves
vehicles running. Its output goes to a log file (a pipe nobody reads could fill and stall it).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from ..errors import ShowgenError


@dataclass(frozen=True)
class SitlOptions:
    """What ``python -m sitl`` is started with (see ``python -m sitl --help``)."""

    speed: float  # the clock's speed from the jump on (the show)
    loss: float = 0.0
    seed: int = 0
    wind_ms2: float = 0.0
    lead_s: float = 600.0  # the clock starts this long before the show's start_utc
    upload_speed: float = 1.0  # the clock's speed until the jump (real time: the upload)
    jump_to_s: float | None = None  # SIGUSR1 jumps the clock forward to this show time
    streams: str = "heartbeat"  # the ground asks for what it reads (SET_MESSAGE_INTERVAL)
    telemetry_hz: float = 2.0  # GLOBAL_POSITION_INT rate with streams "default"
    kill: tuple[int, ...] = ()  # drone ids that stop answering at kill_at_s
    kill_at_s: float = 0.0
    base_port: int = 14550


_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def _hold_signals() -> set[signal.Signals] | None:
    try:
        return signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
    except (ValueError, OSError):  # not the main thread
        return None


def _release_signals() -> None:
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)


class SitlProcess:
    """The ``python -m sitl`` child that runs the fake fleet: ``with SitlProcess(manifest,
    workdir, options) as sitl:`` -> ``sitl.fleet_yaml``, the fleet.yaml it wrote."""

    def __init__(self, manifest: Path, workdir: Path, options: SitlOptions) -> None:
        self.manifest = manifest
        self.workdir = workdir
        self.options = options
        self.fleet_yaml = workdir / "fleet.yaml"
        self.log_path = workdir / "sitl.log"
        self.jump_file = workdir / "jump_to_s"
        self.proc: subprocess.Popen[bytes] | None = None
        self.started_s: float | None = None

    def argv(self) -> list[str]:
        """The ``python -m sitl`` command line for these options."""
        o = self.options
        argv = [
            sys.executable,
            "-m",
            "sitl",
            "--manifest",
            str(self.manifest),
            "--fleet-out",
            str(self.fleet_yaml),
            "--base-port",
            str(o.base_port),
            "--speed",
            repr(float(o.upload_speed if o.jump_to_s is not None else o.speed)),
            "--streams",
            o.streams,
            "--loss",
            repr(float(o.loss)),
            "--seed",
            str(int(o.seed)),
            "--wind",
            repr(float(o.wind_ms2)),
            "--telemetry-hz",
            repr(float(o.telemetry_hz)),
            "--lead-s",
            repr(float(o.lead_s)),
        ]
        if o.jump_to_s is not None:
            argv += ["--jump-on-sigusr1", repr(float(o.jump_to_s)), "--jump-speed", repr(o.speed)]
            argv += ["--jump-file", str(self.jump_file)]
        if o.kill:
            argv += ["--kill", ",".join(str(d) for d in o.kill), "--kill-at-s", repr(o.kill_at_s)]
        return argv

    def start(self, timeout_s: float = 120.0) -> SitlProcess:
        """Start the fleet; return once every vehicle is bound and fleet.yaml is written."""
        if self.proc is not None:
            raise ShowgenError("this fake fleet is already running; one start per SitlProcess")
        self.workdir.mkdir(parents=True, exist_ok=True)
        with contextlib.suppress(FileNotFoundError):
            self.fleet_yaml.unlink()
        log = open(self.log_path, "wb")  # noqa: SIM115 (the child holds it)
        # a signal between the fork and self.proc would leave a child nobody ends: the
        # signals wait until the pid is kept (the child starts with them unblocked)
        held = _hold_signals()
        try:
            self.proc = subprocess.Popen(
                self.argv(),
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,  # its own process group: our Ctrl-C is ours to pass on
                preexec_fn=_release_signals if held is not None else None,
            )
        finally:
            log.close()
            if held is not None:
                signal.pthread_sigmask(signal.SIG_SETMASK, held)
        self.started_s = time.monotonic()
        deadline = self.started_s + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise ShowgenError(
                    f"the fake fleet exited with code {self.proc.returncode} before it was up: "
                    f"{self.log_tail()}"
                )
            if self.fleet_yaml.exists() and "vehicles on" in self.log_text():
                return self
            time.sleep(0.05)
        self.close()
        raise ShowgenError(f"the fake fleet was not up within {timeout_s:g} s: {self.log_tail()}")

    def jump(self, to_s: float | None = None) -> None:
        """Ask the fleet to jump its clock forward to show time ``to_s`` (None: the
        ``options.jump_to_s`` it was started with)."""
        if self.proc is None or self.proc.poll() is not None:
            raise ShowgenError(f"the fake fleet is not running: {self.log_tail()}")
        if to_s is not None:
            self.jump_file.write_text(f"{float(to_s)!r}\n")
        os.kill(self.proc.pid, signal.SIGUSR1)

    def cpu_s(self) -> float | None:
        """CPU seconds the fleet process has used (Linux /proc; None elsewhere)."""
        if self.proc is None:
            return None
        try:
            with open(f"/proc/{self.proc.pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            return None
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def log_text(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except FileNotFoundError:
            return ""

    def log_tail(self, lines: int = 5) -> str:
        text = self.log_text().strip().splitlines()
        return " | ".join(text[-lines:]) if text else "(no output)"

    def close(self, grace_s: float = 5.0) -> None:
        """End the fleet by its pid: SIGTERM, wait, then SIGKILL. Safe to call twice."""
        proc = self.proc
        if proc is None:
            return
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(grace_s)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    proc.kill()
                proc.wait(grace_s)
        self.proc = None

    def __enter__(self) -> SitlProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
