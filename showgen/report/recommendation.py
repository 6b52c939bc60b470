"""The recommendation: the verdict that follows from report.json's numbers, in sentences.

``recommend`` reads only the summary dict (``summary.summarize``) and quotes only its values
(through ``num``), so every number in a sentence is a number report.json holds;
``describe_violation`` puts one violation into words for it and for the memo.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ._format import num

# A margin thinner than this share of a limit is worth a sentence, not a veto.
THIN_MARGIN_PCT = 10.0
# Missions fuller than this share of the autopilot's capacity leave no room for edits.
MISSION_FULL_PCT = 90.0

VERDICT_HOLD = "hold"
VERDICT_HOLD_IF = "hold_if"
VERDICT_DO_NOT_HOLD = "do_not_hold"

VIOLATION_UNITS = {
    "separation": "m",
    "speed_h": "m/s",
    "speed_v": "m/s",
    "accel": "m/s²",
    "altitude": "m",
    "geofence": "m",
}


def describe_violation(v: Mapping[str, Any]) -> str:
    """One violation in words, quoting only its own fields."""
    who = v["drones"]
    ids = " and ".join(str(d) for d in who)
    when = f"at t = {num(v['t_s'], 1)} s"
    kind = v["kind"]
    if kind == "separation" and len(who) == 2:
        return (
            f"drones {ids} come {num(v['value'], 2)} m apart {when} (limit {num(v['limit'], 2)} m)"
        )
    if kind == "geofence":
        return f"drone {ids} is {num(v['value'], 2)} m outside the geofence {when}"
    unit = VIOLATION_UNITS.get(kind)
    if unit is None:  # a kind this report does not know: the validator's own words
        return v["message"]
    what = {
        "speed_h": "flies at",
        "speed_v": "climbs or sinks at",
        "accel": "accelerates at",
        "altitude": "is at",
    }.get(kind, f"{kind}")
    subject = f"drone{'s' if len(who) > 1 else ''} {ids}" if who else "the show"
    return (
        f"{subject} {what} {num(v['value'], 2)} {unit} {when} (limit {num(v['limit'], 2)} {unit})"
    )


def recommend(s: Mapping[str, Any]) -> dict:
    """The verdict that follows from the numbers of summary ``s``: blockers, conditions, notes.

    Every sentence quotes only values of ``s`` (through ``num``), so the memo's test holds.
    """
    lim = s["limits"]
    blockers: list[str] = []
    conditions: list[str] = []
    notes: list[str] = []

    for label, part in (("as planned", s), ("as the missions fly it", s["flown"])):
        viol = part["violations"]
        if viol:
            seps = [v for v in viol if v["kind"] == "separation" and v["value"] is not None]
            worst = min(seps, key=lambda v: v["value"]) if seps else viol[0]
            count = part["violation_count"]
            blockers.append(
                f"{count} {'limit is' if count == 1 else 'limits are'} broken {label}; "
                f"the worst: {describe_violation(worst)}"
            )

    ap = s.get("autopilot", {})
    for c in ap.get("spread", []):
        why = []
        if c["min_separation_m"] is not None and c["min_separation_m"] < lim["min_separation_m"]:
            why.append(f"drones come {num(c['min_separation_m'], 2)} m apart")
        if c["delays_missed"]:
            why.append(
                f"{c['delays_missed']} absolute NAV_DELAYs are reached late (each waits a day)"
            )
        if c["display_late_s"] is not None and c["display_late_s"] > ap["display_late_max_s"]:
            why.append(f"a display is reached {num(c['display_late_s'], 2)} s late")
        if why:
            blockers.append(f"an autopilot with {c['corner']}: " + "; ".join(why))
    if ap and not ap.get("verified", True):
        notes.append(ap["note"])

    bat = s["battery"]
    if bat["margin_s"] is not None and bat["margin_s"] < 0:
        blockers.append(
            f"the show lasts {num(bat['duration_s'], 0)} s, longer than the "
            f"{num(bat['flight_time_s'], 0)} s flight time (short by {num(-bat['margin_s'], 0)} s): "
            f"shorten the holds, or fly packs good for {num(bat['required_flight_time_s'], 0)} s"
        )
    elif bat["margin_pct"] is not None and bat["margin_pct"] < bat["reserve_pct"]:
        conditions.append(
            f"the packs are good for at least {num(bat['required_flight_time_s'], 0)} s "
            f"(the show lasts {num(bat['duration_s'], 0)} s; with the "
            f"{num(bat['flight_time_s'], 0)} s set, only {num(bat['margin_pct'], 1)} % is left, "
            f"under the {num(bat['reserve_pct'], 0)} % reserve)"
        )

    air = s["airspace"]
    if air["geofence_margin_m"] is not None and air["geofence_margin_m"] < 0:
        blockers.append(f"the show leaves the geofence by {num(-air['geofence_margin_m'], 1)} m")
    if air["ceiling_margin_m"] is not None and air["ceiling_margin_m"] < 0:
        blockers.append(
            f"the show climbs {num(-air['ceiling_margin_m'], 1)} m above the "
            f"{num(lim['max_altitude_m'], 0)} m ceiling"
        )

    cap = s["mission_capacity_items"]
    if s["mission_items_max"] > cap:
        blockers.append(
            f"a mission holds {s['mission_items_max']} items, more than the autopilot's {cap}"
        )
    elif s["mission_items_max"] > cap * MISSION_FULL_PCT / 100.0:
        notes.append(
            f"the fullest mission holds {s['mission_items_max']} of {cap} items: "
            "little room for last-minute edits"
        )

    w = s["wind_figures"]
    if w["available"]:
        sep = w["min_separation_m"]
        below = w["runs_below_limit"] or 0
        if sep["median"] is not None and sep["median"] < lim["min_separation_m"]:
            blockers.append(
                f"in wind up to {num(w['max_force_ms2'], 2)} m/s² the typical run keeps only "
                f"{num(sep['median'], 2)} m between drones, under the "
                f"{num(lim['min_separation_m'], 2)} m limit ({below} of {w['runs']} runs below it): "
                "widen formation.spacing_m, or fly only in calmer air and replay at that bound"
            )
        elif below > 0:
            conditions.append(
                f"the wind stays well under the {num(w['max_force_ms2'], 2)} m/s² replayed: at "
                f"that bound {below} of {w['runs']} runs came as close as {num(sep['min'], 2)} m, "
                f"under the {num(lim['min_separation_m'], 2)} m limit"
            )
    else:
        notes.append("no wind replay ran: the show's robustness to wind is not measured")

    m = s["margins"]["flown"]
    if not s["flown"]["violations"] and m["separation_pct"] is not None:
        if 0 <= m["separation_pct"] < THIN_MARGIN_PCT:
            notes.append(
                f"the separation margin is thin: {num(s['flown']['min_separation_m'], 2)} m "
                f"against a {num(lim['min_separation_m'], 2)} m limit ({num(m['separation_pct'], 1)} %)"
            )
        for key, what, unit in (
            ("speed_h", "horizontal speed", "m/s"),
            ("speed_v", "vertical speed", "m/s"),
            ("accel", "acceleration", "m/s²"),
        ):
            pct = m[f"{key}_pct"]
            if pct is not None and 0 <= pct < THIN_MARGIN_PCT:
                value_key = "max_accel_ms2" if key == "accel" else f"max_{key}_ms"
                if pct < 0.05:
                    notes.append(
                        f"the {what} runs at its limit ({num(s['flown'][value_key], 2)} of "
                        f"{num(lim[value_key], 2)} {unit}): the timing uses the whole allowance, "
                        "so the autopilots' own limits must be set no lower"
                    )
                else:
                    notes.append(
                        f"the {what} comes within {num(pct, 1)} % of its limit "
                        f"({num(s['flown'][value_key], 2)} of {num(lim[value_key], 2)} {unit})"
                    )

    if blockers:
        verdict = VERDICT_DO_NOT_HOLD
        headline = "Do not hold the show: " + "; ".join(blockers) + "."
    elif conditions:
        verdict = VERDICT_HOLD_IF
        headline = "Hold the show only if " + "; and ".join(conditions) + "."
    else:
        verdict = VERDICT_HOLD
        headline = (
            f"Hold the show: every limit holds with margin, as planned and as flown, and in "
            f"all {w['runs']} wind replays."
            if w["available"]
            else "Hold the show: every limit holds with margin, as planned and as flown."
        )
    return {
        "verdict": verdict,
        "headline": headline,
        "blockers": blockers,
        "conditions": conditions,
        "notes": notes,
    }
