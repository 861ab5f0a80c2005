"""Debug drawing for reports (the paper's Fig. 2): flow vectors and the L/M/R regions.

Never on the per-frame path.
"""

from __future__ import annotations

import cv2
import numpy as np

from beesight.vision.config import RegionsConfig
from beesight.vision.regions import column_bounds
from beesight.vision.types import FlowField, RegionFlow

_VALID = (0, 220, 0)
_INVALID = (0, 0, 200)
_REGION = (255, 200, 0)
_TEXT = (255, 255, 255)


def draw_flow(
    image: np.ndarray,
    field: FlowField,
    regions_cfg: RegionsConfig,
    regions: RegionFlow | None = None,
    *,
    arrow_scale_s: float = 1.0,
    show_invalid: bool = True,
) -> np.ndarray:
    """(H, W, 3) uint8 BGR copy of ``image`` (gray or BGR at the field's resolution) with the
    flow drawn as arrows of length ``flow_px_s * arrow_scale_s`` (default: one second of motion
    would be far too long, so callers typically pass the frame interval)."""
    h, w = field.image_size_hw
    canvas = image if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if canvas.shape[:2] != (h, w):
        canvas = cv2.resize(canvas, (w, h), interpolation=cv2.INTER_AREA)
    canvas = canvas.copy()
    edges = column_bounds(w, regions_cfg.split_fractions)
    y0, y1 = int(regions_cfg.rows[0] * h), int(regions_cfg.rows[1] * h) - 1
    for x in edges[1:-1]:
        cv2.line(canvas, (int(x), y0), (int(x), y1), _REGION, 1, cv2.LINE_8)
    cv2.rectangle(canvas, (0, y0), (w - 1, y1), _REGION, 1)
    ends = field.points_xy_px + field.flow_px_s * arrow_scale_s
    for p, q, ok in zip(field.points_xy_px, ends, field.valid, strict=True):
        if not ok and not show_invalid:
            continue
        if not np.isfinite(q).all():
            continue
        cv2.arrowedLine(
            canvas,
            (int(p[0]), int(p[1])),
            (int(q[0]), int(q[1])),
            _VALID if ok else _INVALID,
            1,
            cv2.LINE_AA,
            tipLength=0.3,
        )
    if regions is not None:
        for i, (name, st) in enumerate(
            (("L", regions.left), ("M", regions.middle), ("R", regions.right))
        ):
            x = int((edges[i] + edges[i + 1]) / 2) - 30
            label = f"{name} {st.scaled:.1f} c{st.confidence:.2f}"
            cv2.putText(
                canvas,
                label,
                (max(2, x), y0 + 14),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.4,
                _TEXT,
                1,
                cv2.LINE_AA,
            )
    return canvas
