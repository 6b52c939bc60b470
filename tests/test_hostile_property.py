"""Property: whatever show.yaml holds, ``showgen validate`` ends within a time cap and a
memory cap (RLIMIT_AS), never with a traceback, and an invalid input is exit 2 with one line.

The variants start from tests/shows/small.yaml and replace a few values with extreme or
malformed ones (huge and tiny numbers, NaN, booleans, wrong types, long or control-character
text, deep lists), or repeat a key. Each example is a fresh process (~2 s), so the count is
kept small (30, ~35 s; SHOWGEN_HOSTILE_EXAMPLES=300 SHOWGEN_HOSTILE_RANDOM=1 for a
longer random sweep); marked ``slow`` (deselect with ``-m 'not slow'``)."""

from __future__ import annotations

import copy
import os
import resource
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

REPO = Path(__file__).resolve().parents[1]
SMALL = REPO / "tests" / "shows" / "small.yaml"
MEMORY_CAP = 3 * 1024**3  # address space; the small show validates in ~190 MB resident
TIME_CAP_S = 45.0

BASE: dict[str, Any] = yaml.safe_load(
    SMALL.read_text().replace("../../shows/images/", f"{REPO}/shows/images/")
)

LEAVES = [
    ("version",),
    ("name",),
    ("site", "origin", "lat_deg"),
    ("site", "heading_deg"),
    ("fleet", "count"),
    ("fleet", "base_port"),
    ("launch", "rows"),
    ("launch", "cols"),
    ("launch", "spacing_m"),
    ("launch", "takeoff_layers"),
    ("limits", "min_separation_m"),
    ("limits", "max_speed_h_ms"),
    ("limits", "max_speed_v_ms"),
    ("limits", "max_accel_ms2"),
    ("limits", "max_altitude_m"),
    ("limits", "geofence", "box_m"),
    ("formation", "spacing_m"),
    ("displays", 0, "size_m"),
    ("displays", 0, "hold_s"),
    ("displays", 0, "image"),
    ("displays", 1, "viewing_angle_deg"),
    ("displays", 2, "base_altitude_m"),
    ("displays", 1, "points"),
    ("choreography", "sample_s"),
    ("choreography", "planner"),
    ("timing", "start_utc"),
    ("mission", "capacity_items"),
    ("mission", "wp_accel_ms2"),
    ("wind", "runs"),
    ("wind", "gust_s"),
    ("report", "flight_time_s"),
    ("report", "animation_fps"),
    ("rehearsal", "max_deviation_m"),
]

EXTREME = st.one_of(
    st.sampled_from(
        [
            0,
            -1,
            1,
            10**400,
            -(10**30),
            2**63,
            1e-300,
            1e-5,
            1e308,
            float("inf"),
            float("-inf"),
            float("nan"),
            True,
            False,
            None,
            "",
            "x" * 5000,
            "a\x00b",
            "auto",
            "2020-01-01T00:00:00Z",
            "2026-12-31T20:00:00+05:00",
            [],
            [1, 2, 3],
            {"a": 1},
            [[[[[[[[1]]]]]]]],
        ]
    ),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**20), max_value=10**20),
    st.text(max_size=20),
)


def _set(doc: dict[str, Any], path: tuple, value: Any) -> None:
    node: Any = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


def _run(text: str, tmp: Path) -> subprocess.CompletedProcess[bytes]:
    show = tmp / "show.yaml"
    show.write_text(text)

    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))

    env = dict(os.environ, SHOWGEN_WORKERS="1", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    env["PYTHONPATH"] = str(REPO)
    return subprocess.run(
        [sys.executable, "-m", "showgen.cli", "validate", str(show), "--quiet"],
        capture_output=True,
        timeout=TIME_CAP_S,
        preexec_fn=cap,
        env=env,
        cwd=tmp,
    )


def _check(proc: subprocess.CompletedProcess[bytes]) -> None:
    err = proc.stderr.decode(errors="replace")
    out = proc.stdout.decode(errors="replace")
    assert "Traceback" not in err, err
    assert proc.returncode in (0, 2), (proc.returncode, err)
    assert "out of memory" not in err, err  # the estimate refused it, not the cap
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if proc.returncode == 2 and "UNSAFE" not in out:
        assert len(lines) == 1 and lines[0].startswith("showgen validate: error: "), err


@pytest.mark.slow
@settings(
    max_examples=int(os.environ.get("SHOWGEN_HOSTILE_EXAMPLES", "30")),
    deadline=None,
    derandomize=os.environ.get("SHOWGEN_HOSTILE_RANDOM") is None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    changes=st.lists(st.tuples(st.sampled_from(LEAVES), EXTREME), min_size=1, max_size=3),
    duplicate=st.booleans(),
)
def test_validate_never_tracebacks_and_stays_bounded(tmp_path: Path, changes, duplicate) -> None:
    doc = copy.deepcopy(BASE)
    for path, value in changes:
        _set(doc, path, value)
    text = yaml.safe_dump(doc, sort_keys=False, allow_unicode=False, width=10**6)
    if duplicate:
        text = text.replace("\nlimits:\n", "\nlimits:\n  max_speed_h_ms: 3\n", 1)
    proc = _run(text, tmp_path)
    _check(proc)
    if duplicate:
        assert proc.returncode == 2


@pytest.mark.slow
def test_the_unchanged_small_show_passes_under_the_caps(tmp_path: Path) -> None:
    proc = _run(yaml.safe_dump(BASE, sort_keys=False), tmp_path)
    _check(proc)
    assert proc.returncode == 0 or "UNSAFE" in proc.stdout.decode()
