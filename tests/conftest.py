import cv2
import pytest

from beesight.sitl.render.synthetic import PHOTO_TEXTURES, photo_texture

cv2.setNumThreads(1)


@pytest.fixture(scope="session")
def textures():
    """The photographic test textures at the paper's 320x200."""
    return {name: photo_texture(name) for name in PHOTO_TEXTURES}
