"""ArduCopter-like logic of one fake vehicle: modes, arming, battery, and what it flies.

Pure logic on simulated time. The flight itself is showgen's model of ArduCopter 4.5
(``flight``: computed once when AUTO starts or resumes, from the stored mission, the
vehicle's parameter table at that moment and the UTC clock); ``advance(t)`` runs the
model's events up to ``t`` at their exact times and queues the messages the vehicle sends
(MISSION_CURRENT, MISSION_ITEM_REACHED, STATUSTEXT) in ``outbox``.

Modes and interruptions (ArduCopter 4.5):
- AUTO (armed, or arming in AUTO with AUTO_OPTIONS bit 0): the model from the current item
  (1 after an upload; ``ModeAuto::init`` resumes the current item), from where the vehicle
  is, in the air or on the ground. Refused armed on the ground when the mission does not
  start with a takeoff (``ModeAuto::init``: "Auto: Missing Takeoff Cmd").
- MAV_CMD_MISSION_START: AUTO from item 1 (or the one given); MISSION_SET_CURRENT and a
  DO_CHANGE_SPEED command while the mission runs: the model starts again at the current
  item from where the vehicle is (the speed change run first, as ``ModeAuto::
  do_change_speed`` records its override; the leg in flight is rebuilt from here, an
  approximation of ``SCurve::set_speed_max``).
- any other mode out of AUTO, a new mission stored while it runs, the end of a mission in
  the air (``ModeAuto::exit_mission`` -> loiter): the vehicle stops where it is and holds.
- LAND: ``Mode::land_run_vertical_control`` in place (the model's landing descent), then
  touchdown and disarm. RTL: ``flight.rtl_commands`` on the model, then disarm. A mission's
  NAV_RETURN_TO_LAUNCH flies the same. A GUIDED takeoff command: the model's auto takeoff.
- disarm in the air (forced): the vehicle is put on the ground where it is.
- wind (optional, seeded): an offset on top of the model's position (``wind``); events
  stay at the model's times.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from showgen.autopilot import auto, location
from showgen.autopilot.params import NOMINAL_LIFTOFF_S

from . import flight
from .mavlink import mavlink
from .mission_server import Item
from .wind import Wind

MODE = {
    "STABILIZE": mavlink.COPTER_MODE_STABILIZE,
    "ALT_HOLD": mavlink.COPTER_MODE_ALT_HOLD,
    "AUTO": mavlink.COPTER_MODE_AUTO,
    "GUIDED": mavlink.COPTER_MODE_GUIDED,
    "LOITER": mavlink.COPTER_MODE_LOITER,
    "RTL": mavlink.COPTER_MODE_RTL,
    "LAND": mavlink.COPTER_MODE_LAND,
    "BRAKE": mavlink.COPTER_MODE_BRAKE,
    "POSHOLD": mavlink.COPTER_MODE_POSHOLD,
}
MODE_NAME = {v: k for k, v in MODE.items()}
#: NAV commands the model flies; any other is skipped by it (and said so).
_FLOWN = {
    auto.MAV_CMD_NAV_WAYPOINT,
    auto.MAV_CMD_NAV_TAKEOFF,
    auto.MAV_CMD_NAV_LAND,
    auto.MAV_CMD_NAV_DELAY,
}


@dataclass(frozen=True)
class VehicleParams:
    """What a vehicle is started with besides its parameter table's defaults.

    ``parameters``: initial values of the table (ArduPilot names and units, e.g.
    ``(("WPNAV_JERK", 5.0),)``); the flight reads the table itself when it starts.
    ``liftoff_s``: liftoff detected this long after spool-up (the model's ``Corner``).
    """

    parameters: tuple[tuple[str, float], ...] = ()
    liftoff_s: float = NOMINAL_LIFTOFF_S
    arm_in_auto: bool = False  # ArduCopter's AUTO_OPTIONS bit 0 (seeds the table)
    battery_capacity_mah: float = 5000.0
    battery_cells: int = 4
    current_flying_a: float = 15.0
    current_armed_ground_a: float = 2.0
    current_idle_a: float = 0.3
    wind_max_accel_ms2: float = 0.0  # 0: no wind
    wind_seed: int = 0


@dataclass(frozen=True)
class Snapshot:
    """What the vehicle reports at one simulated instant."""

    t_s: float
    position_enu: np.ndarray  # metres from home, wind included
    velocity_enu: np.ndarray  # m/s
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    alt_rel_m: float
    heading_deg: float
    armed: bool
    mode: str
    custom_mode: int
    landed: bool
    battery_remaining_pct: float
    battery_voltage_v: float
    current_a: float
    mission_current: int
    mission_running: bool


Motion = flight.Hold | flight.ModelFlight


class Autopilot:
    """Modes, arming, battery and the flight of one vehicle (simulated time)."""

    def __init__(
        self,
        home: tuple[float, float, float],
        params: VehicleParams,
        mission: Callable[[], Sequence[Item]],
        utc_of: Callable[[float], float],
        t_s: float = 0.0,
        param_table: Mapping[str, float] | None = None,
    ) -> None:
        self.home = home  # lat_deg, lon_deg, alt_amsl_m
        self.params = params
        self.param_table: Mapping[str, float] = (
            param_table if param_table is not None else dict(params.parameters)
        )
        self._mission = mission
        self._utc_of = utc_of
        self.armed = False
        self.custom_mode = MODE["STABILIZE"]
        self.landed = True
        self.motion: Motion = flight.Hold(np.zeros(3))
        self._next = 0  # index of the motion's next event
        self._why = ""  # what the motion flies: "mission" | "rtl-item" | "rtl" | "land" | ...
        self._rtl_seq: int | None = None  # a mission's NAV_RETURN_TO_LAUNCH flown now/next
        self.t_s = t_s
        self.current_seq = 0
        self.mission_running = False
        self.outbox: list[Any] = []
        self.reached: list[tuple[float, int]] = []  # (sim time, seq) of MISSION_ITEM_REACHED
        self._battery_used_mah = 0.0
        self._battery_t = t_s
        self.wind = (
            Wind(params.wind_max_accel_ms2, params.wind_seed)
            if params.wind_max_accel_ms2 > 0
            else None
        )

    # ---- state ---------------------------------------------------------------------------
    def _raw_state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(position, velocity) of the flight without wind."""
        return self.motion.state(t)

    def snapshot(self, t: float) -> Snapshot:
        """The vehicle at ``t``: position (the wind's offset faded in over the first 2 m, none
        when landed) and velocity, WGS84 as ArduPilot's Location::offset gives it, heading,
        mode, battery, mission."""
        self.advance(t)
        pos, vel = self._raw_state(t)
        if self.wind is not None and not self.landed:
            pos = pos + self.wind.offset(t) * min(1.0, max(0.0, pos[2]) / 2.0)
        # ArduPilot reports its local position as the origin offset by it (Location::offset)
        lat_e7, lon_e7 = location.offset_latlng(
            self.home[0] * 1e7, self.home[1] * 1e7, float(pos[1]), float(pos[0])
        )
        lat, lon = lat_e7 * 1e-7, lon_e7 * 1e-7
        speed_h = math.hypot(vel[0], vel[1])
        heading = math.degrees(math.atan2(vel[0], vel[1])) % 360.0 if speed_h > 0.2 else 0.0
        remaining, voltage, current = self.battery(t)
        return Snapshot(
            t_s=t,
            position_enu=pos,
            velocity_enu=vel,
            lat_deg=float(lat),
            lon_deg=float(lon),
            alt_amsl_m=float(self.home[2] + pos[2]),
            alt_rel_m=float(pos[2]),
            heading_deg=heading,
            armed=self.armed,
            mode=MODE_NAME.get(self.custom_mode, str(self.custom_mode)),
            custom_mode=self.custom_mode,
            landed=self.landed,
            battery_remaining_pct=remaining,
            battery_voltage_v=voltage,
            current_a=current,
            mission_current=self.current_seq,
            mission_running=self.mission_running,
        )

    def _current_a(self) -> float:
        if not self.armed:
            return self.params.current_idle_a
        return self.params.current_armed_ground_a if self.landed else self.params.current_flying_a

    def _account_battery(self, t: float) -> None:
        if t > self._battery_t:
            self._battery_used_mah += self._current_a() * (t - self._battery_t) / 3.6
            self._battery_t = t

    def battery(self, t: float) -> tuple[float, float, float]:
        """(remaining %, voltage V, current A) at ``t``."""
        self._account_battery(t)
        remaining = max(
            0.0, 100.0 * (1.0 - self._battery_used_mah / self.params.battery_capacity_mah)
        )
        voltage = self.params.battery_cells * (3.5 + 0.7 * remaining / 100.0)
        return remaining, voltage, self._current_a()

    # ---- events --------------------------------------------------------------------------
    def next_event_s(self) -> float | None:
        events = self.motion.events
        return events[self._next].t_s if self._next < len(events) else None

    def advance(self, t: float) -> None:
        """Run every event of the flight up to simulated time ``t``."""
        while True:
            events = self.motion.events
            if self._next >= len(events) or events[self._next].t_s > t:
                break
            ev = events[self._next]
            self._next += 1
            self._account_battery(ev.t_s)
            self.t_s = max(self.t_s, ev.t_s)
            self._event(ev)
        self._account_battery(t)
        self.t_s = max(self.t_s, t)

    def _event(self, ev: flight.Event) -> None:
        if ev.kind == "current":
            self._set_current(ev.seq)
        elif ev.kind == "text":
            self._text(ev.text)
        elif ev.kind == "reached":
            self._reached(ev.t_s, ev.seq)
        elif ev.kind == "liftoff":
            self.landed = False
        elif ev.kind == "touchdown":
            self.landed = True
        elif ev.kind == "end":
            self._flight_ended(ev.t_s)

    def _text(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        self.outbox.append(("STATUSTEXT", severity, text))

    def _set_current(self, seq: int) -> None:
        self.current_seq = seq
        self.outbox.append(("MISSION_CURRENT", seq))

    def _reached(self, t: float, seq: int) -> None:
        self.reached.append((t, seq))
        self.outbox.append(("MISSION_ITEM_REACHED", seq))

    # ---- commands from the ground --------------------------------------------------------
    def arm(self, t: float, force: bool = False) -> str | None:
        """Arm; None on success, else the reason (ArduPilot's pre-arm words)."""
        self.advance(t)
        if self.armed:
            return None
        if self.custom_mode == MODE["AUTO"] and not self.params.arm_in_auto and not force:
            return "Arm: Mode not armable"
        if self.custom_mode in (MODE["RTL"], MODE["LAND"]) and not force:
            return "Arm: Mode not armable"
        if self.battery(t)[0] < 5.0 and not force:
            return "PreArm: Battery below minimum"
        self._account_battery(t)
        self.armed = True
        self._text("Arming motors")
        if self.custom_mode == MODE["AUTO"]:
            problem = self._start_mission(t, self.current_seq)
            if problem is not None:
                self._text(problem, mavlink.MAV_SEVERITY_CRITICAL)
        return None

    def disarm(self, t: float, force: bool = False) -> str | None:
        self.advance(t)
        if not self.armed:
            return None
        if not self.landed and not force:
            return "Disarm: vehicle is flying"
        if not self.landed:  # forced in the air: it falls (kept simple: it is on the ground)
            pos, _ = self._raw_state(t)
            pos[2] = 0.0
            self._hold(pos)
            self.landed = True
        self._disarm(t)
        return None

    def _disarm(self, t: float) -> None:
        self._account_battery(t)
        self.armed = False
        self.mission_running = False
        self._hold(self._raw_state(t)[0])
        self._text("Disarming motors")

    def set_mode(self, t: float, mode: int) -> str | None:
        """Switch to ``mode`` at ``t`` (AUTO starts or resumes the mission when armed; LAND,
        RTL; any other holds position); the refusal's text, or None."""
        self.advance(t)
        if mode not in MODE_NAME:
            return f"Mode change to {mode} failed: unknown mode"
        if mode == MODE["AUTO"]:
            if len(self._mission()) <= 1:
                return "Mode change to AUTO failed: no mission"
            if self.armed:
                problem = self._start_mission(t, self.current_seq)
                if problem is not None:
                    return problem
            self.custom_mode = mode
            return None
        self.custom_mode = mode
        self.mission_running = False
        if mode == MODE["LAND"]:
            self._start_land(t)
        elif mode == MODE["RTL"]:
            self._start_rtl(t)
        else:
            self._hold(self._raw_state(t)[0])
        return None

    def mission_start(self, t: float, first: int = 0) -> str | None:
        """MAV_CMD_MISSION_START: switch to AUTO and run from ``first`` (0 = the start)."""
        self.advance(t)
        if len(self._mission()) <= 1:
            return "Mission start failed: no mission"
        if not self.armed:
            self.custom_mode = MODE["AUTO"]
            return "Mission start failed: not armed"
        problem = self._start_mission(t, max(1, first))
        if problem is not None:
            return problem
        self.custom_mode = MODE["AUTO"]
        return None

    def takeoff(self, t: float, alt_m: float) -> str | None:
        """NAV_TAKEOFF as a command (GUIDED): the auto takeoff to ``alt_m`` above home."""
        self.advance(t)
        if not self.armed:
            return "Takeoff: not armed"
        if self.custom_mode != MODE["GUIDED"]:
            return "Takeoff: not in GUIDED"
        if not self.landed:
            return "Takeoff: already flying"
        self._fly(t, flight.takeoff_commands(alt_m), "takeoff", announce=False)
        return None

    def land(self, t: float) -> str | None:
        return self.set_mode(t, MODE["LAND"])

    def rtl(self, t: float) -> str | None:
        return self.set_mode(t, MODE["RTL"])

    def set_current(self, t: float, seq: int) -> str | None:
        self.advance(t)
        items = self._mission()
        if not 0 <= seq < len(items):
            return f"Set current: item {seq} out of range"
        seq = max(1, seq)
        if self.mission_running:
            return self._start_mission(t, seq)
        self._set_current(seq)
        return None

    def change_speed(self, t: float, speed_type: int, speed_ms: float) -> None:
        """MAV_CMD_DO_CHANGE_SPEED as a command: while the mission runs, the model starts
        again at the current item with the change run first (see the module doc)."""
        self.advance(t)
        if not (self.mission_running and speed_ms > 0):
            return
        cmd = auto.Command(0, auto.MAV_CMD_DO_CHANGE_SPEED, float(speed_type), float(speed_ms))
        self._start_mission(t, self.current_seq, first=cmd)

    def mission_changed(self, t: float) -> None:
        """A new mission was stored: execution (if any) stops; current goes back to 1."""
        self.advance(t)
        if self.mission_running:
            self.mission_running = False
            self._hold(self._raw_state(t)[0])
        self.current_seq = 1 if len(self._mission()) > 1 else 0

    def in_auto_armed(self) -> bool:
        return self.armed and self.custom_mode == MODE["AUTO"]

    # ---- the flight ----------------------------------------------------------------------
    def _hold(self, position: np.ndarray) -> None:
        self.motion = flight.Hold(position)
        self._next = 0
        self._why = ""
        self._rtl_seq = None

    def _epoch_ms(self) -> int:
        return int(round(self._utc_of(0.0) * 1000.0))

    def _fly(self, t: float, layout: flight.Layout, why: str, announce: bool) -> None:
        """Start the model on ``layout`` from where the vehicle is, now (a mission's RTL
        item, ``_rtl_seq``, is kept)."""
        here = self._raw_state(t)[0]
        self.motion = flight.fly(
            layout,
            here,
            not self.landed,
            t,
            self._epoch_ms(),
            self.param_table,
            self.params.liftoff_s,
            announce,
        )
        self._next = 0
        self._why = why
        self.advance(t)

    def _start_mission(self, t: float, seq: int, first: auto.Command | None = None) -> str | None:
        """AUTO from stored item ``seq``; the reason when ArduCopter refuses it."""
        layout = flight.mission_layout(self._mission(), seq, self.home)
        if self.landed and layout.rtl_seq is None and not flight.starts_with_takeoff(layout):
            return "Auto: Missing Takeoff Cmd"
        for cmd in layout.commands:
            if cmd.is_nav and cmd.command not in _FLOWN:
                self._text(
                    f"sitl: NAV command {cmd.command} (item {layout.stored_seq[cmd.seq]}) "
                    "is not flown",
                    mavlink.MAV_SEVERITY_WARNING,
                )
        if layout.cut:
            self._text("Mission: DO_JUMP loop cut", mavlink.MAV_SEVERITY_WARNING)
        if first is not None:
            layout = flight.prepend(layout, first)
        self.mission_running = True
        self._rtl_seq = layout.rtl_seq
        self._fly(t, layout, "mission", announce=True)
        return None

    def _start_land(self, t: float) -> None:
        if self.landed:
            self._hold(self._raw_state(t)[0])
            if self.armed:
                self._disarm(t)
            return
        self._fly(t, flight.land_commands(), "land", announce=False)

    def _start_rtl(self, t: float, why: str = "rtl") -> None:
        if self.landed:
            self._start_land(t)
            return
        self._fly(t, flight.rtl_commands(self._raw_state(t)[0], self.param_table), why, False)

    def _flight_ended(self, t: float) -> None:
        """The model's flight is over at ``t``: what the firmware does next."""
        why, end, rtl_seq = self._why, self.motion, self._rtl_seq
        assert isinstance(end, flight.ModelFlight)
        position = end.final_position()
        if why == "mission" and rtl_seq is not None and self.mission_running:
            # the mission's NAV_RETURN_TO_LAUNCH starts; on the ground it is over at once
            self._set_current(rtl_seq)
            if not self.landed:
                self._start_rtl(t, why="rtl-item")
                return
            why = "rtl-item"
        self._hold(position)
        if why == "rtl-item" and rtl_seq is not None and self.mission_running:
            self._reached(t, rtl_seq)
        if why in ("mission", "rtl-item") and self.mission_running:
            # AP_Mission::complete -> ModeAuto::exit_mission: loiter in the air, disarm landed
            self.mission_running = False
            self._text("Mission complete")
        if self.landed and self.armed and why != "takeoff":
            self._disarm(t)
