"""Flight reports: PNG plots (matplotlib) and one HTML page that shows them together."""

from __future__ import annotations

import html
from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from beesight.sitl.flights.map_plot import write_map_plot  # noqa: E402
from beesight.sitl.flights.records import FlightResult  # noqa: E402
from beesight.sitl.world.map import draw_world  # noqa: E402
from beesight.sitl.world.model import World  # noqa: E402
from beesight.vision.config import RegionsConfig  # noqa: E402
from beesight.vision.draw import draw_flow  # noqa: E402


def _path_plot(world: World, result: FlightResult, path: Path) -> None:
    (nmin, nmax), (emin, emax) = world.extent_ne_m
    aspect = (nmax - nmin) / max(1e-6, emax - emin)
    fig, ax = plt.subplots(figsize=(6, max(3.0, min(11.0, 6 * aspect))), dpi=110)
    t_end = result.samples[-1].t_s if result.samples else 0.0
    draw_world(ax, world, t_end)
    if result.samples:
        pos = np.array([s.pos for s in result.samples])
        vel = np.array([s.vel for s in result.samples])
        speed = np.hypot(vel[:, 0], vel[:, 1])
        sc = ax.scatter(pos[:, 1], pos[:, 0], c=speed, cmap="viridis", s=6, zorder=5)
        fig.colorbar(sc, ax=ax, label="speed (m/s)", shrink=0.7)
    mission = result.mission
    if mission is not None and mission.targets:
        on, oe = mission.origin_ne_m  # targets are in the autopilot's local frame
        tn = [on + t.north_m for t in mission.targets]
        te = [oe + t.east_m for t in mission.targets]
        ax.plot([oe, *te], [on, *tn], "--", color="tab:orange", lw=1.2, zorder=4, label="route")
        for k, (n, e, t) in enumerate(zip(tn, te, mission.targets, strict=True), 1):
            done = k <= len(mission.legs) and mission.legs[k - 1].ok
            ax.add_patch(
                plt.Circle((e, n), t.radius_m, fill=False, color="tab:orange", lw=1.2, zorder=4)
            )
            ax.annotate(
                f"{k}{'' if done else ' (not reached)'}",
                (e, n),
                fontsize=8,
                color="tab:orange",
                zorder=7,
                xytext=(4, 4),
                textcoords="offset points",
            )
    m = result.metrics
    if m.collision_ne_m is not None:
        ax.plot(
            m.collision_ne_m[1],
            m.collision_ne_m[0],
            "rx",
            ms=12,
            mew=3,
            zorder=6,
            label=f"collision ({m.collision_with})",
        )
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title(f"{world.name}: path coloured by speed ({m.exit_reason})", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _speed_plot(result: FlightResult, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(7, 3), dpi=110)
    if result.samples:
        t = [s.t_s for s in result.samples]
        vel = np.array([s.vel for s in result.samples])
        ax.plot(t, np.hypot(vel[:, 0], vel[:, 1]), label="ground speed")
    ft = [f.t_s for f in result.frames]
    sent = [f.sent for f in result.frames]  # what the companion sent (gaps: it was silent)
    ax.plot(ft, [sp.forward_m_s if sp else np.nan for sp in sent], "--", label="forward setpoint")
    ax.plot(ft, [sp.right_m_s if sp else np.nan for sp in sent], ":", label="sidestep setpoint")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("m/s")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7)
    ax.set_title("speed against time", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _companion_plot(result: FlightResult, path: Path) -> None:
    """The companion's failsafe state and frame-to-setpoint latency per frame."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 3.6), dpi=110, sharex=True)
    t = [f.t_s for f in result.frames]
    states = sorted({f.reason for f in result.frames})
    a1.scatter(t, [states.index(f.reason) for f in result.frames], s=4)
    a1.set_yticks(range(len(states)), states, fontsize=7)
    a1.set_title("companion: failsafe state and frame-to-setpoint latency", fontsize=9)
    a1.grid(True, lw=0.3)
    lat = [f.latency_ms if f.latency_ms is not None else np.nan for f in result.frames]
    a2.plot(t, lat, ".", ms=3)
    a2.set_ylabel("latency (ms)")
    a2.set_xlabel("time (s)")
    a2.grid(True, lw=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _companion_rows(companion: dict) -> str:
    flat = {}
    for k, v in companion.items():
        if isinstance(v, dict):
            flat.update({f"{k}.{kk}": vv for kk, vv in v.items()})
        else:
            flat[k] = v
    return "".join(
        f"<tr><td>{html.escape(k)}</td><td>{html.escape(str(v))}</td></tr>" for k, v in flat.items()
    )


def _flow_plot(result: FlightResult, path: Path) -> None:
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), dpi=110, sharex=True)
    rows = [f for f in result.frames if f.rf is not None]
    t = [f.t_s for f in rows]
    for name in ("left", "middle", "right"):
        a1.plot(t, [getattr(f.rf, name).scaled for f in rows], label=name)
    a1.set_ylabel("flow (0-10)")
    a1.legend(fontsize=7)
    a1.grid(True, lw=0.3)
    fz = [f for f in rows if f.decision.fuzzy is not None]
    a2.plot([f.t_s for f in fz], [f.decision.fuzzy.angle for f in fz], label="angle")
    a2.plot([f.t_s for f in fz], [f.decision.fuzzy.speed for f in fz], label="speed")
    a2.set_ylabel("fuzzy outputs")
    a2.set_xlabel("time (s)")
    a2.legend(fontsize=7)
    a2.grid(True, lw=0.3)
    a1.set_title("L/M/R flow and fuzzy outputs against time", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_report(
    out: Path, world: World, result: FlightResult, regions: RegionsConfig, title: str
) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    _path_plot(world, result, out / "path.png")
    _speed_plot(result, out / "speed.png")
    _flow_plot(result, out / "flow.png")
    _companion_plot(result, out / "companion.png")
    images = ["path.png", "speed.png", "flow.png", "companion.png"]
    if write_map_plot(world, result, out / "map.npz", out / "map.png"):
        images.insert(1, "map.png")
    snap = result.snapshot
    if snap is not None:
        img = draw_flow(snap.image, snap.field, regions, snap.rf, arrow_scale_s=snap.rf.dt_s * 3)
        cv2.imwrite(
            str(out / "flow_frame.png"),
            cv2.resize(img, (img.shape[1] * 2, img.shape[0] * 2), interpolation=cv2.INTER_NEAREST),
        )
        images.append("flow_frame.png")
    rows = "".join(
        f"<tr><td>{html.escape(k)}</td><td>{html.escape(str(v))}</td></tr>"
        for k, v in result.metrics.as_dict().items()
    )
    figs = "".join(f'<figure><img src="{i}"><figcaption>{i}</figcaption></figure>' for i in images)
    legs = ""
    if result.mission is not None:
        legs = "<h2>Mission legs</h2><table><tr><td>#</td><td>target (local N, E)</td><td>end</td>"
        legs += "<td>at (local N, E)</td><td>s</td><td>to go m</td><td>turns</td></tr>"
        for k, (t, leg) in enumerate(
            zip(result.mission.targets, result.mission.legs, strict=False), 1
        ):
            legs += (
                f"<tr><td>{k}</td><td>{t.north_m:.1f}, {t.east_m:.1f}</td><td>{leg.end.value}"
                f"</td><td>{leg.position_ne_m[0]:.1f}, {leg.position_ne_m[1]:.1f}</td>"
                f"<td>{leg.duration_s:.1f}</td><td>{leg.to_go_m:.2f}</td><td>{leg.turns}</td></tr>"
            )
        legs += "</table>"
    video = (
        '<p><a href="camera.mp4">camera with flow overlay (MP4)</a></p>'
        if (out / "camera.mp4").exists()
        else ""
    )
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;margin:1.5em}} table{{border-collapse:collapse}}
td{{border:1px solid #ccc;padding:2px 8px;font-size:13px}} figure{{display:inline-block;
margin:8px;vertical-align:top}} img{{max-width:640px}}</style></head><body>
<h1>{html.escape(title)}</h1><table>{rows}</table>{legs}
<h2>What the companion knew</h2><table>{_companion_rows(result.companion)}</table>{video}{figs}
<p>Files: config.toml, metrics.json, trajectory.csv (truth), and the companion's own logs as on
a board: frames.csv, timing.csv, map.npz (the obstacle map per frame), summary.json,
companion.tlog, companion.log; sim.tlog (the autopilot's side)</p></body></html>"""
    (out / "report.html").write_text(page)
    return out / "report.html"
