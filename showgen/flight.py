"""Mission items flown by the one model of ArduCopter (``showgen.autopilot``).

Each item stored as ArduPilot stores it (``files.canonical``), turned into the model's
commands in ArduPilot's own local frame around the drone's home, flown, and the flights
put back in the show frame. Its own module, not ``autopilot``'s (which imports only numpy,
the standard library and itself: sitl flies with it) nor ``mission``'s (the builder): the
rehearsal flies a built folder's mission files here without importing the builder.
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Sequence

import numpy as np

from .autopilot import auto, location
from .autopilot.params import NOMINAL_LIFTOFF_S, CopterParams, Corner
from .config import Site
from .errors import ShowgenError
from .files import canonical, geodesy
from .files.mavcmd import MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT
from .model import MissionItem

#: AUTO is entered (armed on the ground) this long before liftoff in the model; the first
#: NAV_DELAY waits the rest (its absolute time is what matters, not this lead).
MISSION_START_S = -30.0


def epoch_ms(utc: dt.datetime) -> int:
    """``utc`` as the model's clock: whole milliseconds of the Unix epoch."""
    return int(round(utc.timestamp() * 1000.0))


def commands_of(
    missions: Sequence[Sequence[MissionItem]], first_drone: int = 1
) -> list[list[auto.Command]]:
    """Every drone's stored commands (ArduPilot canonical form), drone ``first_drone + i``
    flying ``missions[i]``, locations in ArduPilot's own local frame around the drone's home
    (``autopilot.location``: metres east, north, up)."""
    out: list[list[auto.Command]] = []
    for i, items in enumerate(missions):
        stored = [canonical.canonical_item(it, "ardupilot").item for it in items]
        home = stored[0] if stored and stored[0].seq == 0 else None
        if home is None:
            raise ShowgenError(f"drone {first_drone + i}: the mission has no home item (seq 0)")
        xs = np.array([it.x for it in stored], dtype=np.int64)
        ys = np.array([it.y for it in stored], dtype=np.int64)
        east, north = location.en_from_origin(xs, ys, home.x, home.y)
        cmds = []
        for k, it in enumerate(stored):
            pos = (math.nan, math.nan, math.nan)
            if (
                it.seq > 0
                and it.frame in (MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT)
                and not (it.x == 0 and it.y == 0)
            ):
                z = it.z - home.z if it.frame == MAV_FRAME_GLOBAL else it.z
                pos = (float(east[k]), float(north[k]), math.nan if it.z == 0 else float(z))
            cmds.append(
                auto.Command(it.seq, it.command, it.param1, it.param2, it.param3, it.param4, pos)
            )
        out.append(cmds)
    return out


def to_show_frame(site: Site, homes_m: np.ndarray, positions_ap: np.ndarray) -> np.ndarray:
    """(N, K, 3) show-frame positions of (N, K, 3) positions in each drone's ArduPilot
    frame around its home (``geodesy.ardupilot_frame_scale``)."""
    homes = np.asarray(homes_m, dtype=np.float64).reshape(-1, 3)
    scale = geodesy.ardupilot_frame_scale(site, homes)
    return homes[:, None, :] + positions_ap * scale[:, None, :]


def positions(
    site: Site, homes_m: np.ndarray, flights: Sequence[auto.Flight], t_s: np.ndarray
) -> np.ndarray:
    """(N, K, 3) show-frame positions of the flights at times ``t_s`` (K,), drone i flown
    in its own ArduPilot frame around ``homes_m[i]``."""
    return to_show_frame(site, homes_m, auto.positions_at(flights, t_s))


def fly_items(
    site: Site,
    start_utc: dt.datetime,
    items: Sequence[Sequence[MissionItem]],
    homes_m: np.ndarray,
    t_s: np.ndarray,
    params: CopterParams,
) -> np.ndarray:
    """(N, K, 3) where the nominal autopilot with ``params`` flies missions given as items
    (read from the mission files, say), drone i from its launch slot ``homes_m[i]``; t = 0
    is ``start_utc``."""
    flights = auto.fly_missions(
        commands_of(items),
        np.zeros((len(items), 3)),
        Corner("nominal", params, NOMINAL_LIFTOFF_S),
        MISSION_START_S,
        epoch_ms(start_utc),
    )
    return positions(site, homes_m, flights, t_s)
