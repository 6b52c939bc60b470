"""How a fake vehicle flies: showgen's one model of ArduCopter 4.5 (``showgen.autopilot``),
fed with what the vehicle itself stores.

When AUTO starts or resumes (and when LAND, RTL or a GUIDED takeoff starts) the vehicle
turns its stored items (ArduPilot's canonical form, ``storage``) into the model's
``auto.Command`` list, reads ``CopterParams`` from its own parameter table
(``params.from_sheet``) and computes the whole flight once with ``auto.fly_missions``
from its current position: the model is deterministic given the commands, the start state
and the UTC epoch. ``ModelFlight`` then answers position (``auto.positions_at``) and
velocity (its central difference) at any time, and lists the events the firmware reports
at the model's times:

- MISSION_CURRENT when a NAV command starts (``AP_Mission::advance_current_nav_cmd``);
- MISSION_ITEM_REACHED when it completes (``ModeAuto::verify_command_callback``; ArduCopter
  also reports a DO command once verified, which the model does not time: not sent here);
- STATUSTEXT "Delaying N sec" when a NAV_DELAY starts (``ModeAuto::do_nav_delay``);
- liftoff (the takeoff's climb starts) and touchdown (the land detector, at the NAV_LAND's
  completion).

What AP_Mission does before the model sees the commands, done here:
- ``get_next_cmd``: DO_JUMP is followed (each jump counted, -1 = always) while the list is
  laid out, so the model sees the commands in the order they run (renumbered 1..M, mapped
  back to the stored seq); an endless loop is cut at ``MAX_COMMANDS``. Jump counts start
  afresh at each start of the model.
- NAV_RETURN_TO_LAUNCH is not flown by the model: the list stops before it and the vehicle
  flies ``rtl_commands`` when the model's part ends.
- ``ModeAuto::loc_from_cmd``: latitude and longitude 0 mean "here", altitude 0 "the current
  altitude" (NaN in ``Command.position_m``); frame 0 altitudes are AMSL (less the home's),
  frames 3 and 10 above home (the site is flat: terrain is home's altitude).
Local frame: ArduPilot's own, metres from home, x east, y north, z up
(``showgen.autopilot.location``).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from showgen.autopilot import auto, location
from showgen.autopilot.params import CopterParams, Corner, from_sheet

from . import storage
from .mavlink import mavlink
from .mission_server import Item

#: The longest command list one start of the model lays out (a DO_JUMP loop is cut there).
MAX_COMMANDS = 5000
#: The grid (s) on which a leg is sampled from the model and read between samples, and
#: the window (s) sampled in one call (see ``ModelFlight``).
GRID_S = 0.02
WINDOW_S = 20.0

_DO_JUMP = mavlink.MAV_CMD_DO_JUMP
_RTL = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
_ABSOLUTE_FRAMES = {mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT}
_NAN3 = (math.nan, math.nan, math.nan)


def copter_params(table: Mapping[str, float] | None) -> CopterParams:
    """The model's parameters from the vehicle's table (ArduPilot names and units); names
    the table lacks keep ArduCopter's defaults."""
    return from_sheet(table or {})


@dataclass(frozen=True)
class Layout:
    """Commands for the model (seq 1..M) and, per model seq, the stored seq it came from
    (index 0 unused; -1 for a command the vehicle made up). ``rtl_seq``: the stored
    NAV_RETURN_TO_LAUNCH the list stops before (None: none)."""

    commands: tuple[auto.Command, ...]
    stored_seq: tuple[int, ...]
    rtl_seq: int | None = None
    cut: bool = False  # a DO_JUMP loop was cut at MAX_COMMANDS


def _located(items: Sequence[Item], home: tuple[float, float, float]) -> dict[int, tuple]:
    """Stored seq -> position_m of every item with a location, in ArduPilot's own local frame
    around home (``showgen.autopilot.location``: the frame a real vehicle builds its legs in)."""
    with_loc = [it for it in items if it.seq > 0 and it.command in storage.LOCATION_COMMANDS]
    horizontal = [it for it in with_loc if not (it.x == 0 and it.y == 0)]
    east, north = location.en_from_origin(
        np.array([it.x for it in horizontal], dtype=np.int64),
        np.array([it.y for it in horizontal], dtype=np.int64),
        round(home[0] * 1e7),
        round(home[1] * 1e7),
    )
    en = {it.seq: (float(e), float(n)) for it, e, n in zip(horizontal, east, north, strict=True)}
    out: dict[int, tuple] = {}
    for it in with_loc:
        e, n = en.get(it.seq, (math.nan, math.nan))
        if it.z == 0:
            u = math.nan
        elif it.frame in _ABSOLUTE_FRAMES:
            u = float(it.z) - home[2]
        else:
            u = float(it.z)
        out[it.seq] = (e, n, u)
    return out


def mission_layout(items: Sequence[Item], first: int, home: tuple[float, float, float]) -> Layout:
    """The stored mission from item ``first`` on, in the order AP_Mission runs it."""
    where = _located(items, home)
    cmds: list[auto.Command] = []
    stored = [-1]
    jumps: dict[int, int] = {}
    seq = max(1, first)
    steps = 0
    while seq < len(items) and len(cmds) < MAX_COMMANDS:
        steps += 1
        if steps > 10 * MAX_COMMANDS:  # jumps with nothing between them
            break
        it = items[seq]
        if it.command == _DO_JUMP:
            target, repeat = int(it.param1), int(it.param2)
            done = jumps.get(seq, 0)
            if repeat < 0 or done < repeat:
                jumps[seq] = done + 1
                seq = max(1, target)
            else:
                seq += 1
            continue
        if it.command == _RTL:
            return Layout(tuple(cmds), tuple(stored), rtl_seq=seq)
        k = len(cmds) + 1
        p = (it.param1, it.param2, it.param3, it.param4)
        cmds.append(auto.Command(k, it.command, *p, position_m=where.get(seq, _NAN3)))
        stored.append(seq)
        seq += 1
    return Layout(tuple(cmds), tuple(stored), cut=seq < len(items))


def starts_with_takeoff(layout: Layout) -> bool:
    """``AP_Mission::starts_with_takeoff_cmd``: the first NAV command, NAV_DELAYs skipped
    (at most 16 looked at), is a takeoff. ``ModeAuto::init`` refuses AUTO armed on the
    ground without one ("Auto: Missing Takeoff Cmd")."""
    looked = 0
    for cmd in layout.commands:
        if not cmd.is_nav:
            continue
        looked += 1
        if cmd.command == auto.MAV_CMD_NAV_TAKEOFF:
            return True
        if cmd.command != auto.MAV_CMD_NAV_DELAY or looked >= 16:
            return False
    return False


def rtl_commands(here: np.ndarray, table: Mapping[str, float]) -> Layout:
    """RTL (``ArduCopter/mode_rtl.cpp``) as model commands: climb straight up to RTL_ALT
    (or stay at the current altitude when higher; RTL_ALT 0 = the current altitude), fly
    home at that altitude, wait RTL_LOIT_TIME, land. Not modelled: RTL_CONE_SLOPE, and
    RTL_ALT_FINAL > 0 (it always lands)."""
    rtl_alt = float(table.get("RTL_ALT", 1500.0)) / 100.0
    alt = max(float(here[2]), rtl_alt) if rtl_alt > 0 else float(here[2])
    cmds: list[auto.Command] = []

    def add(command: int, p1: float = 0.0, pos: tuple = _NAN3) -> None:
        cmds.append(auto.Command(len(cmds) + 1, command, p1, position_m=pos))

    if alt > here[2] + 0.01:
        add(auto.MAV_CMD_NAV_WAYPOINT, pos=(float(here[0]), float(here[1]), alt))
        # ModeRTL::climb_return_run starts the return once the climb's destination is
        # reached (at rest): not a fly-through waypoint, which a 1 ms NAV_DELAY tells the
        # model (it ends at the next 400 Hz tick)
        add(auto.MAV_CMD_NAV_DELAY, 0.001)
    if math.hypot(here[0], here[1]) > 0.01:
        add(auto.MAV_CMD_NAV_WAYPOINT, pos=(0.0, 0.0, alt))
    loiter_s = float(table.get("RTL_LOIT_TIME", 5000.0)) / 1000.0
    if loiter_s > 0:
        add(auto.MAV_CMD_NAV_DELAY, loiter_s)
    add(auto.MAV_CMD_NAV_LAND)
    return Layout(tuple(cmds), tuple([-1] * (len(cmds) + 1)))


def land_commands() -> Layout:
    """LAND mode: ``Mode::land_run_vertical_control`` where the vehicle is (a NAV_LAND with
    no location)."""
    return Layout((auto.Command(1, auto.MAV_CMD_NAV_LAND),), (-1, -1))


def takeoff_commands(alt_m: float) -> Layout:
    """A GUIDED takeoff (``Mode::do_user_takeoff`` -> the same ``_AutoTakeoff``) to
    ``alt_m`` above home, where the vehicle is."""
    cmd = auto.Command(1, auto.MAV_CMD_NAV_TAKEOFF, position_m=(math.nan, math.nan, alt_m))
    return Layout((cmd,), (-1, -1))


@dataclass(frozen=True)
class Event:
    """Something the vehicle does at ``t_s``: "current" / "reached" (stored ``seq``),
    "text" (STATUSTEXT ``text``), "liftoff", "touchdown", "end" (the flight is over)."""

    t_s: float
    kind: str
    seq: int = -1
    text: str = ""


class Hold:
    """Stay at ``position`` (ENU m)."""

    def __init__(self, position: np.ndarray) -> None:
        self.position = np.array(position, dtype=float)
        self.events: tuple[Event, ...] = ()

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self.position.copy(), np.zeros(3)


class ModelFlight:
    """One start of the model: its ``auto.Flight`` and the events it makes, in time order.

    Positions are ``auto.positions_at`` of the flight. On a leg, the model is sampled once
    on a grid of ``GRID_S`` over a window of ``WINDOW_S`` (one vectorised call) and read
    between the samples linearly: within ``accel * GRID_S**2 / 8`` (0.13 mm at 2.5 m/s²)
    of the model, ten times finer than GLOBAL_POSITION_INT's 1e-7 degree, at a few
    microseconds a read instead of a fraction of a millisecond.
    """

    def __init__(self, flight: auto.Flight, layout: Layout, announce: bool) -> None:
        self.flight = flight
        self.layout = layout
        self._t0 = [p.t0_s for p in flight.pieces]
        self.end_s = flight.end_s
        self.ends_landed = bool(flight.navs and flight.navs[-1].command == auto.MAV_CMD_NAV_LAND)
        self.events = tuple(_events(flight, layout, announce))
        self._windows: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def _piece_flight(self, i: int) -> auto.Flight:
        return replace(self.flight, pieces=(self.flight.pieces[i],))

    def _window(self, i: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(times, positions) of leg piece ``i`` on its grid, the window holding ``t``."""
        piece = self.flight.pieces[i]
        per = int(round(WINDOW_S / GRID_S))
        w = max(0, int((t - piece.t0_s) // (per * GRID_S)))
        hit = self._windows.get((i, w))
        if hit is None:
            last = int(math.ceil((piece.t1_s - piece.t0_s) / GRID_S)) + 1
            k = np.arange(w * per, max(w * per + 2, min((w + 1) * per + 2, last + 1)), dtype=float)
            ts = np.minimum(piece.t0_s + k * GRID_S, piece.t1_s)
            hit = (ts, auto.positions_at([self._piece_flight(i)], ts)[0])
            if len(self._windows) >= 2:
                self._windows.pop(next(iter(self._windows)))
            self._windows[(i, w)] = hit
        return hit

    def position(self, t: float) -> np.ndarray:
        """Where the model is at ``t`` (before the flight: its start; after: its end)."""
        pieces = self.flight.pieces
        if not pieces:
            return np.zeros(3)
        i = bisect.bisect_right(self._t0, t) - 1
        if i < 0:
            return np.array(pieces[0].start_m, dtype=float)
        piece = pieces[i]
        if t >= piece.t1_s and i == len(pieces) - 1:
            return np.array(piece.end_m, dtype=float)
        if piece.kind == "leg":
            ts, ps = self._window(i, t)
            k = min(max(int((t - ts[0]) / GRID_S), 0), len(ts) - 2)
            span = ts[k + 1] - ts[k]
            f = min(max((t - ts[k]) / span, 0.0), 1.0) if span > 0.0 else 0.0
            return ps[k] + f * (ps[k + 1] - ps[k])
        if piece.kind == "hold":  # Piece: a hold stays at its start
            return np.array(piece.start_m, dtype=float)
        return auto.positions_at([self._piece_flight(i)], np.array([t]))[0, 0]

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(position, velocity) at ``t``; velocity by central difference over ``GRID_S``
        (on the grid that is the model's velocity interpolated between samples)."""
        h = GRID_S
        p0, p1, p2 = self.position(t - h), self.position(t), self.position(t + h)
        return p1, (p2 - p0) / (2.0 * h)

    def final_position(self) -> np.ndarray:
        pieces = self.flight.pieces
        return np.array(pieces[-1].end_m if pieces else (0.0, 0.0, 0.0), dtype=float)


def _events(flight: auto.Flight, layout: Layout, announce: bool) -> list[Event]:
    out: list[Event] = []
    delays = {d.seq: d for d in flight.delays}
    climbs = [p for p in flight.pieces if p.kind == "climb"]
    for nav in flight.navs:
        seq = layout.stored_seq[nav.seq] if nav.seq < len(layout.stored_seq) else -1
        if announce and seq >= 0:
            out.append(Event(nav.t_start_s, "current", seq))
        d = delays.get(nav.seq)
        if announce and d is not None:
            out.append(Event(d.t_start_s, "text", text=d.announced))
        if nav.command == auto.MAV_CMD_NAV_TAKEOFF:
            for c in climbs:
                if nav.t_start_s <= c.t0_s <= nav.t_end_s:
                    out.append(Event(c.t0_s, "liftoff"))
                    break
        if nav.command == auto.MAV_CMD_NAV_LAND:
            out.append(Event(nav.t_end_s, "touchdown"))
        if announce and seq >= 0:
            out.append(Event(nav.t_end_s, "reached", seq))
    out.append(Event(flight.end_s, "end"))
    out.sort(key=lambda e: e.t_s)  # stable: same-time events keep the firmware's order
    return out


def fly(
    layout: Layout,
    here: np.ndarray,
    airborne: bool,
    t_s: float,
    epoch_ms: int,
    table: Mapping[str, float] | None,
    liftoff_s: float,
    announce: bool = True,
) -> ModelFlight:
    """Fly ``layout`` on the model from ``here`` at simulated time ``t_s`` (t = 0 is
    ``epoch_ms`` UTC), with the parameters in ``table`` now."""
    corner = Corner("sitl", copter_params(table), liftoff_s)
    start = auto.Start(seq=1, position_m=tuple(float(v) for v in here), airborne=airborne)
    home = np.asarray(here, dtype=float)[None, :]
    (flight,) = auto.fly_missions([layout.commands], home, corner, t_s, epoch_ms, start)
    return ModelFlight(flight, layout, announce)


def prepend(layout: Layout, cmd: auto.Command) -> Layout:
    """``layout`` with a made-up command first (it runs before the first NAV command)."""
    cmds = [auto.Command(1, cmd.command, cmd.p1, cmd.p2, cmd.p3, cmd.p4, cmd.position_m)]
    for c in layout.commands:
        cmds.append(replace(c, seq=c.seq + 1))
    return Layout(tuple(cmds), (-1, -1) + layout.stored_seq[1:], layout.rtl_seq, layout.cut)
