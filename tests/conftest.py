"""Shared fixtures, and each test's level as a marker from its folder: ``tests/unit`` (no SITL
extra, no sockets, seconds: ``pytest -m unit`` or ``pytest tests/unit``), ``tests/adapters``
(loopback peers, stand-ins, the renderer), ``tests/flights`` (lockstep and process flights)."""

from pathlib import Path

import cv2
import pytest

cv2.setNumThreads(1)
LEVELS = ("unit", "adapters", "flights")


def pytest_collection_modifyitems(config, items):
    for item in items:
        level = Path(str(item.fspath)).parent.name
        if level in LEVELS:
            item.add_marker(getattr(pytest.mark, level))


@pytest.fixture(scope="session")
def textures():
    """The photographic test textures at the paper's 320x200 (the SITL extra's scikit-image)."""
    from beesight.sitl.render.synthetic import PHOTO_TEXTURES, photo_texture

    return {name: photo_texture(name) for name in PHOTO_TEXTURES}
