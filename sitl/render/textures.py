"""Texture images for world materials: procedural (seeded), photographic, plain, or a file.

Every function returns (N, N, 3) uint8 RGB that tiles seamlessly where the pattern allows.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import skimage.data

from beesight.config.errors import BeesightError

# 1024 px: a texture spans texture_scale_m (typically 2-3 m), so a wall keeps its fine grain
# (about 2-3 mm a texel) down to ~0.3 m from a 90-degree 320 px camera; at 256 px the wall
# went blurry inside ~1.2 m and read as textureless exactly where seeing it matters most
PROCEDURAL_SIZE_PX = 1024
PHOTO_TEXTURES = ("brick", "grass", "gravel")


class TextureError(BeesightError):
    """A texture cannot be made or read."""


def _tileable_noise(
    rng: np.random.Generator, size: int, octaves: tuple[int, ...], falloff: float = 0.5
) -> np.ndarray:
    """(size, size) float32 in [0, 1]: value noise summed over octaves (weight
    cells**-falloff), wrapped at the edges."""
    out = np.zeros((size, size), np.float32)
    total = 0.0
    for cells in octaves:
        grid = rng.random((cells, cells)).astype(np.float32)
        tiled = np.tile(grid, (3, 3))
        up = cv2.resize(tiled, (3 * size, 3 * size), interpolation=cv2.INTER_CUBIC)
        weight = 1.0 / cells**falloff
        out += weight * up[size : 2 * size, size : 2 * size]
        total += weight
    out /= total
    lo, hi = np.percentile(out, (1, 99))
    return np.clip((out - lo) / max(hi - lo, 1e-6), 0, 1)


def noise(rng: np.random.Generator, size: int = PROCEDURAL_SIZE_PX) -> np.ndarray:
    return _tileable_noise(rng, size, _octaves(size, (4, 8, 16, 32, 64, 128, 256)))


def _octaves(size: int, cells: tuple[int, ...]) -> tuple[int, ...]:
    """The octaves with cells of at least 4 px at this size."""
    return tuple(c for c in cells if size // c >= 4)


def checker(size: int = PROCEDURAL_SIZE_PX, squares: int = 8) -> np.ndarray:
    idx = (np.arange(size) * squares // size) % 2
    board = (idx[:, None] ^ idx[None, :]).astype(np.float32)
    return 0.15 + 0.85 * board


def bricks(
    rng: np.random.Generator, size: int = PROCEDURAL_SIZE_PX, rows: int = 8, per_row: int = 4
) -> np.ndarray:
    """Running-bond bricks with mortar, each brick its own shade, plus fine grain."""
    h = size // rows
    w = size // per_row
    img = np.empty((size, size), np.float32)
    shades = 0.45 + 0.4 * rng.random((rows, per_row))
    y = np.arange(size)[:, None]
    x = np.arange(size)[None, :]
    row = y // h
    shift = (row % 2) * (w // 2)
    col = ((x + shift) // w) % per_row
    img[:] = shades[row, col]
    joint = max(3, size // 85)  # mortar ~1.2% of the tile, as at 256 px
    mortar = ((y % h) < joint) | (((x + shift) % w) < joint)
    img[np.broadcast_to(mortar, img.shape)] = 0.9
    # the grain (equal weight down to 4 px) is what a close wall is seen by
    grain = _tileable_noise(rng, size, _octaves(size, (32, 64, 128, 256)), falloff=0.0)
    img += 0.3 * (grain - 0.5)
    return np.clip(img, 0, 1)


def photo(name: str) -> np.ndarray:
    """(512, 512) float32 gray from scikit-image's bundled photographs."""
    tex = getattr(skimage.data, name)()
    if tex.ndim == 3:
        tex = cv2.cvtColor(tex, cv2.COLOR_RGB2GRAY)
    return tex.astype(np.float32) / 255.0


def from_file(path: Path) -> np.ndarray:
    if not path.is_file():
        raise TextureError(f"texture file not found: {path}")
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise TextureError(f"texture file is not an image OpenCV can read: {path}")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def make_texture(
    kind: str, color_rgb: tuple[int, int, int], seed: int, file: Path | None = None
) -> np.ndarray:
    """(N, N, 3) uint8 RGB for a material; gray patterns are tinted by ``color_rgb``."""
    rng = np.random.default_rng(seed)
    if kind == "file":
        if file is None:
            raise TextureError("texture 'file' needs a file path")
        return from_file(file)
    if kind == "plain":
        gray = np.ones((8, 8), np.float32)
    elif kind == "noise":
        gray = 0.2 + 0.8 * noise(rng)
    elif kind == "checker":
        gray = checker()
    elif kind == "bricks":
        gray = bricks(rng)
    elif kind in PHOTO_TEXTURES:
        gray = photo(kind)
    else:
        raise TextureError(f"unknown texture kind {kind!r}")
    tint = np.asarray(color_rgb, np.float32) / 255.0
    return np.clip(gray[:, :, None] * tint * 255.0 + 0.5, 0, 255).astype(np.uint8)
