"""``beesight bench flights``: every world x model x flow x seed, each seed drawing its own
conditions (:mod:`sitl.world.randomize`; the same for every model and flow method).

Flights are independent and deterministic, so they run in parallel over the local cores (a
process pool) or on a Ray cluster (``--ray ADDRESS``, or ``--ray local``), with results
identical for the same seeds. With ``[sitl] compute_latency = "measured"`` the sweep times the
per-frame path once, before it flies, and charges that figure to every flight, so its flights
are flown under one condition (:func:`calibrate_latency_ms`).
"""

from __future__ import annotations

import csv
import itertools
import os
import statistics
from collections import defaultdict
from dataclasses import dataclass, replace
from multiprocessing import get_context
from pathlib import Path

from plotly.offline import get_plotlyjs
from tqdm import tqdm

from beesight.config.errors import BeesightError
from beesight.sitl.bench.comparison import write_comparison
from beesight.sitl.bench.outcomes import FlightOutcome, classify

SUMMARY_COLUMNS = (
    "autopilot",
    "world",
    "model",
    "flow",
    "flights",
    "success",
    "collision",
    "held_blocked",
    "timeout",
    "success_rate",
    "success_95ci",
    "mean_speed_m_s",
    "centring_error_m",
)
OUTCOMES = tuple(FlightOutcome)  # the summary's count columns, in order of severity
PLOTLY_JS = "plotly.min.js"  # one copy for the sweep's reports, beside its index.html


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of a proportion k/n (95% for the default z): it stays inside
    [0, 1] and is honest at 0/n and n/n, where the normal approximation claims certainty."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z * ((p * (1 - p) / n + z * z / (4 * n * n)) ** 0.5) / d
    return (max(0.0, round(centre - half, 12)), min(1.0, round(centre + half, 12)))


@dataclass(frozen=True)
class FlightJob:
    world: str
    model: str
    flow: str
    seed: int
    duration_s: float | None  # None: the world's time limit, else 40 s
    config: str | None
    autopilot: str = "ardupilot"
    nominal: bool = False
    mission: str | None = None  # a mission script's path: flown instead of plain avoidance
    latency_ms: float | None = None  # the sweep's calibrated compute latency, charged fixed
    run_dir: str | None = None  # the flight's run folder and report (None: metrics only)

    @property
    def name(self) -> str:
        what = Path(self.mission).stem if self.mission else self.world
        return f"{self.autopilot}-{what}-{self.model}-{self.flow}-s{self.seed}"


def fly_job(job: FlightJob) -> dict:
    """One flight's metrics (runs in a worker process)."""
    import cv2

    from beesight.companion.mission.script import load_script
    from beesight.sitl.flights.flight import LockstepFlight
    from beesight.sitl.flights.sim import configure, write_flight_folder
    from beesight.sitl.world.files import load_world
    from beesight.sitl.world.model import flight_duration_s

    cv2.setNumThreads(1)
    cfg = configure(
        job.config, job.world, job.model, job.flow, job.seed, job.autopilot, job.nominal
    )
    if job.latency_ms is not None:
        sitl = replace(cfg.sitl, compute_latency="fixed", compute_latency_ms=job.latency_ms)
        cfg = replace(cfg, sitl=sitl)
    script = load_script(job.mission) if job.mission else None
    world = load_world(job.world)
    duration_s = flight_duration_s(world, job.duration_s)
    out = Path(job.run_dir) if job.run_dir else None
    flight = LockstepFlight(cfg, world, duration_s, out=out, script=script)
    result = flight.run()
    report = ""
    if out is not None:
        js = os.path.relpath(out.parent.parent / PLOTLY_JS, out)
        report = str(write_flight_folder(out, cfg, flight, result, js))
    extra = {}
    if result.mission is not None:
        legs = result.mission.legs
        extra = {
            "mission": Path(job.mission).stem,
            "legs_arrived": sum(leg.ok for leg in legs),
            "legs": len(legs),
            "last_leg": legs[-1].end.value if legs else "",
        }
    return {
        "autopilot": job.autopilot,
        "world": f"{job.world} ({extra['mission']})" if extra else job.world,
        "model": job.model,
        "flow": job.flow,
        "seed": job.seed,
        "latency_ms": result.companion["compute_latency"]["charged_ms"],
        **result.metrics.as_dict(),
        **extra,
        "outcome": classify(result.metrics, result.mission).value,
        "report": report,
    }


def _run_local(jobs: list[FlightJob], workers: int, progress: bool) -> list[dict]:
    results = []
    with get_context("spawn").Pool(workers) as pool:
        flights = pool.imap(fly_job, jobs)
        # tqdm: quiet when stderr is not a terminal (disable=None), or when asked
        for r in tqdm(flights, total=len(jobs), unit="flight", disable=None if progress else True):
            results.append(r)
    return results


def _run_ray(jobs: list[FlightJob], address: str) -> list[dict]:
    try:
        import ray
    except ImportError:
        raise BeesightError("--ray needs Ray: pip install 'beesight[ray]'") from None
    ray.init(
        address=None if address == "local" else address,
        ignore_reinit_error=True,
        log_to_driver=False,
    )
    remote = ray.remote(fly_job)
    try:
        return ray.get([remote.remote(j) for j in jobs])
    finally:
        if address == "local":
            ray.shutdown()


def summarise(results: list[dict]) -> list[dict]:
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in results:
        groups[(r.get("autopilot", "ardupilot"), r["world"], r["model"], r["flow"])].append(r)
    rows = []
    for (autopilot, world, model, flow), rs in sorted(groups.items()):
        centring = [r["centring_error_m"] for r in rs if r["centring_error_m"] is not None]
        counts = {o.value: 0 for o in OUTCOMES}
        for r in rs:
            counts[r["outcome"]] += 1
        lo, hi = wilson(counts[FlightOutcome.SUCCESS.value], len(rs))
        rows.append(
            {
                "autopilot": autopilot,
                "world": world,
                "model": model,
                "flow": flow,
                "flights": len(rs),
                **counts,
                "success_rate": round(counts["success"] / len(rs), 3),
                "success_95ci": f"{lo:.2f}-{hi:.2f}",
                "mean_speed_m_s": round(statistics.mean(r["mean_speed_m_s"] for r in rs), 3),
                "centring_error_m": round(statistics.mean(centring), 3) if centring else None,
            }
        )
    return rows


def markdown(rows: list[dict]) -> str:
    lines = ["| " + " | ".join(SUMMARY_COLUMNS) + " |", "|" + "---|" * len(SUMMARY_COLUMNS)]
    for r in rows:
        lines.append(
            "| " + " | ".join("" if r[c] is None else str(r[c]) for c in SUMMARY_COLUMNS) + " |"
        )
    return "\n".join(lines)


def _plot(rows: list[dict], path: Path) -> None:
    """Per row, the flights' outcomes as stacked bars (collisions in red, first), and the mean
    speed: the first thing the picture says is whether anything was hit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [
        f"{r['world']} / {r['model']}"
        + (f" / {r['flow']}" if r["flow"] != "lucas_kanade" else "")
        + (f" / {r['autopilot']}" if r["autopilot"] != "ardupilot" else "")
        for r in rows
    ]
    fig, axes = plt.subplots(
        1, 2, figsize=(13, 0.28 * len(rows) + 2.0), dpi=100, gridspec_kw={"width_ratios": [3, 1]}
    )
    y = list(range(len(rows)))[::-1]
    left = [0.0] * len(rows)
    for o in OUTCOMES:
        share = [r[o.value] / r["flights"] for r in rows]
        axes[0].barh(y, share, 0.8, left=left, color=o.colour, label=o.words)
        for yi, li, si, r in zip(y, left, share, rows, strict=True):
            if r[o.value]:
                n = str(r[o.value])
                axes[0].text(li + si / 2, yi, n, ha="center", va="center", fontsize=6, color="w")
        left = [a + b for a, b in zip(left, share, strict=True)]
    axes[0].set_yticks(y, labels, fontsize=7)
    axes[0].set_xlim(0, 1)
    axes[0].set_title("outcomes (share of flights; counts on the bars)")
    axes[0].legend(fontsize=7, loc="lower right", ncol=4)
    axes[1].barh(y, [r["mean_speed_m_s"] for r in rows], 0.8, color="#546e7a")
    axes[1].set_yticks(y, [""] * len(rows))
    axes[1].set_title("mean speed (m/s)")
    for ax in axes:
        ax.grid(True, axis="x", lw=0.3)
    total = sum(r["collision"] for r in rows)
    fig.suptitle(
        f"{sum(r['flights'] for r in rows)} flights, {total} collision{'s' * (total != 1)}",
        color=FlightOutcome.COLLISION.colour if total else "black",
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def calibrate_latency_ms(config: str | None, world: str) -> float | None:
    """The per-frame compute timed once on this machine, for a sweep whose config asks for
    ``measured``; None for ``fixed`` or ``off`` (each flight charges its config's)."""
    from beesight.sitl.flights.lockstep import measure_compute_s
    from beesight.sitl.flights.sim import configure
    from beesight.sitl.render.camera import VirtualCamera
    from beesight.sitl.world.files import load_world

    cfg = configure(config, world, None, None, 0, nominal=True)
    if cfg.sitl.compute_latency != "measured":
        return None
    import numpy as np

    w = load_world(world)
    camera = VirtualCamera(w, cfg.camera, cfg.sitl.camera, np.random.default_rng(0))
    try:
        return round(1e3 * measure_compute_s(cfg, w, camera), 3)
    finally:
        camera.release()


def _write_sweep(out: Path, results: list[dict], nominal: bool, wall_s: float) -> None:
    """The sweep's files (flights.csv, summary.csv and .md, comparison.png, index.html) and
    its table on the console."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "flights.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, list(results[0]), extrasaction="ignore")
        w.writeheader()
        w.writerows(results)
    rows = summarise(results)
    with open(out / "summary.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, SUMMARY_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    table = markdown(rows)
    (out / "summary.md").write_text(table + "\n")
    _plot(rows, out / "comparison.png")
    write_comparison(out / "index.html", rows, results)
    print(table)
    n_coll = sum(r["collision"] for r in rows)
    rtf = statistics.mean(r["real_time_factor"] for r in results)
    print(
        f"\n{len(results)} flights ({'nominal' if nominal else 'randomized'} conditions), "
        f"{n_coll} collisions, in {wall_s:.0f} s wall "
        f"(mean {rtf:.1f}x real time: the machine's, so not in the table)"
    )
    print(
        f"\nsaved: {out / 'flights.csv'}, {out / 'summary.csv'}, {out / 'summary.md'}, "
        f"{out / 'comparison.png'}, {out / 'index.html'} (the flights' reports linked)"
    )


def run_batch(
    worlds,
    models,
    flows,
    seeds: int,
    out: Path,
    duration_s: float | None = None,
    workers: int | None = None,
    ray: str | None = None,
    config: str | None = None,
    progress: bool = True,
    autopilots=("ardupilot",),
    nominal: bool = False,
    missions=(),
    reports: bool = True,
) -> list[dict]:
    """``missions``: mission script paths, each flown in its own ``WORLD`` (then ``worlds``
    is not used)."""
    import time

    wall0 = time.monotonic()
    if missions:
        from beesight.companion.mission.script import load_script
        from beesight.config.errors import ConfigError

        flown = [(load_script(p).world, str(p)) for p in missions]
        for world, script in flown:
            if world is None:  # each script is flown in its own world
                raise ConfigError(
                    "a mission script flown here must name its world", key="WORLD", source=script
                )
    else:
        flown = [(w, None) for w in worlds]
    from beesight.sitl.world.files import load_world

    for world in dict.fromkeys(w for w, _ in flown):
        load_world(world)  # a bad name or file fails now, not after the flights before it
    latency_ms = calibrate_latency_ms(config, flown[0][0])
    if latency_ms is not None:
        print(f"compute latency measured once for the sweep: {latency_ms:.2f} ms a frame")
    jobs = [
        FlightJob(w, m, f, s, duration_s, config, a, nominal, mission, latency_ms)
        for a, (w, mission), m, f, s in itertools.product(
            autopilots, flown, models, flows, range(seeds)
        )
    ]
    if reports and not ray:  # a cluster's workers have no shared folder to write them to
        out.mkdir(parents=True, exist_ok=True)
        jobs = [replace(j, run_dir=str(out / "flights" / j.name)) for j in jobs]
        (out / PLOTLY_JS).write_text(get_plotlyjs())
    if ray:
        results = _run_ray(jobs, ray)
    else:
        results = _run_local(jobs, workers or os.cpu_count() or 1, progress)
    _write_sweep(out, results, nominal, time.monotonic() - wall0)
    return results
