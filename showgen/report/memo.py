"""The memo: a letter to the organisers, rendered from the summary dict alone.

``memo_blocks`` turns report.json's dict into a few kinds of blocks (headings, paragraphs,
lists, tables, figures); ``to_markdown`` and ``to_html`` print the same blocks. No number is
written into the text here: each one is a value of the summary passed through ``num``.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ._format import num
from .recommendation import describe_violation

VERDICT_WORDS = {
    "hold": "Hold the show",
    "hold_if": "Hold the show only on conditions",
    "do_not_hold": "Do not hold the show",
}
VERDICT_COLOURS = {"hold": "#1d7a3a", "hold_if": "#a86400", "do_not_hold": "#b3261e"}


@dataclass(frozen=True)
class FigureRef:
    """A figure or animation the memo shows: file name, title, caption."""

    name: str
    title: str
    caption: str


@dataclass(frozen=True)
class Block:
    kind: str  # "h1" | "h2" | "p" | "ul" | "table" | "figure" | "verdict"
    text: str = ""
    items: tuple[str, ...] = ()
    header: tuple[str, ...] = ()
    rows: tuple[tuple[str, ...], ...] = ()
    figure: FigureRef | None = None
    extra: dict = field(default_factory=dict)


def _range(pair: Sequence[float | None], d: int = 1) -> str:
    return f"{num(pair[0], d)} to {num(pair[1], d)}"


def memo_blocks(s: Mapping[str, Any], figures: Sequence[FigureRef]) -> list[Block]:
    """The memo's content, from summary ``s`` and the figures written beside it."""
    b: list[Block] = []
    rec = s["recommendation"]
    lim = s["limits"]
    air = s["airspace"]
    bat = s["battery"]
    flown = s["flown"]
    margin_flown = s["margins"]["flown"]
    names = ", ".join(f"'{d['name']}'" for d in s["displays"])

    b.append(Block("h1", f"Show memo: {s['show']}"))
    b.append(
        Block(
            "p",
            f"To the organisers. This is what the show '{s['show']}' needs and what it risks, "
            f"for a liftoff at {s['start_utc']} (UTC). Every figure below is a value of the "
            "report.json written with the missions.",
        )
    )

    b.append(Block("h2", "Recommendation"))
    b.append(Block("verdict", VERDICT_WORDS[rec["verdict"]], extra={"verdict": rec["verdict"]}))
    if rec["blockers"]:
        b.append(Block("p", "What stops it:"))
        b.append(Block("ul", items=tuple(rec["blockers"])))
    elif rec["conditions"]:
        b.append(Block("p", "Hold it only if:"))
        b.append(Block("ul", items=tuple(rec["conditions"])))
    else:
        b.append(Block("p", rec["headline"]))
    if rec["notes"]:
        b.append(Block("p", "Worth knowing:"))
        b.append(Block("ul", items=tuple(rec["notes"])))

    b.append(Block("h2", "The show at a glance"))
    la = s["launch"]
    size = air["size_m"]
    b.append(
        Block(
            "table",
            header=("", ""),
            rows=(
                (
                    "Drones",
                    f"{s['drone_count']} on {s['firmware']}, in {s['network_count']} "
                    "MAVLink networks",
                ),
                (
                    "Launch area",
                    f"{num(s['launch_area_m2'], 1)} m² ({la['rows']} × {la['cols']} "
                    f"slots, {num(la['spacing_m'], 2)} m apart)",
                ),
                (
                    "Air space",
                    f"{num(size['east_m'], 1)} m east–west × {num(size['north_m'], 1)} m "
                    f"north–south, up to {num(air['requested_m']['up_m'][1], 1)} m above ground "
                    f"({num(air['ceiling_amsl_m'], 1)} m above sea level), margins included",
                ),
                (
                    "Duration",
                    f"{num(s['duration_s'], 1)} s ({num(s['duration_min'], 1)} min), "
                    "liftoff to landing",
                ),
                ("Displays", names),
                (
                    "Closest approach",
                    f"{num(flown['min_separation_m'], 2)} m as flown "
                    f"(limit {num(lim['min_separation_m'], 2)} m)",
                ),
                (
                    "Battery",
                    f"{num(bat['margin_s'], 0)} s left of {num(bat['flight_time_s'], 0)} s "
                    f"({num(bat['margin_pct'], 1)} %)",
                ),
                ("Wind", _wind_glance(s)),
            ),
        )
    )

    b.append(Block("h2", "Where the show flies"))
    occ = air["occupied_m"]
    req = air["requested_m"]
    b.append(
        Block(
            "p",
            f"The drones stay within east {_range(occ['east_m'])} m, north "
            f"{_range(occ['north_m'])} m and up {_range(occ['up_m'])} m of the show origin "
            f"(latitude {num(s['site']['lat_deg'], 7)}, longitude {num(s['site']['lon_deg'], 7)}, "
            f"{num(s['site']['alt_amsl_m'], 1)} m above sea level), "
            f"{num(air['geofence_margin_m'], 1)} m inside the geofence and "
            f"{num(air['ceiling_margin_m'], 1)} m under the {num(lim['max_altitude_m'], 0)} m "
            f"ceiling. Ask for east {_range(req['east_m'])} m, north {_range(req['north_m'])} m, "
            f"from the ground up to {num(req['up_m'][1], 1)} m "
            f"({num(air['ceiling_amsl_m'], 1)} m above sea level): the show widened by "
            f"{num(air['margin_m'], 1)} m (what a drone covers in "
            f"{num(air['failsafe_reaction_s'], 0)} s at the top horizontal speed before a "
            "failsafe acts), but no further than the geofence and the ceiling, where the "
            "autopilots' fence stops a drone. Its corners:",
        )
    )
    b.append(
        Block(
            "ul",
            items=tuple(
                f"latitude {num(c['lat_deg'], 7)}, longitude {num(c['lon_deg'], 7)}"
                for c in air["corners_wgs84"]
            ),
        )
    )

    b.append(Block("h2", "How the drones are placed"))
    b.append(
        Block(
            "p",
            f"Each picture is traced by an edge operator; drones sit along the edges no closer "
            f"than {num(s['formation_spacing_m'], 2)} m, so that straight, synchronized moves "
            f"keep the {num(lim['min_separation_m'], 2)} m separation. One fleet of "
            f"{s['drone_count']} drones flies every display; drones a picture does not need are "
            "parked out of it with their lights off.",
        )
    )
    for d in s["displays"]:
        if "distance_m" in d:
            where = f"in a vertical plane facing an audience {num(d['distance_m'], 1)} m away"
        else:
            where = f"in a horizontal plane {num(d.get('altitude_m'), 1)} m up, seen from below"
        b.append(
            Block(
                "p",
                f"'{d['name']}': {d['point_count']} lit drones on the {d['operator']} edges "
                f"({d['operator_rule']}), {d['spare_count']} spare. The picture is "
                f"{num(d['extent_m'], 1)} m across {where}, for a "
                f"{num(d['viewing_angle_deg'], 0)}° viewing angle; closest pair "
                f"{num(d['min_pairwise_distance_m'], 2)} m; the edges hold at most "
                f"{d['capacity']} drones. What bounds its size: {d['binding_limit']}. "
                f"Held for {num(d['hold_s'], 0)} s.",
            )
        )
    ops = list(s["displays"][0]["edge_pixel_counts"]) if s["displays"] else []
    b.append(
        Block(
            "table",
            header=("Edge pixels", *ops, "chosen"),
            rows=tuple(
                (d["name"], *(str(d["edge_pixel_counts"][o]) for o in ops), d["operator"])
                for d in s["displays"]
            ),
        )
    )

    ap = s.get("autopilot")
    if ap:
        b.append(Block("h2", "How the autopilots fly it"))
        b.append(
            Block(
                "p",
                f"The timing rests on one model: {ap['model']}; {ap['note']}. Every move starts "
                f"at an absolute UTC second that the slowest autopilot reaches at least "
                f"{num(ap['delay_reserve_s'], 1)} s early. The parameters the model assumes are "
                "set on every drone at upload (params.parm):",
            )
        )
        b.append(
            Block(
                "table",
                header=("Parameter", "value"),
                rows=tuple((k, str(v)) for k, v in sorted(ap["params"].items())),
            )
        )
        if ap["spread"]:
            b.append(
                Block(
                    "p",
                    "The missions flown by every autopilot of the spread (liftoff 0-1.5 s after "
                    "spool-up, WPNAV_JERK 1-20 m/s³, ATC_INPUT_TC 0.15-0.25 s):",
                )
            )
            b.append(
                Block(
                    "table",
                    header=(
                        "Autopilot",
                        "closest pair (m)",
                        "NAV_DELAYs missed",
                        "least NAV_DELAY margin (s)",
                        "latest display (s)",
                        "off the plan (m)",
                    ),
                    rows=tuple(
                        (
                            c["corner"],
                            num(c["min_separation_m"], 2),
                            str(c["delays_missed"]),
                            num(c["least_delay_spare_s"], 2),
                            num(c["display_late_s"], 2),
                            num(c["max_deviation_m"], 2),
                        )
                        for c in ap["spread"]
                    ),
                )
            )

    b.append(Block("h2", "How they are assigned and flown"))
    ch = s["choreography"]
    b.append(
        Block(
            "p",
            f"For each transition the drones are assigned to their next places as an exact "
            f"assignment problem (objective: {ch['objective']}), then flown on paths from the "
            f"'{ch['planner']}' planner, timed so that no drone exceeds "
            f"{num(lim['max_speed_h_ms'], 1)} m/s across, {num(lim['max_speed_v_ms'], 1)} m/s up "
            f"or down, or {num(lim['max_accel_ms2'], 1)} m/s². Every drone carries one MAVLink "
            f"mission with absolute-time waits: at most {s['mission_items_max']} items of the "
            f"{s['mission_capacity_items']} the autopilot holds, {s['mission_items_total']} in all.",
        )
    )
    b.append(
        Block(
            "table",
            header=(
                "Transition",
                "planner",
                "objective",
                "assignment cost",
                "longest flight (m)",
                "starts (s)",
                "lasts (s)",
                "solved in (s)",
            ),
            rows=tuple(
                (
                    t["name"],
                    t["planner"],
                    t["objective"],
                    num(t["assignment_cost"], 1),
                    num(t["longest_flight_m"], 1),
                    num(t["t_start_s"], 0),
                    num(t["duration_s"], 1),
                    num(t["solve_s"], 3),
                )
                for t in s["transitions"]
            ),
        )
    )
    detail_items = []
    for t in s["transitions"]:
        facts = _scalar_facts(t.get("details") or {})
        if facts:
            detail_items.append(f"{t['name']}: {facts}")
    if detail_items:
        b.append(Block("p", "What each planner reported:"))
        b.append(Block("ul", items=tuple(detail_items)))

    b.append(Block("h2", "Safety"))
    pl = s
    mp = s["margins"]["planned"]
    rows = [
        ("Closest approach (m)", "min_separation_m", "separation_m", "separation_pct", 2),
        ("Top horizontal speed (m/s)", "max_speed_h_ms", "speed_h_ms", "speed_h_pct", 2),
        ("Top vertical speed (m/s)", "max_speed_v_ms", "speed_v_ms", "speed_v_pct", 2),
        ("Top acceleration (m/s²)", "max_accel_ms2", "accel_ms2", "accel_pct", 2),
        ("Highest point (m)", "max_altitude_m", "altitude_m", "altitude_pct", 1),
    ]
    b.append(
        Block(
            "table",
            header=("", "as planned", "as the missions fly it", "limit", "margin as flown"),
            rows=tuple(
                (
                    label,
                    num(pl[key], d),
                    num(flown[key], d),
                    num(lim[key], d),
                    f"{num(margin_flown[mkey], d)} ({num(margin_flown[pkey], 1)} %)",
                )
                for label, key, mkey, pkey, d in rows
            ),
        )
    )
    at = flown["min_separation_at"]
    b.append(
        Block(
            "p",
            f"The closest pair as flown is drones {at['drones'][0]} and {at['drones'][1]} at "
            f"t = {num(at['t_s'], 1)} s (as planned: {num(pl['min_separation_m'], 2)} m, margin "
            f"{num(mp['separation_m'], 2)} m). Separation is checked in continuous time between "
            "every pair of drones, on the paths as planned and on the paths the missions make "
            "the autopilots fly.",
        )
    )
    broken = False
    cap = s["violations_listed_max"]
    for where, part in (("as planned", s), ("as the missions fly it", flown)):
        if not part["violations"]:
            continue
        broken = True
        shown = part["violations"][:cap]
        head = f"Limits broken {where}: {part['violation_count']}"
        if part["violation_count"] > len(shown):
            head += f", the first {cap} listed (all in report.json)"
        b.append(Block("p", head + ":"))
        b.append(Block("ul", items=tuple(describe_violation(v) for v in shown)))
    if not broken:
        b.append(Block("p", "No limit is broken, as planned or as flown."))

    b.append(Block("h2", "Weather"))
    b.append(Block("p", _wind_text(s)))

    b.append(Block("h2", "Battery"))
    b.append(
        Block(
            "p",
            f"The show lasts {num(bat['duration_s'], 0)} s against a flight time of "
            f"{num(bat['flight_time_s'], 0)} s ({num(bat['flight_time_min'], 1)} min): "
            f"{num(bat['margin_s'], 0)} s ({num(bat['margin_min'], 1)} min, "
            f"{num(bat['margin_pct'], 1)} %) to spare. Keeping a {num(bat['reserve_pct'], 0)} % "
            f"reserve at landing needs packs good for {num(bat['required_flight_time_s'], 0)} s "
            f"({num(bat['required_flight_time_min'], 1)} min).",
        )
    )

    b.append(Block("h2", "Figures"))
    for f in figures:
        b.append(Block("figure", figure=f))

    b.append(Block("h2", "How long the build took"))
    b.append(
        Block(
            "table",
            header=("stage", "seconds"),
            rows=tuple((k, num(v, 2)) for k, v in s["stage_s"].items()),
        )
    )
    return b


def _wind_glance(s: Mapping[str, Any]) -> str:
    w = s["wind_figures"]
    if not w["available"]:
        return "not replayed"
    return (
        f"closest approach {num(w['min_separation_m']['min'], 2)} m at worst over {w['runs']} "
        f"replays in wind up to {num(w['max_force_ms2'], 2)} m/s²"
    )


def _wind_text(s: Mapping[str, Any]) -> str:
    w = s["wind_figures"]
    if not w["available"]:
        return "The show was not replayed in wind; its robustness to wind is not measured."
    sep = w["min_separation_m"]
    text = (
        f"The show was replayed {w['runs']} times in a random wind pushing each drone with up "
        f"to {num(w['max_force_ms2'], 2)} m/s² (gusts lasting about {num(w['gust_s'], 1)} s, "
        f"seed {w['seed']}). The closest approach was {num(sep['min'], 2)} m at worst and "
        f"{num(sep['median'], 2)} m in the median run; one run in twenty came closer than "
        f"{num(sep['p05'], 2)} m. {w['runs_below_limit']} of {w['runs']} runs went under the "
        f"{num(w['limit_m'], 2)} m limit"
    )
    worst = w.get("worst")
    if worst:
        text += (
            f" (worst: drones {worst['drones'][0]} and {worst['drones'][1]}, "
            f"{num(worst['distance_m'], 2)} m apart at t = {num(worst['t_s'], 1)} s)"
        )
    dev = w.get("max_deviation_m")
    if dev:
        text += (
            f". Drones drifted up to {num(dev['median'], 2)} m off the plan in the median run "
            f"and {num(dev['max'], 2)} m at most"
        )
    err = w.get("arrival_error_m")
    if err:
        text += (
            f"; they missed their marks by up to {num(err['median'], 2)} m in the median run "
            f"and {num(err['max'], 2)} m at most"
        )
    return text + "."


def _scalar_facts(details: Mapping[str, Any]) -> str:
    parts = []
    for k, v in details.items():
        if isinstance(v, bool):
            parts.append(f"{k} {'yes' if v else 'no'}")
        elif isinstance(v, int):
            parts.append(f"{k} {v}")
        elif isinstance(v, float):
            parts.append(f"{k} {num(v, 3)}")
        elif isinstance(v, str):
            parts.append(f"{k} {v}")
    return ", ".join(parts)


# ---------------------------------------------------------------- printing


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def to_markdown(blocks: Sequence[Block]) -> str:
    """memo.md: the blocks as Markdown (headings, paragraphs, lists, tables, figures)."""
    out: list[str] = []
    for blk in blocks:
        if blk.kind == "h1":
            out.append(f"# {blk.text}\n")
        elif blk.kind == "h2":
            out.append(f"## {blk.text}\n")
        elif blk.kind == "p":
            out.append(f"{blk.text}\n")
        elif blk.kind == "verdict":
            out.append(f"**{blk.text}.**\n")
        elif blk.kind == "ul":
            out.append("\n".join(f"- {i}" for i in blk.items) + "\n")
        elif blk.kind == "table":
            lines = [
                "| " + " | ".join(_md_cell(h) for h in blk.header) + " |",
                "|" + "|".join("---" for _ in blk.header) + "|",
            ]
            lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in blk.rows]
            out.append("\n".join(lines) + "\n")
        elif blk.kind == "figure" and blk.figure is not None:
            f = blk.figure
            out.append(f"### {f.title}\n\n![{f.title}]({f.name})\n\n{f.caption}\n")
    return "\n".join(out)


CSS = """
body { font-family: Georgia, 'Times New Roman', serif; max-width: 60em; margin: 2em auto;
       padding: 0 1em; color: #1b1b1b; line-height: 1.45; }
h1 { font-size: 1.8em; border-bottom: 2px solid #333; }
h2 { margin-top: 1.6em; border-bottom: 1px solid #bbb; }
table { border-collapse: collapse; margin: 0.8em 0; }
td, th { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #f0f0f0; }
.verdict { font-size: 1.4em; font-weight: bold; color: white; padding: 0.4em 0.8em;
           display: inline-block; border-radius: 4px; }
figure { margin: 1.2em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.92em; color: #444; }
"""


def to_html(blocks: Sequence[Block], files: Mapping[str, bytes], title: str) -> str:
    """A self-contained page: the same blocks, with every image embedded as base64."""
    e = html.escape
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{e(title)}</title><style>{CSS}</style></head><body>",
    ]
    for blk in blocks:
        if blk.kind in ("h1", "h2", "p"):
            out.append(f"<{blk.kind}>{e(blk.text)}</{blk.kind}>")
        elif blk.kind == "verdict":
            colour = VERDICT_COLOURS.get(blk.extra.get("verdict", ""), "#333")
            out.append(
                f'<p><span class="verdict" style="background:{colour}">{e(blk.text)}</span></p>'
            )
        elif blk.kind == "ul":
            out.append("<ul>" + "".join(f"<li>{e(i)}</li>" for i in blk.items) + "</ul>")
        elif blk.kind == "table":
            head = "".join(f"<th>{e(h)}</th>" for h in blk.header) if any(blk.header) else ""
            body = "".join(
                "<tr>" + "".join(f"<td>{e(c)}</td>" for c in row) + "</tr>" for row in blk.rows
            )
            out.append(f"<table>{'<tr>' + head + '</tr>' if head else ''}{body}</table>")
        elif blk.kind == "figure" and blk.figure is not None:
            f = blk.figure
            data = files.get(f.name)
            mime = "image/gif" if f.name.endswith(".gif") else "image/png"
            if data is not None:
                src = f"data:{mime};base64," + base64.b64encode(data).decode("ascii")
            else:  # too large to embed: the file sits beside the page
                src = e(f.name)
            out.append(
                f"<figure><figcaption><strong>{e(f.title)}</strong></figcaption>"
                f'<img src="{src}" alt="{e(f.title)}"><figcaption>{e(f.caption)}</figcaption>'
                "</figure>"
            )
    out.append("</body></html>")
    return "\n".join(out) + "\n"
