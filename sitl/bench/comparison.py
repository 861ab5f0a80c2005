"""``bench flights``' comparison page (``index.html``): per world and model, the flights'
outcomes as a bar (collisions first, in red) with the 95% interval of the success rate, and
each flight's seed linked to its own report."""

from __future__ import annotations

import html
import os
from collections import defaultdict
from pathlib import Path

from beesight.sitl.bench.outcomes import FlightOutcome

CSS = """body{font-family:system-ui,sans-serif;margin:1em 2em;color:#222}
table{border-collapse:collapse} td,th{border-bottom:1px solid #e4e4e4;padding:4px 8px;
font-size:13px;text-align:left;vertical-align:top} .bar{display:flex;width:220px;height:16px;
border-radius:3px;overflow:hidden;background:#eee} .bar span{display:block;height:100%}
.seeds a{display:inline-block;min-width:1.6em;text-align:center;margin:1px;border-radius:3px;
color:#fff;text-decoration:none;font-size:11px} .sub{color:#555;font-size:12px}
.total{font-size:1.2em;font-weight:600;padding:.5em 0}"""


def _column(r: dict) -> str:
    parts = [r["model"]]
    if r.get("flow", "lucas_kanade") != "lucas_kanade":
        parts.append(r["flow"])
    if r.get("autopilot", "ardupilot") != "ardupilot":
        parts.append(r["autopilot"])
    return " / ".join(parts)


def _bar(row: dict) -> str:
    n = row["flights"]
    spans = "".join(
        f'<span title="{row[o.value]} {o.words}" style="width:{100 * row[o.value] / n:.1f}%;'
        f'background:{o.colour}"></span>'
        for o in FlightOutcome
        if row[o.value]
    )
    counts = ", ".join(f"{row[o.value]} {o.words}" for o in FlightOutcome if row[o.value])
    return (
        f"<div class=bar>{spans}</div><div class=sub>{counts}; success {row['success_rate']:.0%}"
        f" (95% CI {row['success_95ci']})</div>"
    )


def write_comparison(path: Path, rows: list[dict], results: list[dict]):
    """``rows``: the summary (one per autopilot, world, model, flow); ``results``: each
    flight, with its ``outcome`` and ``report`` path (empty: no report written)."""
    flights = defaultdict(list)
    for r in results:
        o = FlightOutcome(r["outcome"])
        key = (r.get("autopilot", "ardupilot"), r["world"], r["model"], r["flow"])
        flights[key].append((r, o))
    columns = list(dict.fromkeys(_column(r) for r in rows))
    by_cell = {(r["world"], _column(r)): r for r in rows}
    worlds = list(dict.fromkeys(r["world"] for r in rows))
    body = []
    for world in worlds:
        cells = []
        for col in columns:
            row = by_cell.get((world, col))
            if row is None:
                cells.append("<td></td>")
                continue
            key = (row["autopilot"], row["world"], row["model"], row["flow"])
            seeds = []
            for r, o in sorted(flights[key], key=lambda x: x[0]["seed"]):
                label = f"seed {r['seed']}: {o.words}"
                if r.get("report"):
                    href = html.escape(os.path.relpath(r["report"], path.parent))
                    seeds.append(
                        f'<a href="{href}" title="{label}" style="background:{o.colour}">'
                        f"{r['seed']}</a>"
                    )
            cells.append(f"<td>{_bar(row)}<div class=seeds>{''.join(seeds)}</div></td>")
        body.append(f"<tr><th>{html.escape(world)}</th>{''.join(cells)}</tr>")
    n = sum(r["flights"] for r in rows)
    hits = sum(r["collision"] for r in rows)
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    legend = " ".join(
        f'<span style="color:{o.colour}">&#9632;</span> {o.words}' for o in FlightOutcome
    )
    colour = FlightOutcome.COLLISION.colour if hits else "#222"
    path.write_text(
        f"""<!doctype html><html lang=en><head><meta charset="utf-8">
<title>beesight bench flights</title><style>{CSS}</style></head><body>
<h1>beesight bench flights</h1>
<div id=verdict class=total style="color:{colour}">{n} flights, {hits} collision{"s" * (hits != 1)}
</div><p class=sub>{legend}. Each number is a seed: its flight's report.</p>
<table><tr><th>world</th>{head}</tr>{"".join(body)}</table></body></html>"""
    )
    return path
