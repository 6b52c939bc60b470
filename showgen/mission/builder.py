"""The choreography's moves -> one MAVLink mission per drone, timed on ArduCopter's own rules.

The moves (``moves.ScheduledMove``) already say how each drone flies: legs from rest with
their commanded speeds, a whole-second start for every move. The items encode exactly that
(``autopilot.auto`` is what decides how they fly):

ArduPilot
    seq 0 home (the launch slot, frame GLOBAL); NAV_DELAY to the liftoff second (absolute:
    p1 -1, p2..p4 UTC hh:mm:ss); DO_CHANGE_SPEED climb (it runs when that NAV_DELAY ends,
    right before NAV_TAKEOFF starts: AP_Mission::advance_current_nav_cmd); NAV_TAKEOFF to the
    drone's layer. Then per move: the lights of the formation just reached, the move's
    first-leg speeds (DO_CHANGE_SPEED horizontal, climb, descent: the first runs when the
    previous NAV completes, the others one every two loop ticks during the NAV_DELAY that
    follows, so all are in force before the leg is built), NAV_DELAY to the move's UTC
    second, an optional relative NAV_DELAY (a late start, ``moves.plan_legs``), the legs'
    NAV_WAYPOINTs (hold 0; the next NAV is never a waypoint, so no leg is flown through),
    between legs their speeds and a relative NAV_DELAY of ``moves.PAUSE_DELAY_S``. The
    landing: lights off, NAV_DELAY to its second, NAV_LAND straight down (lat/lon 0: land
    here, ``ModeAuto::do_land``), or NAV_RETURN_TO_LAUNCH with ``mission.end: rtl``.

PX4 (timing not verified against PX4's own controller: the model is ArduCopter's)
    no home item, no absolute NAV_DELAY (the ground station starts the mission at liftoff):
    NAV_TAKEOFF, then per move DO_CHANGE_SPEED (horizontal only; PX4 ignores types 2 and 3)
    and its waypoints, the last one holding in decimal seconds until the next move's
    nominal start; NAV_LAND at the landing slot.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass, field

import numpy as np

from .. import moves as moves_mod
from ..config import Show
from ..errors import ShowgenError
from ..files import geodesy
from ..files.manifest import network_of
from ..files.mavcmd import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_DO_SEND_SCRIPT_MESSAGE,
    MAV_CMD_DO_SET_SERVO,
    MAV_CMD_NAV_DELAY,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_MISSION,
    SCRIPT_MESSAGE_COLOR,
    SPEED_TYPE_CLIMB,
    SPEED_TYPE_DESCENT,
    SPEED_TYPE_GROUNDSPEED,
)
from ..model import Choreography, DroneMission, MissionItem


@dataclass
class _Items:
    """One drone's items under construction, and its nominal timed path."""

    px4: bool
    items: list[MissionItem] = field(default_factory=list)
    color: tuple[int, int, int] | None = None
    path_t: list[float] = field(default_factory=list)
    path_p: list[np.ndarray] = field(default_factory=list)

    def add(
        self,
        frame: int,
        command: int,
        p: tuple[float, float, float, float],
        x: int = 0,
        y: int = 0,
        z: float = 0.0,
    ) -> None:
        self.items.append(
            MissionItem(
                seq=len(self.items),
                frame=frame,
                command=command,
                current=1 if not self.items else 0,
                autocontinue=1,
                param1=geodesy.f32(p[0]),
                param2=geodesy.f32(p[1]),
                param3=geodesy.f32(p[2]),
                param4=geodesy.f32(p[3]),
                x=int(x),
                y=int(y),
                z=geodesy.f32(z),
            )
        )

    def speed(self, kind: int, value: float) -> None:
        if self.px4 and kind != SPEED_TYPE_GROUNDSPEED:
            return
        self.add(MAV_FRAME_MISSION, MAV_CMD_DO_CHANGE_SPEED, (kind, value, -1.0, 0.0))

    def lights(self, show: Show, rgb: np.ndarray) -> None:
        mode = show.mission.lights
        if mode.mode == "off":
            return
        c = (int(rgb[0]), int(rgb[1]), int(rgb[2]))
        if c == self.color:
            return
        if mode.mode == "servo":
            span = mode.pwm_max - mode.pwm_min
            for ch, value, old in zip(
                mode.servo_channels, c, self.color or (-1, -1, -1), strict=True
            ):
                if value != old:
                    pwm = mode.pwm_min + round(span * value / 255.0)
                    self.add(MAV_FRAME_MISSION, MAV_CMD_DO_SET_SERVO, (ch, pwm, 0.0, 0.0))
        else:
            self.add(
                MAV_FRAME_MISSION,
                MAV_CMD_DO_SEND_SCRIPT_MESSAGE,
                (SCRIPT_MESSAGE_COLOR, c[0], c[1], c[2]),
            )
        self.color = c


def utc_hms(show: Show, t_s: float) -> tuple[int, int, int]:
    """The UTC time of day (h, m, s) of a whole second ``t_s`` after the show's start."""
    when = show.timing.start_utc + dt.timedelta(seconds=round(t_s))
    return when.hour, when.minute, when.second


def relative_delay_param(seconds: float) -> float:
    """p1 of a relative NAV_DELAY that ArduCopter reads as ``seconds`` (whole ms): it takes
    (uint32)(float32 p1 * 1000), so the half-millisecond keeps float32 from truncating."""
    return (math.floor(seconds * 1000.0 + 1e-6) + 0.5) / 1000.0


@dataclass(frozen=True)
class _Geo:
    """Every point the items name, as the wire carries it: e7 lat/lon, float32 metres."""

    x: np.ndarray  # (N, P) int64
    y: np.ndarray
    z_rel: np.ndarray  # (N, P) altitude above home sent (whole cm as ArduPilot keeps it)
    home_x: np.ndarray  # (N,) int64
    home_y: np.ndarray
    home_amsl: np.ndarray  # (N,) float32 values


def _geo(show: Show, home: np.ndarray, points: np.ndarray) -> _Geo:
    """Convert (N, P, 3) show-frame points and (N, 3) homes in one pymap3d call each."""
    n, p = points.shape[:2]
    lat, lon, alt = geodesy.enu_to_geodetic(show.site, points.reshape(-1, 3))
    home_lat, home_lon, home_alt = geodesy.enu_to_geodetic(show.site, home)
    cm = geodesy.wire_altitude_cm(alt.reshape(n, p) - home_alt[:, None])
    rel = geodesy.wire_altitude_param(cm)
    return _Geo(
        x=geodesy.to_e7(lat).reshape(n, p),
        y=geodesy.to_e7(lon).reshape(n, p),
        z_rel=rel,
        home_x=geodesy.to_e7(home_lat),
        home_y=geodesy.to_e7(home_lon),
        home_amsl=home_alt.astype(np.float32).astype(np.float64),
    )


def _points(choreo: Choreography) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """(N, P, 3) every waypoint of every move, and each move's column range in it."""
    cols, spans, at = [], [], 0
    for mv in choreo.moves:
        legs = mv.legs
        if isinstance(legs, moves_mod.MoveLegs):
            w = legs.waypoints_m
        else:  # takeoff / landing: where the vertical motion ends
            w = (legs.start_m + np.stack([np.zeros_like(legs.dz_m)] * 2 + [legs.dz_m], axis=1))[
                :, None, :
            ]
        cols.append(w)
        spans.append((at, at + w.shape[1]))
        at += w.shape[1]
    return np.concatenate(cols, axis=1), spans


def _check_inputs(show: Show, choreo: Choreography) -> None:
    if choreo.trajectories.positions.shape[0] == 0:
        raise ShowgenError("the choreography has no drones; nothing to write")
    if not choreo.moves:
        raise ShowgenError("the choreography carries no timed moves; re-plan the show")
    if show.mission.dialect == "px4" and show.mission.lights.mode == "script":
        raise ShowgenError(
            "mission.lights.mode: script needs ArduPilot's Lua scripting (DO_SEND_SCRIPT_MESSAGE); "
            "PX4 has none: use mission.lights.mode: servo or off"
        )
    for mv in choreo.moves:
        if abs(mv.t_start_s - round(mv.t_start_s)) > 1e-6:
            raise ShowgenError(
                f"move {mv.name!r} starts at {mv.t_start_s:.3f} s, not a whole second; "
                "ArduPilot's NAV_DELAY counts whole seconds (the choreography must round starts)"
            )
    if show.mission.end == "rtl" and not np.allclose(
        choreo.landing_positions[:, :2], choreo.launch_positions[:, :2]
    ):
        i = int(
            np.flatnonzero(
                ~np.all(
                    np.isclose(choreo.landing_positions[:, :2], choreo.launch_positions[:, :2]),
                    axis=1,
                )
            )[0]
        )
        raise ShowgenError(
            f"drone {i + 1} lands away from its launch slot, but mission.end: rtl returns to "
            "the launch slot; use mission.end: land or launch.landing: own_slot"
        )


def build_missions(show: Show, choreo: Choreography) -> tuple[DroneMission, ...]:
    """One mission per drone, in drone order (drone id = index + 1): takeoff, the absolute
    NAV_DELAYs that hold the show's clock, each move's legs at the speeds the autopilot
    model timed them with, the holds, the lights, landing or RTL.

    Parameters
    ----------
    show : Show
        The validated show: ``mission`` (dialect "ardupilot" or "px4", capacity in items,
        end "land" or "rtl"), ``timing`` (the start, UTC), the lights, ``site`` (the show
        frame's geodetic origin) and ``fleet.drones_per_network``.
    choreo : Choreography
        ``choreograph``'s result: ``launch_positions`` (n_drones, 3) float array, show-frame
        ENU metres, and the timed ``moves`` (``moves.ScheduledMove``) the items encode.

    Returns
    -------
    tuple of DroneMission, n_drones long
        Per drone its ``network`` (0-based) and ``sysid`` (1..250), the MAVLink ``items``
        in the dialect's form (WGS84 positions), and its nominal path: ``waypoints_t``
        (n_waypoints,) float array, seconds after liftoff, and ``waypoints`` (n_waypoints, 3)
        float array, show-frame ENU metres.

    Raises
    ------
    ShowgenError
        A choreography the missions cannot fly (landing away from the launch slot with
        ``mission.end: rtl``, ...), or a drone needing more items than
        ``mission.capacity_items``.
    """
    _check_inputs(show, choreo)
    n = choreo.launch_positions.shape[0]
    home = np.asarray(choreo.launch_positions, dtype=np.float64)
    points, spans = _points(choreo)
    geo = _geo(show, home, points)
    px4 = show.mission.dialect == "px4"
    out = []
    # each move's per-drone arrays once (a drone reads its row)
    timing = [
        (mv.legs.moving(), mv.legs.leg_starts_s())
        if isinstance(mv.legs, moves_mod.MoveLegs)
        else (None, None)
        for mv in choreo.moves
    ]
    for i in range(n):
        b = _Items(px4)
        _drone(show, choreo, i, home[i], geo, spans, timing, b)
        if len(b.items) > show.mission.capacity_items:
            raise ShowgenError(
                f"drone {i + 1}: its mission needs {len(b.items)} items, more than "
                f"mission.capacity_items = {show.mission.capacity_items}; raise the capacity "
                "(ArduPilot with SD storage holds more) or plan straight paths "
                "(choreography.planner: straight)"
            )
        net, sysid = network_of(i + 1, show.fleet.drones_per_network)
        out.append(
            DroneMission(
                drone_id=i + 1,
                network=net,
                sysid=sysid,
                waypoints_t=np.asarray(b.path_t, dtype=np.float64),
                waypoints=np.asarray(b.path_p, dtype=np.float64).reshape(-1, 3),
                items=tuple(b.items),
            )
        )
    return tuple(out)


def _leg_speeds(b: _Items, legs: moves_mod.MoveLegs, i: int, j: int) -> None:
    b.speed(SPEED_TYPE_GROUNDSPEED, float(legs.speed_xy_ms[i, j]))
    b.speed(SPEED_TYPE_CLIMB, float(legs.speed_up_ms[i, j]))
    b.speed(SPEED_TYPE_DESCENT, float(legs.speed_dn_ms[i, j]))


def _absolute_delay(b: _Items, show: Show, t_s: float) -> None:
    if b.px4:
        return
    h, m, s = utc_hms(show, t_s)
    b.add(MAV_FRAME_MISSION, MAV_CMD_NAV_DELAY, (-1.0, h, m, s))


def _drone(
    show: Show,
    choreo: Choreography,
    i: int,
    home: np.ndarray,
    geo: _Geo,
    spans: list[tuple[int, int]],
    timing: list[tuple[np.ndarray | None, np.ndarray | None]],
    b: _Items,
) -> None:
    """Drone ``i``'s items into ``b``, move by move: home (ArduPilot); the takeoff (its
    absolute NAV_DELAY, the climb speed, NAV_TAKEOFF; PX4 holds at the takeoff point); each
    transition (its first leg's DO_CHANGE_SPEEDs, its absolute NAV_DELAY, then per flown
    leg its speeds, a relative NAV_DELAY where the leg waits in its slot, the waypoint;
    the lights before it); the landing (its absolute NAV_DELAY, then RTL or NAV_LAND where
    the drone is). ``spans`` and ``timing`` are each move's keyframe columns and its
    legs' moving mask and starts; ``b.path_t``/``b.path_p`` get the planned arrivals."""
    rel = MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    if not b.px4:
        b.add(
            MAV_FRAME_GLOBAL,
            MAV_CMD_NAV_WAYPOINT,
            (0, 0, 0, 0),
            geo.home_x[i],
            geo.home_y[i],
            geo.home_amsl[i],
        )
    b.path_t.append(0.0)
    b.path_p.append(home.copy())
    schedule = choreo.moves
    for k, (mv, (c0, _)) in enumerate(zip(schedule, spans, strict=True)):
        legs = mv.legs
        next_start = schedule[k + 1].t_start_s if k + 1 < len(schedule) else math.inf
        if mv.kind == "takeoff":
            _absolute_delay(b, show, mv.t_start_s)
            b.speed(SPEED_TYPE_CLIMB, legs.climb_speed_ms)
            b.add(
                MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                MAV_CMD_NAV_TAKEOFF,
                (0, 0, 0, 0),
                geo.x[i, c0],
                geo.y[i, c0],
                geo.z_rel[i, c0],
            )
            b.path_t.append(mv.t_start_s + legs.duration_s)
            b.path_p.append(legs.start_m[i] + np.array([0.0, 0.0, legs.dz_m[i]]))
            if b.px4:  # hold at the takeoff point until the first move's nominal start
                b.add(
                    rel,
                    MAV_CMD_NAV_WAYPOINT,
                    (max(0.0, next_start - mv.t_start_s - legs.duration_s), 0, 0, 0),
                    geo.x[i, c0],
                    geo.y[i, c0],
                    geo.z_rel[i, c0],
                )
            continue
        b.lights(show, schedule[k - 1].colors[i] if k > 0 else np.zeros(3, np.uint8))
        if mv.kind == "landing":
            _absolute_delay(b, show, mv.t_start_s)
            if show.mission.end == "rtl":
                b.add(MAV_FRAME_MISSION, MAV_CMD_NAV_RETURN_TO_LAUNCH, (0, 0, 0, 0))
            elif b.px4:
                b.add(rel, MAV_CMD_NAV_LAND, (0, 0, 0, 0), geo.x[i, c0], geo.y[i, c0], 0.0)
            else:  # straight down where it is: no fly-to leg (do_land with lat/lon 0)
                b.add(rel, MAV_CMD_NAV_LAND, (0, 0, 0, 0), 0, 0, 0.0)
            b.path_t.append(mv.t_start_s + legs.duration_s)
            b.path_p.append(legs.start_m[i] + np.array([0.0, 0.0, legs.dz_m[i]]))
            continue
        assert isinstance(legs, moves_mod.MoveLegs)
        moving = timing[k][0][i]
        flown = np.flatnonzero(moving)
        starts = timing[k][1][i]
        if flown.size:
            _leg_speeds(b, legs, i, int(flown[0]))
        _absolute_delay(b, show, mv.t_start_s)
        for n_leg, j in enumerate(flown):
            if n_leg > 0:
                _leg_speeds(b, legs, i, int(j))
            if legs.wait_ms[i, j] > 0 and not b.px4:
                wait = legs.wait_ms[i, j] / 1000.0
                b.add(
                    MAV_FRAME_MISSION, MAV_CMD_NAV_DELAY, (relative_delay_param(wait), -1, -1, -1)
                )
            col = c0 + int(j) + 1
            arrive = mv.t_start_s + starts[j] + legs.durations_s[i, j]
            hold = 0.0
            if b.px4 and n_leg == flown.size - 1:
                hold = max(0.0, next_start - (mv.t_start_s + legs.arrival_s[i]))
            b.add(
                rel,
                MAV_CMD_NAV_WAYPOINT,
                (hold, 0, 0, 0),
                geo.x[i, col],
                geo.y[i, col],
                geo.z_rel[i, col],
            )
            b.path_t.append(arrive)
            b.path_p.append(legs.waypoints_m[i, j + 1].copy())


def mission_stats(missions: tuple[DroneMission, ...]) -> dict:
    """Figures for report.json: item counts and the networks the fleet uses."""
    counts = [len(m.items) for m in missions]
    nets: dict[int, list[int]] = {}
    for m in missions:
        nets.setdefault(m.network, []).append(m.sysid)
    return {
        "mission_items_max": max(counts, default=0),
        "mission_items_total": int(sum(counts)),
        "mission_items_mean": (sum(counts) / len(counts)) if counts else 0.0,
        "networks": [
            {"network": k, "sysids": [min(v), max(v)], "drones": len(v)}
            for k, v in sorted(nets.items())
        ],
    }
