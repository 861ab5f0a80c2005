"""``beesight bench vision``: per-stage timing and accuracy of each flow method at 200x320.

Frames are BGR 320x200 made from scikit-image's brick texture moved by a known (2.5, 1.0) px
per frame, fed alternately forwards and backwards so every frame has flow. One OpenCV thread.
Then each method's accuracy on a real pair with ground truth, beside OpenCV's DIS "medium" as
the peer (:mod:`sitl.bench.flow_accuracy`).
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass, replace

import cv2
import numpy as np

from beesight.sitl.render.synthetic import photo_texture, to_bgr, translate
from beesight.vision.config import CameraConfig, VisionConfig
from beesight.vision.flow import METHOD_NAMES, make_flow_method
from beesight.vision.flow.horn_schunck import HornSchunck
from beesight.vision.flow.lucas_kanade import LucasKanade
from beesight.vision.flow.opencv_dense import Dis, Farneback
from beesight.vision.pipeline import VisionPipeline
from beesight.vision.preprocess import Preprocessor, texture_profile
from beesight.vision.types import BodyRates, Frame

TRUE_SHIFT_PX = (2.5, 1.0)


@dataclass(frozen=True)
class VisionBenchRow:
    method: str
    preprocess_ms: float
    flow_ms: float
    regions_ms: float
    whole_ms: float
    kernels_ms: float
    epe_px: float

    @property
    def glue_percent(self) -> float:
        return 100.0 * (self.whole_ms / self.kernels_ms - 1.0)


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def _kernel_call(method, a: np.ndarray, b: np.ndarray):
    """The OpenCV (or vectorised) core of a method, without beesight's glue."""
    if isinstance(method, LucasKanade):
        params = method._lk_params
        p0 = method._grid(a.shape)

        def lk():
            p1, _, _ = cv2.calcOpticalFlowPyrLK(a, b, p0, None, **params)
            cv2.calcOpticalFlowPyrLK(b, a, p1, None, **params)

        return lk
    if isinstance(method, HornSchunck | Dis | Farneback):
        return lambda: method.dense(a, b)
    raise TypeError(method)


def bench_method(
    vision: VisionConfig, camera: CameraConfig, method: str, frames: int
) -> VisionBenchRow:
    cfg = replace(vision, flow=replace(vision.flow, method=method))
    tex = photo_texture("brick", (camera.width_px, camera.height_px))
    pair_gray = (tex, translate(tex, *TRUE_SHIFT_PX))
    pair_bgr = tuple(to_bgr(g) for g in pair_gray)
    pre = Preprocessor(cfg.preprocess)
    enhanced = [pre(im).enhanced for im in pair_bgr]
    flow = make_flow_method(cfg.flow)

    preprocess_ms = _median_ms(lambda: pre(pair_bgr[1]), frames)
    flow_ms = _median_ms(lambda: flow.displacement(*enhanced), frames)

    pipe = VisionPipeline(cfg, camera.intrinsics())
    pipe.process(Frame(pair_bgr[0], 0.0))
    pipe.process(Frame(pair_bgr[1], 0.1))
    field, gray = pipe.last_field, pipe.last_preprocessed.gray
    regions_ms = _median_ms(
        lambda: pipe.splitter(
            field, texture_profile(gray, cfg.regions.confidence_rows), derotated=False
        ),
        frames,
    )
    pipe.reset()
    state = {"i": 0}
    rates = BodyRates(0.0, 0.0, 0.0)  # derotation runs, as in flight

    def step():
        i = state["i"]
        pipe.process(Frame(pair_bgr[i % 2], i / camera.fps, i), rates)
        state["i"] = i + 1

    step()
    whole_ms = _median_ms(step, frames)

    kernel = _kernel_call(flow, *enhanced)
    bgr = pair_bgr[1]

    def kernels():
        g = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
        cv2.equalizeHist(g)
        kernel()

    kernels_ms = _median_ms(kernels, frames)

    disp = flow.displacement(*enhanced)
    h, w = tex.shape
    p = disp.points_xy_px
    inner = disp.valid & (p[:, 0] > 16) & (p[:, 0] < w - 16) & (p[:, 1] > 16) & (p[:, 1] < h - 16)
    epe = float(np.linalg.norm(disp.disp_px[inner] - np.float32(TRUE_SHIFT_PX), axis=1).mean())
    return VisionBenchRow(method, preprocess_ms, flow_ms, regions_ms, whole_ms, kernels_ms, epe)


def run(
    vision: VisionConfig,
    camera: CameraConfig,
    frames: int = 200,
    methods: tuple[str, ...] = METHOD_NAMES,
) -> list[VisionBenchRow]:
    cv2.setNumThreads(1)
    rows = []
    print(
        f"beesight bench vision: {camera.width_px}x{camera.height_px} BGR frames, "
        f"1 OpenCV thread, median of {frames}; EPE on a ({TRUE_SHIFT_PX[0]}, "
        f"{TRUE_SHIFT_PX[1]}) px shift of the brick texture"
    )
    header = (
        f"{'method':<14}{'preproc ms':>11}{'flow ms':>9}{'regions ms':>11}"
        f"{'whole ms':>10}{'kernels ms':>11}{'glue %':>8}{'EPE px':>8}"
    )
    print(header)
    for m in methods:
        r = bench_method(vision, camera, m, frames if m != "farneback" else max(10, frames // 5))
        rows.append(r)
        print(
            f"{r.method:<14}{r.preprocess_ms:>11.3f}{r.flow_ms:>9.3f}{r.regions_ms:>11.3f}"
            f"{r.whole_ms:>10.3f}{r.kernels_ms:>11.3f}{r.glue_percent:>8.1f}{r.epe_px:>8.3f}"
        )
    real_pair_accuracy(vision, methods)
    return rows


def real_pair_accuracy(vision: VisionConfig, methods: tuple[str, ...]) -> dict[str, list[float]]:
    """Median EPE (px) per method and width on the Middlebury motorcycle pair, printed."""
    from beesight.sitl.bench import flow_accuracy as fa

    pairs = [fa.motorcycle(w) for w in fa.WIDTHS_PX]
    print(
        "\nmedian end-point error (px) on the Middlebury 2014 motorcycle pair (real images, "
        "true flow = -disparity), grey, downscaled to each width:"
    )
    print(f"{'method':<22}" + "".join(f"{f'{w} px':>9}" for w in fa.WIDTHS_PX))
    table = {"opencv dis medium": [fa.dis_medium_epe_px(p) for p in pairs]}
    for m in methods:
        method = make_flow_method(replace(vision.flow, method=m))
        table[m] = [fa.method_epe_px(method, p) for p in pairs]
    for name, row in table.items():
        label = f"{name} (peer)" if name.startswith("opencv") else name
        print(f"{label:<22}" + "".join(f"{e:>9.3f}" for e in row))
    return table
