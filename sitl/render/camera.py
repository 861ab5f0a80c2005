"""The virtual camera: renders the world from a vehicle pose into timestamped Frames."""

from __future__ import annotations

import numpy as np

from beesight.sitl.config import SimCameraConfig
from beesight.sitl.render.renderer import Rendered, Renderer, Sensor
from beesight.sitl.world.model import World
from beesight.vision.config import CameraConfig
from beesight.vision.frames import rotation_world_from_body
from beesight.vision.types import Frame


class VirtualCamera:
    """A forward camera on the vehicle. Its sensor (exposure gain, Gaussian noise) is applied
    in the fragment shader; each frame's noise seed is drawn from ``rng``, so a run repeats
    exactly from its seed."""

    def __init__(
        self, world: World, camera: CameraConfig, sim: SimCameraConfig, rng: np.random.Generator
    ) -> None:
        self.intrinsics = camera.intrinsics()
        self.sim = sim
        self.rng = rng
        self.renderer = Renderer(
            world, self.intrinsics, sim.near_m, sim.far_m, sim.anisotropy, sim.llvmpipe_threads
        )
        self._index = 0

    def render(
        self,
        position_ned_m,
        roll_rad: float,
        pitch_rad: float,
        yaw_rad: float,
        t_s: float,
        depth: bool = False,
    ) -> Rendered:
        r = rotation_world_from_body(roll_rad, pitch_rad, yaw_rad)
        noise = self.sim.noise_std_grey
        seed = int(self.rng.integers(2**32)) if noise > 0.0 else 0
        sensor = Sensor(self.sim.exposure_gain, noise, seed)
        return self.renderer.render(position_ned_m, r, t_s, depth=depth, sensor=sensor)

    def capture(
        self, position_ned_m, roll_rad: float, pitch_rad: float, yaw_rad: float, t_s: float
    ) -> Frame:
        frame = Frame(
            self.render(position_ned_m, roll_rad, pitch_rad, yaw_rad, t_s).bgr, t_s, self._index
        )
        self._index += 1
        return frame

    def release(self) -> None:
        self.renderer.release()
