"""What the autopilot flies, rebuilt from a mission's items alone (``kinematics`` model).

Speeds (DO_CHANGE_SPEED per axis, with the acceleration ramps), holds (ArduPilot: whole
seconds; PX4: decimal), NAV_DELAY absolute UTC times (a time already past waits until the
next day, as ArduPilot does), takeoff, waypoints, land / RTL. Sampled on the choreography's
time vector so the validator checks the simplified, timed path that will really fly.
"""

from __future__ import annotations

import datetime as dt
import math

import numpy as np

from ..config import Show
from ..errors import ShowgenError
from ..model import Choreography, DroneMission, MissionItem, Trajectories
from . import geodesy
from .fleetfly import ItemColumns, fly_missions
from .items import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_DELAY,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    NAV_COMMANDS,
    SPEED_TYPE_CLIMB,
    SPEED_TYPE_DESCENT,
)
from .kinematics import (
    CORNER_S,
    Piece,
    axis_parts,
    braking_ends,
    junction_caps,
    leg_profile,
    pieces_of_leg,
    sample_pieces,
    track_limit,
)
from .manifest import GeoPoint

DAY_S = 86400.0
#: Positions sampled per chunk of drones (bounds the sampler's temporary memory).
SAMPLE_VALUES = 2_000_000
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})


class FlownPath:
    """A drone's flight as constant-acceleration pieces, plus the show times at which its
    absolute (UTC) NAV_DELAYs end and its legs end."""

    def __init__(self, start: np.ndarray) -> None:
        self.pieces: list[Piece] = []
        self.start = np.asarray(start, dtype=np.float64)
        self.delay_ends_s: list[float] = []
        self.waypoint_times_s: list[float] = []

    def positions(self, t: np.ndarray) -> np.ndarray:
        return sample_pieces(self.pieces, [(-math.inf, self.start)], t)


def _delay_end(show: Show, item: MissionItem, now: float) -> float:
    """Show time at which a NAV_DELAY ends, the vehicle reaching it at show time ``now``."""
    if item.param1 >= 0:
        return now + float(item.param1)
    h, m, s = (int(round(v)) for v in (item.param2, item.param3, item.param4))
    start = show.timing.start_utc
    midnight = start.replace(hour=0, minute=0, second=0, microsecond=0)
    base = (midnight + dt.timedelta(hours=h, minutes=m, seconds=s) - start).total_seconds()
    # The next occurrence of that time of day at or after `now` (a missed time waits a day).
    n = math.ceil((now - base) / DAY_S - 1e-12) if math.isfinite(now) else 0
    return base + n * DAY_S


def fly_mission(
    show: Show,
    items: tuple[MissionItem, ...],
    home: GeoPoint | None = None,
    known_enu: dict[int, np.ndarray] | None = None,
) -> FlownPath:
    """Fly ``items`` with the autopilot model. ``home`` is needed for PX4 (no home item);
    on ArduPilot seq 0 is home. The mission starts before liftoff (ArduPilot waits on its
    first NAV_DELAY) or, on PX4, at show time 0. ``known_enu`` (seq -> show-frame point of a
    global item, from the builder) spares the WGS84 conversion; without it, it is computed."""
    dialect = show.mission.dialect
    items = tuple(items)
    if dialect == "ardupilot":
        if (
            not items
            or items[0].frame != MAV_FRAME_GLOBAL
            or items[0].command != MAV_CMD_NAV_WAYPOINT
        ):
            raise ShowgenError("an ArduPilot mission must start with its home item at seq 0")
        home = GeoPoint(items[0].x / 1e7, items[0].y / 1e7, float(items[0].z))
        body = items[1:]
        clock = -math.inf  # armed and waiting for the first NAV_DELAY
    else:
        if home is None:
            raise ShowgenError("a PX4 mission has no home item: give the launch point as home")
        body = items
        clock = 0.0  # the ground station starts PX4 missions at liftoff
    site = show.site
    glob = [it for it in body if it.frame in GLOBAL_FRAMES]
    enu: dict[int, np.ndarray] = {}
    if known_enu is not None and all(it.seq in known_enu for it in glob):
        enu = {id(it): known_enu[it.seq] for it in glob}
    elif glob:
        q = geodesy.geodetic_to_enu(
            site,
            geodesy.from_e7(np.array([it.x for it in glob])),
            geodesy.from_e7(np.array([it.y for it in glob])),
            home.alt_amsl_m + np.array([it.z for it in glob], dtype=np.float64),
        )
        enu = {id(it): q[k] for k, it in enumerate(glob)}
    home_enu = geodesy.geodetic_to_enu(
        site, np.array([home.lat_deg]), np.array([home.lon_deg]), np.array([home.alt_amsl_m])
    )[0]
    path = FlownPath(home_enu)
    pos = home_enu.copy()
    lim = show.limits
    acc_xy, acc_z = show.mission.wp_accel_ms2, show.mission.wp_accel_z_ms2
    xy = geodesy.f32(lim.max_speed_h_ms)
    up = down = geodesy.f32(lim.max_speed_v_ms)
    # (target, track speed, accel, (xy, up, down) speeds in force on the leg)
    run: list[tuple[np.ndarray, float, float, tuple[float, float, float]]] = []

    def leg_of(
        target: np.ndarray,
    ) -> tuple[np.ndarray, float, float, tuple[float, float, float]] | None:
        seg = target - (run[-1][0] if run else pos)
        n = math.hypot(*seg)
        if n <= 1e-6:
            return None
        h, z = axis_parts(seg / n)
        return (
            target,
            track_limit(h, z, xy, up, down),
            track_limit(h, z, acc_xy, acc_z, acc_z),
            (xy, up, down),
        )

    def flush() -> None:
        nonlocal pos, clock, run
        if not run:
            return
        if not math.isfinite(clock):
            raise ShowgenError("the mission moves before its first NAV_DELAY; liftoff is unknown")
        starts = [pos] + [r[0] for r in run[:-1]]
        lengths = [math.hypot(*(r[0] - s)) for r, s in zip(run, starts, strict=True)]
        dirs = [(r[0] - s0) / n for r, s0, n in zip(run, starts, lengths, strict=True)]
        max_speeds = (lim.max_speed_h_ms, lim.max_speed_v_ms, lim.max_speed_v_ms)
        caps = junction_caps(dirs, [max_speeds] * len(dirs), CORNER_S * acc_xy)
        b_end = braking_ends(lengths, [r[2] for r in run], caps)
        for j in range(len(run) - 1):
            # a corner is never taken faster than the next leg's limit under the speeds
            # commanded for the leg ending there (a slower next leg is not entered fast)
            h, z = axis_parts(dirs[j + 1])
            cap = track_limit(h, z, *run[j][3])
            b_end[j] = min(b_end[j], cap * cap)
        u = 0.0
        for (target, v, a, _), s0, length, be in zip(run, starts, lengths, b_end, strict=True):
            prof, _, u = leg_profile(u, v, length, a, be)
            d = (target - s0) / length
            pieces, clock = pieces_of_leg(clock, s0, d, prof)
            path.pieces.extend(pieces)
            path.waypoint_times_s.append(clock)
        pos = run[-1][0]
        run = []

    for it in body:
        cmd = it.command
        if cmd == MAV_CMD_DO_CHANGE_SPEED:
            if it.param2 > 0:
                kind = int(it.param1)
                if kind == SPEED_TYPE_CLIMB:
                    if dialect != "px4":
                        up = float(it.param2)
                elif kind == SPEED_TYPE_DESCENT:
                    if dialect != "px4":
                        down = float(it.param2)
                else:
                    xy = float(it.param2)
            continue
        if cmd not in NAV_COMMANDS:
            continue  # lights and other DO items do not move the vehicle
        if cmd == MAV_CMD_NAV_WAYPOINT:
            target = enu[id(it)]
            leg = leg_of(target)
            if leg is not None:
                run.append(leg)
            hold = float(it.param1)
            if hold > 0:
                flush()
                clock += math.floor(hold) if dialect == "ardupilot" else hold
            continue
        flush()
        if cmd == MAV_CMD_NAV_DELAY:
            clock = (
                max(_delay_end(show, it, clock), clock)
                if math.isfinite(clock)
                else (_delay_end(show, it, -DAY_S / 2))
            )
            if it.param1 < 0:  # absolute (UTC) delays: where the show re-synchronises
                path.delay_ends_s.append(clock)
        elif cmd == MAV_CMD_NAV_TAKEOFF:
            target = np.array([pos[0], pos[1], home_enu[2] + float(it.z)])
            leg = leg_of(target)
            if leg is not None:
                run.append(leg)
            flush()
        elif cmd in (MAV_CMD_NAV_LAND, MAV_CMD_NAV_RETURN_TO_LAUNCH):
            if cmd == MAV_CMD_NAV_LAND and it.frame in GLOBAL_FRAMES and (it.x or it.y):
                spot = enu[id(it)]
                ground = spot[2]
            else:
                spot, ground = home_enu, home_enu[2]
            above = np.array([spot[0], spot[1], pos[2]])
            leg = leg_of(above)
            if leg is not None:
                run.append(leg)
                flush()
            leg = leg_of(np.array([spot[0], spot[1], ground]))
            if leg is not None:
                run.append(leg)
            flush()
            break  # landed: the mission ends
    flush()
    return path


#: From this many drones the fleet is flown by forked workers, a share of the drones each.
PARALLEL_MIN_DRONES = 2000


def _fly_part(payload: tuple, rng: tuple[int, int]) -> np.ndarray:
    """Positions (b - a, K, 3) of drones a..b-1 flown from their items."""
    show, missions, homes, t = payload
    a, b = rng
    flight = fly_missions(
        show,
        ItemColumns.from_items([m.items for m in missions[a:b]]),
        None if homes is None else homes[a:b],
    )
    out = np.empty((b - a, len(t), 3))
    step = max(1, SAMPLE_VALUES // max(len(t), 1))
    for i0 in range(0, b - a, step):
        lanes = np.arange(i0, min(i0 + step, b - a))
        out[lanes] = flight.positions(t, lanes)
    return out


def reconstruct_trajectories(
    show: Show, missions: tuple[DroneMission, ...], choreo: Choreography
) -> Trajectories:
    """Every drone's flight from its items alone, sampled on ``choreo.trajectories.t``.

    The whole fleet is flown at once (``fleetfly.fly_missions``): the same positions as
    ``fly_mission`` drone by drone, bit for bit.

    PX4 missions hold no home: the launch slot of ``choreo`` is home (PX4 sets it at arming).
    Colours are the choreography's (lights do not move drones).
    """
    traj = choreo.trajectories
    n = len(missions)
    if n != traj.positions.shape[0]:
        raise ShowgenError(
            f"{n} missions for {traj.positions.shape[0]} drones; rebuild the mission set"
        )
    homes = None
    if show.mission.dialect == "px4":
        # the GeoPoint fly_mission would be given: int32 degrees, float32 altitude
        lat, lon, alt = geodesy.enu_to_geodetic(show.site, choreo.launch_positions)
        homes = np.column_stack(
            [
                geodesy.to_e7(lat) / 1e7,
                geodesy.to_e7(lon) / 1e7,
                alt.astype(np.float32).astype(np.float64),
            ]
        )
    from ..parallel import fork_map, split, workers

    parts = workers() if n >= PARALLEL_MIN_DRONES else 1
    out = np.empty((n, len(traj.t), 3))
    for (a, b), pos in zip(
        split(n, parts),
        fork_map(_fly_part, (show, missions, homes, traj.t), split(n, parts)),
        strict=True,
    ):
        out[a:b] = pos
    return Trajectories(t=traj.t, positions=out, colors=traj.colors, segments=traj.segments)
