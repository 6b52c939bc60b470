"""The ArduCopter model's cost: the default show's missions flown by ``autopilot.auto``.

    python benchmarks/autopilot_flight.py [show.yaml]

Builds the show's missions once, then times (wall and this process's CPU) the stored
commands, the nominal flight of the whole fleet (two passes: every leg's S-curve in one
vectorised call, then each time line), sampling it on the show's keyframes, one corner of
the spread reusing the nominal legs, and the parameter-spread check (all corners, the
machine's workers). Prints the cost per drone-second of show and the ratios; no timed
assertions anywhere. The last line is one JSON object.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from showgen import choreograph, flight, formation, moves  # noqa: E402
from showgen.config import load_show  # noqa: E402
from showgen.mission import builder, flown  # noqa: E402


def main() -> None:
    path = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "show.yaml"
    show = load_show(path)
    displays = formation.build_displays(show)
    choreo = choreograph.choreograph(show, displays)
    missions = builder.build_missions(show, choreo)
    n = len(missions)
    duration = float(choreo.trajectories.t[-1])
    drone_s = n * duration
    load0 = os.getloadavg()[0]
    fig: dict[str, tuple[float, float]] = {}

    def timed(name, fn, *args, **kw):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn(*args, **kw)
        fig[name] = (time.perf_counter() - w0, time.process_time() - c0)
        wall, cpu = fig[name]
        print(
            f"{name:>34}: {wall:7.2f} s wall, {cpu:7.2f} s CPU, "
            f"{1e6 * cpu / drone_s:8.2f} us CPU per drone-second"
        )
        return out

    corners = moves.corners(show)
    commands = timed("stored commands", flight.commands_of, [m.items for m in missions])
    nominal = timed(
        "fly nominal (both passes)", flown.fly_fleet, show, choreo, commands, corners[0]
    )
    timed(
        "sample on the keyframes",
        flight.positions,
        show.site,
        choreo.launch_positions,
        nominal,
        choreo.trajectories.t,
    )
    timed(
        "fly one corner (legs reused)",
        flown.fly_fleet,
        show,
        choreo,
        commands,
        corners[3],
        like=nominal,
    )
    timed("spread check (9 autopilots)", flown.spread_check, show, choreo, missions, nominal)
    out = {
        "show": show.name,
        "drones": n,
        "duration_s": duration,
        "drone_seconds": drone_s,
        "load_avg": [load0, os.getloadavg()[0]],
        "stages": {k: {"wall_s": round(w, 3), "cpu_s": round(c, 3)} for k, (w, c) in fig.items()},
        "fly_cpu_us_per_drone_second": round(
            1e6 * fig["fly nominal (both passes)"][1] / drone_s, 3
        ),
        "corner_over_nominal": round(
            fig["fly one corner (legs reused)"][1] / fig["fly nominal (both passes)"][1], 3
        ),
    }
    print(
        f"{n} drones x {duration:.0f} s: the model flies {drone_s / max(fig['fly nominal (both passes)'][1], 1e-9):,.0f} "
        f"drone-seconds per CPU second; a corner costs {out['corner_over_nominal']:.2f} x the "
        f"nominal flight; load average {load0:.1f} -> {os.getloadavg()[0]:.1f}"
    )
    print(json.dumps(out))


if __name__ == "__main__":
    main()
