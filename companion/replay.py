"""Replay a recorded video through the vision and control stages (no vehicle): the L/M/R
series and the commands the companion would have sent, as CSV."""

from __future__ import annotations

import csv
from pathlib import Path

from beesight.companion.config import BeesightConfig
from beesight.companion.loop.camera import read_video
from beesight.companion.loop.flight_log import FLOW_COLUMNS, flow_columns
from beesight.control.controller import AvoidanceController, build_evaluator
from beesight.vision.pipeline import VisionPipeline

COLUMNS = ("frame", "time_s", *FLOW_COLUMNS, "guard", "forward_m_s", "right_m_s")


def replay(video: str, cfg: BeesightConfig, out_csv: Path | None = None) -> list[dict]:
    pipeline = VisionPipeline(cfg.vision, cfg.camera.model())
    controller = AvoidanceController(cfg.control, build_evaluator(cfg.control))
    rows = []
    for frame in read_video(video):
        rf = pipeline.process(frame)
        d = controller.step(rf, frame.timestamp_s)
        row = {
            "frame": frame.index,
            "time_s": frame.timestamp_s,
            "guard": d.guard.value,
            "forward_m_s": d.setpoint.forward_m_s,
            "right_m_s": d.setpoint.right_m_s,
        }
        row.update(flow_columns(rf))
        rows.append(row)
    if out_csv is not None:
        with open(out_csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, COLUMNS)
            w.writeheader()
            w.writerows(rows)
    return rows
