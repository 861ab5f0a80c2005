"""``report.html``: one self-contained page per run (plotly's JavaScript embedded, images
inline), so it opens offline: the verdict, the map, the time series, the key frames, tables."""

from __future__ import annotations

import html
import math
from pathlib import Path

import plotly.io as pio
from plotly.offline import get_plotlyjs

from beesight.companion.report.data import RunData, load_run
from beesight.companion.report.figures import map_figure, timeline_figure
from beesight.companion.report.keyframes import key_frames
from beesight.companion.report.verdict import STATE_WHY, moments, verdict

REPORT_FILE = "report.html"

# key: (label, unit, decimals); a row shows only when its key is there
FLIGHT_ROWS = {
    "flight_time_s": ("flight time", "s", 1),
    "path_length_m": ("path length", "m", 1),
    "mean_speed_m_s": ("mean speed", "m/s", 2),
    "max_speed_m_s": ("top speed", "m/s", 2),
    "min_clearance_m": ("closest approach to anything", "m", 2),
    "progress_fraction": ("of the way to the goal", "%", 0),
    "centring_error_m": ("off the corridor's centre (mean)", "m", 2),
    "lateral_effort_m_s": ("sideways speed (mean)", "m/s", 2),
    "needless_sidesteps": ("sidesteps with nothing near", "", 0),
    "real_time_factor": ("simulated faster than real time", "x", 1),
}
COMPANION_ROWS = {
    "frames": ("frames processed", "", 0),
    "bad_frames": ("bad frames dropped", "", 0),
    "burst_frames": ("frames in a burst (buffer draining)", "", 0),
    "skipped_frames": ("frames skipped (duplicates)", "", 0),
    "frozen_frames": ("frames of a frozen camera", "", 0),
    "setpoints_sent": ("setpoints sent", "", 0),
    "latency_ms_median": ("frame to setpoint, median", "ms", 1),
    "latency_ms_p99": ("frame to setpoint, 99th percentile", "ms", 1),
    "process_ms_median": ("vision and control per frame, median", "ms", 2),
    "process_ms_p99": ("vision and control per frame, 99th percentile", "ms", 2),
    "cpu_ms_per_frame": ("process CPU per frame (all threads)", "ms", 1),
    "rss_mb_peak": ("peak memory", "MB", 0),
    "wall_s_total": ("wall time of the loop", "s", 1),
}
LINK_ROWS = {
    "rx_packets": ("MAVLink packets received", "", 0),
    "rx_lost": ("packets lost (sequence gaps)", "", 0),
    "rx_loss_percent": ("loss", "%", 2),
    "tx_packets": ("packets sent", "", 0),
    "setpoints": ("velocity setpoints sent", "", 0),
    "foreign": ("from other systems (ignored)", "", 0),
    "bad_data": ("unparsable", "", 0),
    "bad_signature": ("bad signature (refused)", "", 0),
    "autopilot_reboots": ("autopilot reboots seen", "", 0),
}
CONDITION_ROWS = {
    "start_offset_ne_m": ("start offset (N, E)", "m", 2),
    "start_yaw_offset_deg": ("start heading offset", "deg", 1),
    "noise_std_grey": ("camera noise (std)", "grey levels", 2),
    "exposure_gain": ("exposure gain", "x", 2),
    "gust_std_m_s": ("wind gusts (std)", "m/s", 2),
    "texture_seed_offset": ("texture seed", "", 0),
    "motion_delays_s": ("moving obstacles' start delays", "s", 1),
}
CSS = """body{font-family:system-ui,sans-serif;margin:0 auto;max-width:1200px;padding:1em 1.5em;
color:#222} h1{font-size:1.4em;margin:.2em 0} h2{font-size:1.1em;margin-top:1.6em;
border-bottom:1px solid #ddd} .verdict{color:#fff;padding:.7em 1em;border-radius:6px;
font-size:1.15em;font-weight:600} .sub{color:#555;font-size:.9em} table{border-collapse:collapse;
margin:.4em 1.5em .4em 0;display:inline-table;vertical-align:top} td,th{border-bottom:1px solid
#e4e4e4;padding:3px 10px;font-size:13px;text-align:left} td.v{text-align:right;
font-variant-numeric:tabular-nums} figure{display:inline-block;margin:6px;vertical-align:top}
figcaption{font-size:12px;color:#444} .cap{font-size:13px;color:#444;margin:.2em 0 .6em}
pre{background:#f6f6f6;padding:.6em;font-size:12px;max-height:18em;overflow:auto}"""


def _fmt(value, unit: str, decimals: int) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, list | tuple):
        if not value:
            return "-"
        return ", ".join(_fmt(v, "", decimals) for v in value) + (f" {unit}" if unit else "")
    if isinstance(value, float) and not math.isfinite(value):
        return "-"
    if unit == "%" and isinstance(value, float) and value <= 1.0 and decimals == 0:
        value = 100 * value
    number = isinstance(value, int | float)
    text = f"{value:,.{decimals}f}" if number else html.escape(str(value))
    return f"{text} {unit}".strip()


def _table(title: str, values: dict, rows: dict) -> str:
    body = "".join(
        f"<tr><td>{html.escape(label)}</td><td class=v>{_fmt(values[k], unit, d)}</td></tr>"
        for k, (label, unit, d) in rows.items()
        if k in values
    )
    return f"<table><tr><th colspan=2>{html.escape(title)}</th></tr>{body}</table>" if body else ""


def _states_table(summary: dict) -> str:
    states = summary.get("failsafe_frames") or {}
    body = "".join(
        f"<tr><td>{html.escape(STATE_WHY.get(k, k))} <span class=sub>({html.escape(k)})</span>"
        f"</td><td class=v>{v:,} frames</td></tr>"
        for k, v in states.items()
    )
    title = "the companion's state, frame by frame"
    return f"<table><tr><th colspan=2>{title}</th></tr>{body}</table>" if body else ""


def _compute_note(summary: dict) -> str:
    c = summary.get("compute_latency") or {}
    if c.get("mode") == "fixed":
        return f"compute latency charged as a fixed {c.get('charged_ms', 0):.0f} ms per frame"
    if c.get("mode") == "measured":
        return "compute latency as measured on this machine"
    return ""


def _legs_table(mission: dict | None) -> str:
    """A mission's legs: the target (local N, E), how each ended, where, how long."""
    if not mission or not mission.get("legs"):
        return ""
    head = (
        "<tr><th>leg</th><th>target N, E (m)</th><th>end</th><th>at N, E (m)</th>"
        "<th>time (s)</th><th>to go (m)</th><th>turns</th></tr>"
    )
    rows = []
    targets = mission.get("targets", [])
    for k, leg in enumerate(mission["legs"], 1):
        t = targets[k - 1] if k <= len(targets) else None
        target = f"{t['north_m']:.1f}, {t['east_m']:.1f}" if t else "-"
        n, e = leg["position_ne_m"]
        rows.append(
            f"<tr><td>{k}</td><td class=v>{target}</td><td>{html.escape(leg['end'])}</td>"
            f"<td class=v>{n:.1f}, {e:.1f}</td><td class=v>{leg['duration_s']:.1f}</td>"
            f"<td class=v>{_fmt(leg.get('to_go_m'), '', 2)}</td><td class=v>{leg['turns']}</td>"
            "</tr>"
        )
    return f"<h2>The mission's legs</h2><table>{head}{''.join(rows)}</table>"


def _title(run: RunData) -> tuple[str, str]:
    world = ((run.sitl or {}).get("world") or {}).get("name")
    where = {
        "lockstep": "lockstep SITL",
        "processes": "SITL, companion as its own process",
        "firmware": "real firmware in the loop",
        "board": "a board's flight (no truth)",
    }.get(run.kind, run.kind)
    title = f"{world}: {where}" if world else f"{run.path.name}: {where}"
    return title, str(run.path)


def _keyframes_html(run: RunData, ms) -> str:
    frames = key_frames(run.mcap, run.t_s, run.column("frame"), ms)
    if not frames:
        why = "no flight.mcap in the run folder" if run.mcap is None else "no frame logged"
        return f"<p class=sub>No camera frames: {why}.</p>"
    return "".join(
        f'<figure><img alt="{html.escape(k.moment.label)}" width=640 '
        f'src="data:image/jpeg;base64,{k.jpeg_base64}"><figcaption>{html.escape(k.moment.label)}'
        f" - t = {k.moment.t_s:.1f} s, frame {k.frame}</figcaption></figure>"
        for k in frames
    )


def render(run: RunData, plotly_js: str | None = None) -> str:
    """The page. ``plotly_js``: a script URL to load plotly from (a bench's many pages share
    one file); None embeds it (the page stands alone)."""
    ms = moments(run)
    v = verdict(run)
    title, path = _title(run)
    config = {"displaylogo": False, "responsive": True}
    figs = [
        pio.to_html(f, full_html=False, include_plotlyjs=False, config=config, div_id=div)
        for f, div in ((map_figure(run, ms), "map"), (timeline_figure(run, ms), "timeline"))
    ]
    script = (
        f"<script>{get_plotlyjs()}</script>"
        if plotly_js is None
        else f'<script src="{html.escape(plotly_js)}"></script>'
    )
    s, m = run.summary, run.metrics or {}
    tables = _table("the flight (SITL truth)", m, FLIGHT_ROWS) if m else ""
    tables += _table("the companion", s, COMPANION_ROWS)
    tables += _table("the MAVLink link", s.get("link") or {}, LINK_ROWS)
    tables += _states_table(s)
    tables += _table("the seed's conditions", s.get("conditions") or {}, CONDITION_ROWS)
    moments_rows = "".join(
        f"<tr><td class=v>{x.t_s:.1f} s</td><td>{html.escape(x.label)}</td></tr>" for x in ms
    )
    notes = [n for n in (_compute_note(s), "" if run.has_truth else "no truth") if n]
    files = sorted(p.relative_to(run.path).as_posix() for p in run.path.rglob("*") if p.is_file())
    return f"""<!doctype html><html lang=en><head><meta charset="utf-8">
<title>{html.escape(title)}</title><style>{CSS}</style>{script}</head><body>
<h1>{html.escape(title)}</h1><div class=sub>{html.escape(path)}</div>
<p id=verdict class=verdict style="background:{v.colour}">{html.escape(v.text)}</p>
<div class=sub>{html.escape("; ".join(notes))}</div>
<h2>Where it flew</h2><p class=cap>Top down: {"the world, " if run.sitl else ""}the path
coloured by speed, the mission's route and legs, holds, failsafes and the collision.</p>
{figs[0]}
<h2>What it saw and did</h2><p class=cap>One time axis: setpoints against the vehicle's
velocity, the L/M/R flow and its confidence, the fuzzy outputs, the control phase, the
companion's state and the autopilot's mode, frame-to-setpoint latency. Dotted lines: the
moments below.</p>{figs[1]}
{_legs_table(run.mission)}<h2>Key moments</h2><table>{moments_rows}</table>
<h2>The camera then</h2><p class=cap>The equalised frame the flow was measured on, the flow
(green tracked, red lost) and the L/M/R regions with their values (0-10).</p>
{_keyframes_html(run, ms)}
<h2>Figures</h2>{tables}
<h2>Files</h2><p class=cap>{html.escape(", ".join(files))}</p>
</body></html>"""


def write_report(run_dir: Path, plotly_js: str | None = None) -> Path:
    """Read ``run_dir`` and write its ``report.html`` there; returns the page's path."""
    run = load_run(Path(run_dir))
    out = run.path / REPORT_FILE
    out.write_text(render(run, plotly_js))
    return out
