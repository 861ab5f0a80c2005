"""The report's interactive figures (plotly): the top-down map and the stacked time series on
one shared time axis, in the manner of PX4 Flight Review."""

from __future__ import annotations

import math

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from beesight.companion.loop.map_log import replay
from beesight.companion.report.data import RunData
from beesight.companion.report.verdict import Moment, collision
from beesight.control.obstacle_map import CELL_M, HALF_CELLS

MOMENT_COLOURS = {
    "start": "#2c7a2c",
    "evasion": "#1f77b4",
    "hold": "#d98c00",
    "failsafe": "#b3261e",
    "mode": "#7b3294",
    "collision": "#e00000",
    "goal": "#1b7f3b",
    "end": "#555555",
}
REGION_COLOURS = {"left": "#1f77b4", "middle": "#2ca02c", "right": "#d62728"}


def _circle(n: float, e: float, r: float, k: int = 32) -> tuple[list, list]:
    a = np.linspace(0, 2 * math.pi, k)
    return list(e + r * np.sin(a)), list(n + r * np.cos(a))


def _world_traces(world: dict) -> list[go.Scatter]:
    out = []
    for b in world.get("boxes", []):
        ne = b["corners_ne_m"] + b["corners_ne_m"][:1]
        out.append(
            go.Scatter(
                x=[p[1] for p in ne],
                y=[p[0] for p in ne],
                fill="toself",
                mode="lines",
                line={"color": "#333", "width": 0.6},
                fillcolor=b["color"],
                opacity=0.35 if b["moving"] else 0.6,
                name=b["label"] or "wall",
                hoverinfo="name",
                showlegend=False,
            )
        )
    for c in world.get("cylinders", []):
        x, y = _circle(*c["center_ne_m"], c["radius_m"])
        out.append(
            go.Scatter(
                x=x,
                y=y,
                fill="toself",
                mode="lines",
                line={"color": "#333", "width": 0.6},
                fillcolor=c["color"],
                name=c["label"] or "pillar",
                hoverinfo="name",
                showlegend=False,
            )
        )
    goal = world.get("goal")
    if goal and "gate_ne_m" in goal:
        (n1, e1), (n2, e2) = goal["gate_ne_m"]
        out.append(
            go.Scatter(
                x=[e1, e2],
                y=[n1, n2],
                mode="lines",
                name="goal (finish line)",
                line={"color": "#d62728", "dash": "dash", "width": 2},
            )
        )
    elif goal:
        x, y = _circle(*goal["center_ne_m"], goal["radius_m"])
        out.append(
            go.Scatter(
                x=x,
                y=y,
                mode="lines",
                name="goal",
                line={"color": "#d62728", "dash": "dash", "width": 2},
            )
        )
    return out


def path_ne_m(run: RunData) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """(north, east, speed, what) of the path drawn: the SITL's truth in the world, else the
    autopilot's local position as the companion logged it (in the world when the origin is
    known)."""
    if run.truth is not None and "north_m" in run.truth:
        tr = run.truth
        speed = np.hypot(tr["vn_m_s"], tr["ve_m_s"])
        return tr["north_m"], tr["east_m"], speed, "truth (SITL)"
    n, e = run.column("north_m"), run.column("east_m")
    o = run.origin_ne_m or (0.0, 0.0)
    speed = np.hypot(run.column("vn_m_s"), run.column("ve_m_s"))
    return n + o[0], e + o[1], speed, "autopilot's local position"


def _obstacle_map(fig: go.Figure, run: RunData) -> None:
    """The companion's obstacle map as it ended (map.npz): seen, lanes, occupied."""
    final, origin = None, (0.0, 0.0)
    for row, state in replay(run.map_npz):
        final, origin = state, (row["origin_n_m"], row["origin_e_m"])
    if final is None:
        return
    o = run.origin_ne_m or (0.0, 0.0)
    z = np.full(final.shape, np.nan)
    z[(final & 1) > 0] = 0.0
    z[(final & 4) > 0] = 1.0
    z[(final & 2) > 0] = 2.0
    axis = (np.arange(final.shape[0]) - HALF_CELLS + 0.5) * CELL_M
    fig.add_trace(
        go.Heatmap(
            x=axis + origin[1] + o[1],
            y=axis + origin[0] + o[0],
            z=z,
            zmin=0,
            zmax=2,
            colorscale=[[0, "#f4f4f4"], [0.5, "#ffa64d"], [1, "#111111"]],
            showscale=False,
            opacity=0.75,
            name="obstacle map: white seen, orange lanes, black occupied",
            showlegend=True,
            hoverinfo="skip",
        )
    )


def map_figure(run: RunData, moments: list[Moment]) -> go.Figure:
    fig = go.Figure()
    world = (run.sitl or {}).get("world")
    if run.map_npz is not None:
        _obstacle_map(fig, run)
    if world:
        for tr in _world_traces(world):
            fig.add_trace(tr)
    n, e, speed, what = path_ne_m(run)
    fig.add_trace(
        go.Scatter(
            x=e,
            y=n,
            mode="markers",
            marker={
                "color": speed,
                "colorscale": "Viridis",
                "size": 4,
                "colorbar": {"title": "speed m/s", "len": 0.6},
            },
            name=f"path: {what}",
            hovertemplate="N %{y:.2f} m, E %{x:.2f} m<br>%{marker.color:.2f} m/s",
        )
    )
    _route(fig, run)
    o = run.origin_ne_m or (0.0, 0.0)
    t = run.t_s
    ln, le = run.column("north_m"), run.column("east_m")
    for m in moments:
        if m.kind not in ("hold", "failsafe", "evasion") or len(t) == 0:
            continue
        i = int(np.clip(np.searchsorted(t, m.t_s), 0, len(t) - 1))
        if math.isfinite(ln[i]):
            fig.add_trace(
                go.Scatter(
                    x=[le[i] + o[1]],
                    y=[ln[i] + o[0]],
                    mode="markers+text",
                    marker={"symbol": "diamond", "size": 10, "color": MOMENT_COLOURS[m.kind]},
                    text=[m.label],
                    textposition="top right",
                    name=m.label,
                )
            )
    _, with_, where = collision(run)
    if where is not None:
        fig.add_trace(
            go.Scatter(
                x=[where[1]],
                y=[where[0]],
                mode="markers",
                marker={"symbol": "x", "size": 16, "color": "#e00000", "line": {"width": 3}},
                name=f"collision ({with_})",
            )
        )
    ns, es = [*n[np.isfinite(n)]], [*e[np.isfinite(e)]]
    for b in (world or {}).get("boxes", []):
        ns += [c[0] for c in b["corners_ne_m"]]
        es += [c[1] for c in b["corners_ne_m"]]
    if ns:  # what there is to see, with a margin, within the world's extent
        (nmin, nmax), (emin, emax) = (world or {}).get("extent_ne_m", ((-1e9, 1e9),) * 2)
        fig.update_xaxes(range=[max(emin, min(es) - 2), min(emax, max(es) + 2)])
        fig.update_yaxes(range=[max(nmin, min(ns) - 2), min(nmax, max(ns) + 2)])
    fig.update_yaxes(scaleanchor="x", scaleratio=1, title="north (m)")
    fig.update_xaxes(title="east (m)")
    fig.update_layout(
        height=620, margin={"l": 50, "r": 10, "t": 30, "b": 40}, legend={"font": {"size": 10}}
    )
    return fig


def _route(fig: go.Figure, run: RunData) -> None:
    """A mission's route (targets in the local frame) and where each leg ended."""
    if run.mission is None or not run.mission.get("targets"):
        return
    on, oe = run.mission.get("origin_ne_m", (0.0, 0.0))
    targets = run.mission["targets"]
    fig.add_trace(
        go.Scatter(
            x=[oe] + [oe + t["east_m"] for t in targets],
            y=[on] + [on + t["north_m"] for t in targets],
            mode="lines+markers+text",
            line={"dash": "dash", "color": "#ff7f0e"},
            text=[""] + [str(k) for k in range(1, len(targets) + 1)],
            textposition="top left",
            name="route",
        )
    )
    legs = run.mission.get("legs", [])
    if legs:
        fig.add_trace(
            go.Scatter(
                x=[oe + leg["position_ne_m"][1] for leg in legs],
                y=[on + leg["position_ne_m"][0] for leg in legs],
                mode="markers",
                marker={"symbol": "square-open", "size": 10, "color": "#ff7f0e"},
                text=[leg["end"] for leg in legs],
                name="legs' ends",
            )
        )


def _band(fig: go.Figure, row: int, t: np.ndarray, values: np.ndarray, name: str) -> None:
    """A categorical series as a band of squares, one row per value."""
    fig.add_trace(
        go.Scatter(
            x=t,
            y=[str(v) for v in values],
            mode="markers",
            marker={"symbol": "square", "size": 6},
            name=name,
            showlegend=False,
        ),
        row=row,
        col=1,
    )


# the timeline's rows, top down: (key, title, relative height); a row is placed by its key
_ROWS = (
    ("forward", "forward (m/s)", 1.0),
    ("sidestep", "sidestep (m/s)", 1.0),
    ("flow", "L / M / R flow (0-10)", 1.1),
    ("confidence", "confidence (0-1)", 0.7),
    ("fuzzy", "fuzzy outputs", 1.0),
    ("phase", "frontal stage's phase", 0.9),
    ("evidence", "what it decided from (m; a gap: nothing that way)", 1.0),
    ("state", "companion state / mode", 0.9),
    ("latency", "latency (ms)", 0.7),
)
TIMELINE_ROWS = tuple(title for _, title, _ in _ROWS)
ROW = {key: i + 1 for i, (key, _, _) in enumerate(_ROWS)}  # plotly's rows count from 1


# the frontal stage's evidence (control.types.FrontalEvidence): what a hold is explained by
EVIDENCE_LINES = (
    ("ahead_m", "nearest in the path", "#d62728", "solid"),
    ("map_forward_m", "map forward (lanes too)", "#2ca02c", "solid"),
    ("map_left_m", "map left", "#17becf", "dot"),
    ("map_right_m", "map right", "#bcbd22", "dot"),
)


def timeline_figure(run: RunData, moments: list[Moment]) -> go.Figure:
    t = run.t_s
    fig = make_subplots(
        rows=len(TIMELINE_ROWS),
        cols=1,
        shared_xaxes=True,
        vertical_spacing=0.025,
        subplot_titles=TIMELINE_ROWS,
        row_heights=[height for _, _, height in _ROWS],
    )
    fwd, right = run.body_velocity_m_s()
    lines = [
        (ROW["forward"], run.column("forward_m_s"), "forward setpoint", "#ff7f0e", "dash"),
        (ROW["forward"], fwd, "forward velocity", "#1f77b4", "solid"),
        (ROW["sidestep"], run.column("right_m_s"), "sidestep setpoint", "#ff7f0e", "dash"),
        (ROW["sidestep"], right, "sidestep velocity", "#1f77b4", "solid"),
    ]
    for name in ("left", "middle", "right"):
        c = REGION_COLOURS[name]
        lines.append((ROW["flow"], run.column(name), f"{name} flow", c, "solid"))
        confidence = run.column(f"conf_{name}")
        lines.append((ROW["confidence"], confidence, f"{name} confidence", c, "dot"))
    lines += [
        (ROW["fuzzy"], run.column("angle"), "fuzzy angle", "#9467bd", "solid"),
        (ROW["fuzzy"], run.column("speed"), "fuzzy speed", "#8c564b", "solid"),
        (ROW["latency"], run.column("latency_ms"), "frame to setpoint", "#555", "solid"),
    ]
    for name, label, colour, dash in EVIDENCE_LINES:  # frames.csv's; inf (none) is a gap
        y = run.column(name)
        lines.append((ROW["evidence"], np.where(np.isfinite(y), y, np.nan), label, colour, dash))
    for row, y, name, colour, dash in lines:
        fig.add_trace(
            go.Scatter(
                x=t,
                y=y,
                mode="lines",
                name=name,
                line={"color": colour, "dash": dash, "width": 1.3},
            ),
            row=row,
            col=1,
        )
    n = len(t)
    empty = np.array([""] * n, dtype=object)
    phase, guard = run.frames.get("phase", empty), run.frames.get("guard", empty)
    if not any(phase):  # a run from before the phase was logged, or no frontal stage
        phase = guard
    _band(fig, ROW["phase"], t, phase, "frontal phase")
    reason, mode = run.frames.get("reason", empty), run.frames.get("mode", empty)
    states = np.array([f"{m} / {r}" for m, r in zip(mode, reason, strict=True)])
    _band(fig, ROW["state"], t, states, "state")
    for m in moments:
        if m.kind in ("end",):
            continue
        fig.add_vline(
            x=m.t_s, line={"color": MOMENT_COLOURS[m.kind], "width": 1, "dash": "dot"}, opacity=0.8
        )
    fig.update_xaxes(title="time (s, the companion's clock)", row=len(TIMELINE_ROWS), col=1)
    fig.update_layout(
        height=1500,
        margin={"l": 60, "r": 10, "t": 90, "b": 40},
        legend={"orientation": "h", "y": 1.0, "yanchor": "bottom", "font": {"size": 10}},
        hovermode="x unified",
    )
    return fig
