"""``beesight bench flights``: every world x model x flow x seed under identical conditions.

Flights are independent and deterministic, so they run in parallel over the local cores (a
process pool) or on a Ray cluster (``--ray ADDRESS``, or ``--ray local``), with results
identical for the same seeds.
"""

from __future__ import annotations

import csv
import itertools
import os
import statistics
import sys
from collections import defaultdict
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

from vision.errors import BeesightError

SUMMARY_COLUMNS = (
    "autopilot",
    "world",
    "model",
    "flow",
    "flights",
    "success_rate",
    "collisions",
    "mean_speed_m_s",
    "centring_error_m",
    "real_time_factor",
)


@dataclass(frozen=True)
class FlightJob:
    world: str
    model: str
    flow: str
    seed: int
    duration_s: float
    config: str | None
    autopilot: str = "ardupilot"


def fly_job(job: FlightJob) -> dict:
    """One flight's metrics (runs in a worker process)."""
    import cv2

    from sitl.flight import LockstepFlight
    from sitl.sim import configure
    from sitl.world_file import load_world

    cv2.setNumThreads(1)
    cfg = configure(job.config, job.world, job.model, job.flow, job.seed, job.autopilot)
    result = LockstepFlight(cfg, load_world(job.world), job.duration_s).run()
    return {
        "autopilot": job.autopilot,
        "world": job.world,
        "model": job.model,
        "flow": job.flow,
        "seed": job.seed,
        **result.metrics.as_dict(),
    }


def _run_local(jobs: list[FlightJob], workers: int, progress: bool) -> list[dict]:
    results = []
    with get_context("spawn").Pool(workers) as pool:
        for i, r in enumerate(pool.imap(fly_job, jobs), 1):
            results.append(r)
            if progress:
                sys.stderr.write(f"\r{i}/{len(jobs)} flights")
                sys.stderr.flush()
    if progress:
        sys.stderr.write("\n")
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
        rows.append(
            {
                "autopilot": autopilot,
                "world": world,
                "model": model,
                "flow": flow,
                "flights": len(rs),
                "success_rate": round(
                    sum(r["goal_reached"] and not r["collided"] for r in rs) / len(rs), 3
                ),
                "collisions": sum(r["collided"] for r in rs),
                "mean_speed_m_s": round(statistics.mean(r["mean_speed_m_s"] for r in rs), 3),
                "centring_error_m": round(statistics.mean(centring), 3) if centring else None,
                "real_time_factor": round(statistics.mean(r["real_time_factor"] for r in rs), 1),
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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    worlds = sorted({r["world"] for r in rows})
    keys = sorted({(r["model"], r["flow"]) for r in rows})
    fig, axes = plt.subplots(1, 2, figsize=(12, 0.5 * len(worlds) + 2.5), dpi=100)
    h = 0.8 / max(1, len(keys))
    for k, key in enumerate(keys):
        by_world = {r["world"]: r for r in rows if (r["model"], r["flow"]) == key}
        y = [i + k * h for i in range(len(worlds))]
        axes[0].barh(
            y,
            [by_world.get(w, {}).get("success_rate", 0) for w in worlds],
            h,
            label=f"{key[0]} / {key[1]}",
        )
        axes[1].barh(y, [by_world.get(w, {}).get("mean_speed_m_s", 0) for w in worlds], h)
    for ax, title in zip(axes, ("success rate", "mean speed (m/s)"), strict=True):
        ax.set_yticks([i + 0.4 - h / 2 for i in range(len(worlds))], worlds)
        ax.set_title(title)
        ax.grid(True, axis="x", lw=0.3)
    axes[0].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def run_batch(
    worlds,
    models,
    flows,
    seeds: int,
    out: Path,
    duration_s: float = 40.0,
    workers: int | None = None,
    ray: str | None = None,
    config: str | None = None,
    progress: bool = True,
    autopilots=("ardupilot",),
) -> list[dict]:
    jobs = [
        FlightJob(w, m, f, s, duration_s, config, a)
        for a, w, m, f, s in itertools.product(autopilots, worlds, models, flows, range(seeds))
    ]
    if ray:
        results = _run_ray(jobs, ray)
    else:
        results = _run_local(jobs, workers or os.cpu_count() or 1, progress)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "flights.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, list(results[0]))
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
    print(table)
    print(
        f"\nsaved: {out / 'flights.csv'}, {out / 'summary.csv'}, {out / 'summary.md'}, "
        f"{out / 'comparison.png'}"
    )
    return results
