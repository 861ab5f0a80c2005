"""Frame checks and the paper's image enhancement: gray, resize, stretch, equalise, blur."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from beesight.config.errors import FrameError
from beesight.vision.config import PreprocessConfig


def check_image(image: object) -> np.ndarray:
    """``image`` if it is a usable uint8 (H, W), (H, W, 1), (H, W, 3) BGR or (H, W, 4) BGRA."""
    if not isinstance(image, np.ndarray):
        raise FrameError(f"frame must be a numpy array; got {type(image).__name__}")
    if image.size == 0:
        raise FrameError(f"frame is empty (shape {image.shape})")
    if image.dtype != np.uint8:
        raise FrameError(f"frame must be uint8; got {image.dtype}")
    if image.ndim == 2 or (image.ndim == 3 and image.shape[2] in (1, 3, 4)):
        if min(image.shape[:2]) < 8:
            raise FrameError(f"frame is too small ({image.shape[1]}x{image.shape[0]} px)")
        return image
    raise FrameError(f"frame must be (H, W) gray or (H, W, 3) BGR; got shape {image.shape}")


def to_gray(image: np.ndarray) -> np.ndarray:
    """(H, W) uint8 gray from a checked gray, BGR or BGRA image."""
    if image.ndim == 2:
        return image
    channels = image.shape[2]
    if channels == 1:
        return image[:, :, 0]
    code = cv2.COLOR_BGR2GRAY if channels == 3 else cv2.COLOR_BGRA2GRAY
    return cv2.cvtColor(image, code)


def stretch_lut(gray: np.ndarray, clip_percent: float) -> np.ndarray:
    """A 256-entry LUT mapping the [p, 100-p] percentile range of ``gray`` onto 0-255."""
    hist = cv2.calcHist([gray], [0], None, [256], [0, 256]).ravel()
    cdf = np.cumsum(hist)
    total = cdf[-1]
    lo = int(np.searchsorted(cdf, total * clip_percent / 100.0, side="right"))
    hi = int(np.searchsorted(cdf, total * (1.0 - clip_percent / 100.0), side="left"))
    if hi <= lo:
        return np.arange(256, dtype=np.uint8)
    levels = (np.arange(256, dtype=np.float32) - lo) * (255.0 / (hi - lo))
    return np.clip(levels, 0, 255).astype(np.uint8)


@dataclass(frozen=True, eq=False)
class Preprocessed:
    """``gray``: (H, W) uint8 at working resolution before enhancement (texture is measured
    here, so that equalisation cannot turn sensor noise into "texture");
    ``enhanced``: (H, W) uint8, the image the flow methods see."""

    gray: np.ndarray
    enhanced: np.ndarray


class Preprocessor:
    """Applies a :class:`PreprocessConfig`; holds only the CLAHE object."""

    def __init__(self, config: PreprocessConfig) -> None:
        self.config = config
        self._clahe = cv2.createCLAHE(
            clipLimit=config.clahe_clip_limit,
            tileGridSize=(config.clahe_tile_grid, config.clahe_tile_grid),
        )
        self._working_size = (config.working_width_px, config.working_height_px)

    def working_shape(self, input_shape_hw: tuple[int, int]) -> tuple[int, int]:
        if self.config.resize:
            return (self.config.working_height_px, self.config.working_width_px)
        return input_shape_hw

    def __call__(self, image: np.ndarray) -> Preprocessed:
        cfg = self.config
        gray = to_gray(check_image(image))
        if cfg.resize and gray.shape[::-1] != self._working_size:
            gray = cv2.resize(gray, self._working_size, interpolation=cv2.INTER_AREA)
        out = gray
        if cfg.contrast_stretch:
            out = cv2.LUT(out, stretch_lut(out, cfg.stretch_percentile))
        if cfg.equalization == "global":
            out = cv2.equalizeHist(out)
        elif cfg.equalization == "clahe":
            out = self._clahe.apply(out)
        if cfg.blur:
            k = cfg.blur_kernel_px
            out = cv2.GaussianBlur(out, (k, k), sigmaX=cfg.blur_sigma_px)
        return Preprocessed(gray=np.ascontiguousarray(gray), enhanced=out)


def texture_profile(gray: np.ndarray, rows: tuple[float, float]) -> np.ndarray:
    """(W,) float32: per column, the summed |dI/dx| + |dI/dy| (grey/px) within the row band.

    Region texture is a mean over a range of columns of this profile, divided by the band height.
    """
    h = gray.shape[0]
    r0, r1 = int(rows[0] * h), max(int(rows[0] * h) + 2, int(rows[1] * h))
    band = gray[r0:r1]
    gx = cv2.absdiff(band[:, 1:], band[:, :-1])
    gy = cv2.absdiff(band[1:], band[:-1])
    sx = cv2.reduce(gx, 0, cv2.REDUCE_SUM, dtype=cv2.CV_32F).ravel()
    sy = cv2.reduce(gy, 0, cv2.REDUCE_SUM, dtype=cv2.CV_32F).ravel()
    profile = np.empty(gray.shape[1], dtype=np.float32)
    profile[:-1] = sx
    profile[-1] = sx[-1]
    profile += sy
    return profile
