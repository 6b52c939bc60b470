"""ArduCopter-like flight logic of one fake vehicle: modes, arming, and the AUTO mission.

Pure logic on simulated time: ``advance(t)`` runs every event up to ``t`` at its exact time
(arrivals are computed in closed form by ``kinematics``), and queues the messages the
vehicle must send (MISSION_CURRENT, MISSION_ITEM_REACHED, STATUSTEXT) in ``outbox``.

Mission semantics (ArduCopter 4.x):
- seq 0 is home and is never flown; AUTO starts at the current item (1 after an upload).
- the DO commands between two NAV commands run when the first completes, right before the
  second starts (AP_Mission::advance_current_nav_cmd); DO_CHANGE_SPEED: p1 0/1 horizontal,
  2 climb, 3 descent, p2 m/s (-1 = no change); a leg in flight takes the new speed at once.
- NAV_WAYPOINT: fly there, then hold int(p1) whole seconds; MISSION_ITEM_REACHED when the
  hold ends. A waypoint with no hold followed by another waypoint is flown through (a
  "fast waypoint"): at each corner of such a run the speed is at most min(speeds) x the
  cosine of the turn, and it brakes in time to stop at the run's end. p2 > 0 is the
  acceptance radius (else
  ``wp_radius_m``); it matters when wind pushes the vehicle off its path.
- NAV_DELAY: p1 > 0 waits p1 seconds; otherwise waits until the UTC time of day p2:p3:p4
  (hh:mm:ss, -1 = any), as AP_RTC::get_time_utc computes it.
- NAV_TAKEOFF climbs vertically to z; NAV_LAND (optionally flies to x/y first) descends at
  ``speed_down`` to ``land_alt_low_m`` then at ``land_speed``, and disarms on touchdown; RTL
  climbs to ``rtl_alt_m`` if lower, flies home and lands.
- lat/lon of 0 mean "here", an altitude of 0 means "the current altitude".
- after the last item: disarm if landed, else hold position (ArduCopter: loiter).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pymap3d

from .geodesy import LocalGeodetic, local_models
from .kinematics import Hold, Leg, Limits, Motion, Wind
from .mavlink import mavlink
from .mission_server import Item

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

_NAV_LAST = mavlink.MAV_CMD_NAV_LAST
_CMD = mavlink
_RELATIVE_FRAMES = {
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}


@dataclass(frozen=True)
class VehicleParams:
    """Flight parameters, ArduCopter defaults (WPNAV_*, LAND_*, RTL_ALT), SI units."""

    limits: Limits = field(default_factory=Limits)
    wp_radius_m: float = 2.0
    land_speed: float = 0.5
    land_alt_low_m: float = 10.0
    rtl_alt_m: float = 15.0
    takeoff_alt_min_m: float = 1.0
    arm_in_auto: bool = False  # ArduCopter's AUTO_OPTIONS bit 0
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


@dataclass
class _Step:
    """The NAV command being executed and what ends it."""

    seq: int
    kind: str  # "takeoff" | "waypoint" | "hold" | "delay" | "land" | "rtl" | "loiter"
    end_s: float | None  # simulated time it completes (None: never by itself)
    phase: int = 0
    data: dict[str, Any] = field(default_factory=dict)


def ms_until_utc_time_of_day(now_utc_s: float, hour: int, minute: int, sec: int) -> float:
    """Milliseconds from ``now_utc_s`` until hh:mm:ss UTC, -1 fields free (AP_RTC rules)."""
    if hour != -1:
        largest = 4
    elif minute != -1:
        largest = 3
    elif sec != -1:
        largest = 2
    else:
        return 0.0
    day_ms = (now_utc_s % 86400.0) * 1000.0
    cur_ms = day_ms % 1000.0
    cur_sec = int(day_ms // 1000) % 60
    cur_min = int(day_ms // 60000) % 60
    cur_hour = int(day_ms // 3600000)
    total = 0.0 - cur_ms  # target ms = 0
    total += (sec - cur_sec) * 1000.0
    if largest == 2 and total < 0:
        return total + 60_000.0
    if largest >= 3:
        total += (minute - cur_min) * 60_000.0
    if largest == 3 and total < 0:
        return total + 3_600_000.0
    if largest >= 4:
        total += (hour - cur_hour) * 3_600_000.0
    if largest == 4 and total < 0:
        return total + 86_400_000.0
    return total


class Autopilot:
    """Modes, arming, battery and mission execution of one vehicle (simulated time)."""

    def __init__(
        self,
        home: tuple[float, float, float],
        params: VehicleParams,
        mission: Callable[[], Sequence[Item]],
        utc_of: Callable[[float], float],
        t_s: float = 0.0,
        geo: LocalGeodetic | None = None,
    ) -> None:
        self.home = home  # lat_deg, lon_deg, alt_amsl_m
        self.geo = geo if geo is not None else local_models(np.array([home]))[0]
        self.params = params
        self.limits = params.limits
        self._mission = mission
        self._utc_of = utc_of
        self.armed = False
        self.custom_mode = MODE["STABILIZE"]
        self.landed = True
        self.motion: Motion = Hold(np.zeros(3), t_s)
        self.t_s = t_s
        self.current_seq = 0
        self.mission_running = False
        self.step: _Step | None = None
        self.outbox: list[Any] = []
        self.events: list[tuple[float, int, int, tuple[float, ...]]] = []  # DO commands run
        self.reached: list[tuple[float, int]] = []  # (sim time, seq) of MISSION_ITEM_REACHED
        self._jumps: dict[int, int] = {}
        self._battery_used_mah = 0.0
        self._battery_t = t_s
        self.wind = (
            Wind(params.wind_max_accel_ms2, params.wind_seed)
            if params.wind_max_accel_ms2 > 0
            else None
        )

    # ---- geometry ------------------------------------------------------------------------
    def enu_of(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        e, n, _ = pymap3d.geodetic2enu(lat_deg, lon_deg, self.home[2], *self.home)
        return float(e), float(n)

    def target_of(self, item: Item, here: np.ndarray) -> np.ndarray:
        """The ENU point an item names (0 lat/lon = here, 0 altitude = current altitude)."""
        if item.x == 0 and item.y == 0:
            e, n = float(here[0]), float(here[1])
        else:
            e, n = self.enu_of(item.x * 1e-7, item.y * 1e-7)
        if item.z == 0:
            u = float(here[2])
        elif item.frame in _RELATIVE_FRAMES:
            u = float(item.z)
        else:
            u = float(item.z) - self.home[2]
        return np.array([e, n, u])

    # ---- state ---------------------------------------------------------------------------
    def _raw_state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self.motion.state(t)

    def snapshot(self, t: float) -> Snapshot:
        self.advance(t)
        pos, vel = self._raw_state(t)
        if self.wind is not None and not self.landed:
            pos = pos + self.wind.offset(t) * min(1.0, max(0.0, pos[2]) / 2.0)
        lat, lon, _ = self.geo.to_geodetic(float(pos[0]), float(pos[1]), float(pos[2]))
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
        return None if self.step is None else self.step.end_s

    def advance(self, t: float) -> None:
        """Run every event up to simulated time ``t``."""
        guard = 0
        while self.step is not None and self.step.end_s is not None and self.step.end_s <= t:
            guard += 1
            if guard > 10_000:
                raise RuntimeError("mission executor did not settle (a DO_JUMP loop?)")
            step = self.step
            te = step.end_s
            assert te is not None
            self._account_battery(te)
            self.t_s = te
            self._finish(step, te)
        self._account_battery(t)
        self.t_s = max(self.t_s, t)

    def _text(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        self.outbox.append(("STATUSTEXT", severity, text))

    def _set_current(self, seq: int) -> None:
        self.current_seq = seq
        self.outbox.append(("MISSION_CURRENT", seq))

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
            self._start_mission(t, self.current_seq)
        return None

    def disarm(self, t: float, force: bool = False) -> str | None:
        self.advance(t)
        if not self.armed:
            return None
        if not self.landed and not force:
            return "Disarm: vehicle is flying"
        self._disarm(t)
        if not self.landed:  # forced in the air: it falls (kept simple: it is on the ground)
            pos, _ = self._raw_state(t)
            pos[2] = 0.0
            self.motion = Hold(pos, t)
            self.landed = True
        return None

    def _disarm(self, t: float) -> None:
        self._account_battery(t)
        self.armed = False
        self.mission_running = False
        self.step = None
        pos, _ = self._raw_state(t)
        self.motion = Hold(pos, t)
        self._text("Disarming motors")

    def set_mode(self, t: float, mode: int) -> str | None:
        self.advance(t)
        if mode not in MODE_NAME:
            return f"Mode change to {mode} failed: unknown mode"
        if mode == MODE["AUTO"]:
            if len(self._mission()) <= 1:
                return "Mode change to AUTO failed: no mission"
            self.custom_mode = mode
            if self.armed:
                self._start_mission(t, self.current_seq)
            return None
        self.custom_mode = mode
        self.mission_running = False
        if mode == MODE["LAND"]:
            self._start_land(t, None, seq=-1)
        elif mode == MODE["RTL"]:
            self._start_rtl(t, seq=-1)
        else:
            self._hold_here(t)
        return None

    def mission_start(self, t: float, first: int = 0) -> str | None:
        """MAV_CMD_MISSION_START: switch to AUTO and run from ``first`` (0 = the start)."""
        self.advance(t)
        if len(self._mission()) <= 1:
            return "Mission start failed: no mission"
        self.custom_mode = MODE["AUTO"]
        if not self.armed:
            return "Mission start failed: not armed"
        self.current_seq = max(1, first)
        self._jumps.clear()
        self._start_mission(t, self.current_seq)
        return None

    def takeoff(self, t: float, alt_m: float) -> str | None:
        """NAV_TAKEOFF as a command (GUIDED): climb to ``alt_m`` above home."""
        self.advance(t)
        if not self.armed:
            return "Takeoff: not armed"
        if self.custom_mode != MODE["GUIDED"]:
            return "Takeoff: not in GUIDED"
        if not self.landed:
            return "Takeoff: already flying"
        self._start_takeoff(t, max(alt_m, self.params.takeoff_alt_min_m), seq=-1)
        return None

    def land(self, t: float) -> str | None:
        self.advance(t)
        self.custom_mode = MODE["LAND"]
        self.mission_running = False
        self._start_land(t, None, seq=-1)
        return None

    def rtl(self, t: float) -> str | None:
        self.advance(t)
        self.custom_mode = MODE["RTL"]
        self.mission_running = False
        self._start_rtl(t, seq=-1)
        return None

    def set_current(self, t: float, seq: int) -> str | None:
        self.advance(t)
        items = self._mission()
        if not 0 <= seq < len(items):
            return f"Set current: item {seq} out of range"
        seq = max(1, seq)
        if self.mission_running:
            self._start_mission(t, seq)
        else:
            self._set_current(seq)
        return None

    def mission_changed(self, t: float) -> None:
        """A new mission was stored: execution (if any) stops; current goes back to 1."""
        self.advance(t)
        if self.mission_running:
            self.mission_running = False
            self._hold_here(t)
        self._jumps.clear()
        self.current_seq = 1 if len(self._mission()) > 1 else 0

    def in_auto_armed(self) -> bool:
        return self.armed and self.custom_mode == MODE["AUTO"]

    # ---- mission execution ---------------------------------------------------------------
    def _hold_here(self, t: float) -> None:
        pos, _ = self._raw_state(t)
        if not self.landed:
            self.motion = self._stop_motion(t)
        else:
            self.motion = Hold(pos, t)
        self.step = None

    def _stop_motion(self, t: float) -> Motion:
        """Brake to a stop along the current direction of travel."""
        pos, vel = self._raw_state(t)
        speed = float(np.linalg.norm(vel))
        if speed < 1e-6:
            return Hold(pos, t)
        direction = vel / speed
        _, accel = self.limits.along(direction)
        stop = pos + direction * speed * speed / (2 * accel)
        return Leg(pos, stop, t, replace(self.limits), v0=speed)

    def _start_mission(self, t: float, seq: int) -> None:
        self.mission_running = True
        self._run_from(t, max(1, seq))

    def _run_from(self, t: float, seq: int) -> None:
        """Start NAV item ``seq`` (following DO_JUMPs) and the DO items after it."""
        items = self._mission()
        guard = 0
        while True:
            guard += 1
            if guard > 1000:
                self._text("Mission: DO_JUMP loop", mavlink.MAV_SEVERITY_WARNING)
                self._mission_done(t)
                return
            if seq >= len(items):
                self._mission_done(t)
                return
            item = items[seq]
            if item.command == _CMD.MAV_CMD_DO_JUMP:
                seq = self._jump(seq, item)
                continue
            if item.command >= _NAV_LAST:
                # the DO items between two NAV items run when the first completes, right
                # before the second starts (AP_Mission::advance_current_nav_cmd)
                self._do(t, seq, item)
                seq += 1
                continue
            break
        self._set_current(seq)
        self._start_nav(t, seq, items[seq])

    def _jump(self, seq: int, item: Item) -> int:
        target, repeat = int(item.param1), int(item.param2)
        done = self._jumps.get(seq, 0)
        if repeat < 0 or done < repeat:
            self._jumps[seq] = done + 1
            return max(1, target)
        return seq + 1

    def _mission_done(self, t: float) -> None:
        self.mission_running = False
        self.step = None
        self._text("Mission complete")
        if self.landed:
            if self.armed:
                self._disarm(t)
        else:
            self.motion = self._stop_motion(t)

    def _do(self, t: float, seq: int, item: Item) -> None:
        self.events.append(
            (t, seq, item.command, (item.param1, item.param2, item.param3, item.param4))
        )
        if item.command == _CMD.MAV_CMD_DO_CHANGE_SPEED:
            self._change_speed(t, int(item.param1), float(item.param2))

    def _change_speed(self, t: float, speed_type: int, speed: float) -> None:
        if not speed > 0:
            return
        if speed_type == 2:
            self.limits = replace(self.limits, speed_up=speed)
        elif speed_type == 3:
            self.limits = replace(self.limits, speed_down=speed)
        else:
            self.limits = replace(self.limits, speed_h=speed)
        # a leg in flight changes speed at once, as WPNAV_SPEED does
        step = self.step
        if step is not None and isinstance(self.motion, Leg) and self.motion.end_s > t:
            leg = self.motion
            pos, vel = self._raw_state(t)
            v0 = float(np.dot(vel, leg.direction))
            new = Leg(pos, leg.end, t, self.limits, v0=v0, v_end=step.data.get("v_end", 0.0))
            self.motion = new
            if step.kind in ("waypoint", "takeoff") and step.phase == 0:
                step.end_s = new.end_s

    def _start_nav(self, t: float, seq: int, item: Item) -> None:
        cmd = item.command
        pos, vel = self._raw_state(t)
        if cmd == _CMD.MAV_CMD_NAV_TAKEOFF:
            target = self.target_of(item, pos)
            self._start_takeoff(t, max(target[2], self.params.takeoff_alt_min_m), seq)
        elif cmd in (
            _CMD.MAV_CMD_NAV_WAYPOINT,
            _CMD.MAV_CMD_NAV_LOITER_TIME,
            _CMD.MAV_CMD_NAV_LOITER_UNLIM,
            _CMD.MAV_CMD_NAV_SPLINE_WAYPOINT,
        ):
            if self.landed:
                self._text("Auto: Missing Takeoff Cmd", mavlink.MAV_SEVERITY_WARNING)
                self._mission_done(t)
                return
            target = self.target_of(item, pos)
            hold = max(0, int(item.param1)) if cmd != _CMD.MAV_CMD_NAV_LOITER_UNLIM else -1
            radius = item.param2 if (cmd == _CMD.MAV_CMD_NAV_WAYPOINT and item.param2 > 0) else None
            v_end = (
                self._run_end_speed(seq, pos, target) if cmd == _CMD.MAV_CMD_NAV_WAYPOINT else 0.0
            )
            speed = float(np.linalg.norm(vel))
            v0 = 0.0
            delta = target - pos
            if speed > 1e-6 and float(np.dot(vel, delta)) > 0:
                v0 = speed  # through a corner: its speed already paid for the turn
            leg = Leg(pos, target, t, self.limits, v0=v0, v_end=v_end)
            self.motion = leg
            self.step = _Step(
                seq,
                "waypoint",
                leg.end_s,
                data={"hold": hold, "radius": radius, "target": target, "v_end": v_end},
            )
            self._settle_end(self.step)
        elif cmd == _CMD.MAV_CMD_NAV_DELAY:
            if item.param1 > 0:
                delay_s = float(item.param1)
            else:
                utc_now = self._utc_of(t)
                delay_s = (
                    ms_until_utc_time_of_day(
                        utc_now, int(item.param2), int(item.param3), int(item.param4)
                    )
                    / 1000.0
                )
            self._text(f"Delaying {int(delay_s)} sec")
            if self.landed:
                self.motion = Hold(pos, t)
            self.step = _Step(seq, "delay", t + delay_s)
        elif cmd == _CMD.MAV_CMD_NAV_LAND:
            xy = None
            if item.x != 0 or item.y != 0:
                xy = self.enu_of(item.x * 1e-7, item.y * 1e-7)
            self._start_land(t, xy, seq)
        elif cmd == _CMD.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self._start_rtl(t, seq)
        else:
            # a NAV command this model does not fly: skip it
            self.step = _Step(seq, "hold", t)

    def _run_after(self, seq: int) -> list[Item]:
        """The waypoints flown through after waypoint ``seq`` (its run), in order.

        A waypoint with no hold followed (past DO items) by another waypoint is flown
        through; the run ends at a waypoint with a hold or before any other NAV item."""
        items = self._mission()
        run: list[Item] = []
        cur = items[seq]
        j = seq + 1
        while cur.command == _CMD.MAV_CMD_NAV_WAYPOINT and int(cur.param1) <= 0:
            while j < len(items) and items[j].command >= _NAV_LAST:
                if items[j].command == _CMD.MAV_CMD_DO_JUMP:
                    return run
                j += 1
            if j >= len(items) or items[j].command != _CMD.MAV_CMD_NAV_WAYPOINT:
                return run
            cur = items[j]
            run.append(cur)
            j += 1
        return run

    def _run_end_speed(self, seq: int, pos: np.ndarray, target: np.ndarray) -> float:
        """Speed at waypoint ``seq``: limited by each corner of its run (the turn's cosine)
        and by braking in time to stop at the run's end (a backward pass over the run)."""
        run = self._run_after(seq)
        if not run:
            return 0.0
        points = [pos, target]
        for it in run:
            points.append(self.target_of(it, points[-1]))
        legs = [points[k + 1] - points[k] for k in range(len(points) - 1)]
        cap = 0.0  # speed at the run's last waypoint
        for k in range(len(legs) - 1, 0, -1):
            # corner at points[k] between legs[k-1] and legs[k]; cap is the speed at points[k+1]
            n_out = float(np.linalg.norm(legs[k]))
            if n_out < 1e-6:
                continue
            u_out = legs[k] / n_out
            v_out, a_out = self.limits.along(u_out)
            brake = math.sqrt(cap * cap + 2 * a_out * n_out)
            n_in = float(np.linalg.norm(legs[k - 1]))
            corner = 0.0
            if n_in > 1e-6:
                u_in = legs[k - 1] / n_in
                v_in, _ = self.limits.along(u_in)
                corner = min(v_in, v_out) * max(0.0, float(np.dot(u_in, u_out)))
            cap = min(corner, brake, v_out)
        return cap

    def _settle_end(self, step: _Step) -> None:
        """With wind, a waypoint is reached only once within its acceptance radius."""
        if self.wind is None or step.end_s is None:
            return
        radius = step.data.get("radius") or self.params.wp_radius_m
        t = step.end_s
        for _ in range(2000):
            if float(np.linalg.norm(self.wind.offset(t))) <= radius:
                break
            t += 0.05
        step.end_s = t

    def _start_takeoff(self, t: float, alt: float, seq: int) -> None:
        pos, _ = self._raw_state(t)
        self.landed = False
        target = np.array([pos[0], pos[1], alt])
        if pos[2] >= alt:
            self.motion = Hold(pos, t)
            self.step = _Step(seq, "takeoff", t)
            return
        leg = Leg(pos, target, t, self.limits)
        self.motion = leg
        self.step = _Step(seq, "takeoff", leg.end_s)
        self._text(f"Takeoff to {alt:.1f} m")

    def _start_land(self, t: float, xy: tuple[float, float] | None, seq: int) -> None:
        pos, _ = self._raw_state(t)
        if self.landed:
            self.motion = Hold(pos, t)
            self.step = _Step(seq, "land", t, phase=3)
            return
        step = _Step(seq, "land", None, phase=0, data={"xy": xy})
        self.step = step
        self._land_phase(t, step)

    def _land_phase(self, t: float, step: _Step) -> None:
        """Phases: 0 fly to xy at this altitude, 1 descend fast, 2 descend slowly, 3 landed."""
        pos, _ = self._raw_state(t)
        while True:
            if step.phase == 0:
                xy = step.data.get("xy")
                if xy is not None and math.hypot(xy[0] - pos[0], xy[1] - pos[1]) > 0.01:
                    self.motion = self._leg_from_here(t, np.array([xy[0], xy[1], pos[2]]))
                    step.end_s = self.motion.end_s
                    return
                step.phase = 1
            if step.phase == 1:
                low = self.params.land_alt_low_m
                if pos[2] > low + 0.01:
                    self.motion = Leg(pos, np.array([pos[0], pos[1], low]), t, self.limits)
                    step.end_s = self.motion.end_s
                    return
                step.phase = 2
            if step.phase == 2:
                if pos[2] > 0.0:
                    slow = replace(self.limits, speed_down=self.params.land_speed)
                    self.motion = Leg(pos, np.array([pos[0], pos[1], 0.0]), t, slow)
                    step.end_s = self.motion.end_s
                    return
                step.phase = 3
            # phase 3: on the ground; _finish takes it from here (touchdown)
            pos[2] = 0.0
            self.motion = Hold(pos, t)
            step.end_s = t
            return

    def _leg_from_here(self, t: float, target: np.ndarray) -> Leg:
        pos, vel = self._raw_state(t)
        delta = target - pos
        n = float(np.linalg.norm(delta))
        v0 = max(0.0, float(np.dot(vel, delta / n))) if n > 1e-9 else 0.0
        return Leg(pos, target, t, self.limits, v0=v0)

    def _start_rtl(self, t: float, seq: int) -> None:
        pos, _ = self._raw_state(t)
        if self.landed:
            self._start_land(t, None, seq)
            return
        step = _Step(seq, "rtl", None, phase=0)
        self.step = step
        self._rtl_phase(t, step)

    def _rtl_phase(self, t: float, step: _Step) -> None:
        pos, _ = self._raw_state(t)
        if step.phase == 0:
            if pos[2] < self.params.rtl_alt_m - 0.01:
                self.motion = self._leg_from_here(
                    t, np.array([pos[0], pos[1], self.params.rtl_alt_m])
                )
                step.end_s = self.motion.end_s
                return
            step.phase = 1
        if step.phase == 1:
            if math.hypot(pos[0], pos[1]) > 0.01:
                self.motion = self._leg_from_here(t, np.array([0.0, 0.0, pos[2]]))
                step.end_s = self.motion.end_s
                return
            step.phase = 2
        if step.phase == 2:
            # the landing of RTL: the land phases from "descend fast" on
            step.kind = "land"
            step.phase = 1
            self._land_phase(t, step)

    def _finish(self, step: _Step, t: float) -> None:
        """``step`` reached its end time ``t``: move on."""
        if step.kind == "waypoint" and step.phase == 0 and step.data["hold"] != 0:
            hold = step.data["hold"]
            step.phase = 1
            step.end_s = None if hold < 0 else t + hold
            return
        if step.kind == "land":
            if step.phase < 3:
                step.phase += 1
                self._land_phase(t, step)
                return
            self._touchdown(t, step)
            return
        if step.kind == "rtl":
            step.phase += 1
            self._rtl_phase(t, step)
            return
        self._complete(step, t)

    def _touchdown(self, t: float, step: _Step) -> None:
        """Landed: the mission (if it was landing) is over, and the motors disarm."""
        self.step = None
        self.landed = True
        if step.seq >= 0 and self.mission_running:
            self._reached(t, step.seq)
            self.mission_running = False
            self._text("Mission complete")
        if self.armed:
            self._disarm(t)

    def _reached(self, t: float, seq: int) -> None:
        self.reached.append((t, seq))
        self.outbox.append(("MISSION_ITEM_REACHED", seq))

    def _complete(self, step: _Step, t: float) -> None:
        self.step = None
        if step.seq < 0 or not self.mission_running:
            return
        self._reached(t, step.seq)
        self._run_from(t, step.seq + 1)
