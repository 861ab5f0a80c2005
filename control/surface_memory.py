"""The frontal stage's memory: the surface points measured ahead over the last stretch of
flight, in the vehicle's frame (X right, Z forward, the sigma of Z), moved with its motion,
forgotten by the distance flown since they were seen, and read as depth profiles."""

from __future__ import annotations

import numpy as np

from beesight.control.depth_profile import CREDIBLE, SIDE_SAFE_M, DepthProfile

MAX_POINTS = 4000
MEMORY_MAX_S = 12.0  # however still the vehicle, a point older than this is forgotten
MIN_AHEAD_M = 0.3  # nearer surfaces are beside the camera (out of view), not in the path
BESIDE_KEEP_M = 1.5  # points this near, outside the swept band, are kept until passed: they
# are leaving the view, cannot be measured again, and are what closes a side


class SurfaceMemory:
    """Remembered surface points; ``move`` each frame, then ``add`` the new ones."""

    def __init__(self) -> None:
        self.clear()

    def clear(self) -> None:
        self.x = np.empty(0, np.float32)
        self.z = np.empty(0, np.float32)
        self.sz = np.empty(0, np.float32)
        self.t = np.empty(0, np.float64)
        self.seen_at_m = np.empty(0, np.float64)

    @property
    def count(self) -> int:
        return int(self.z.size)

    def move(
        self,
        forward_m: float,
        right_m: float,
        travel_m: float,
        timestamp_s: float,
        memory_m: float,
        half_width_m: float,
    ) -> None:
        """The vehicle moved ``forward_m``, ``right_m`` (``travel_m`` flown in all): move the
        points, and forget those seen more than ``memory_m`` of flight ago (a held vehicle
        measures nothing new, and what it saw is still there) but those leaving the view
        beside the swept band, and any older than ``MEMORY_MAX_S``."""
        if not self.z.size:
            return
        self.x = self.x - np.float32(right_m)
        self.z = self.z - np.float32(forward_m)
        fresh = travel_m - self.seen_at_m <= memory_m
        leaving = (self.z < BESIDE_KEEP_M) & (np.abs(self.x) > half_width_m)
        keep = (fresh | leaving) & (self.z > -0.5)
        keep &= timestamp_s - self.t <= MEMORY_MAX_S
        self.x, self.z, self.sz = self.x[keep], self.z[keep], self.sz[keep]
        self.t, self.seen_at_m = self.t[keep], self.seen_at_m[keep]

    def add(self, x, z, sz, timestamp_s: float, travel_m: float) -> None:
        """This frame's points (the newest ``MAX_POINTS`` are kept)."""
        n = -MAX_POINTS
        self.x = np.concatenate([self.x, x])[n:]
        self.z = np.concatenate([self.z, z])[n:]
        self.sz = np.concatenate([self.sz, sz])[n:]
        self.t = np.concatenate([self.t, np.full(z.size, timestamp_s)])[n:]
        self.seen_at_m = np.concatenate([self.seen_at_m, np.full(z.size, travel_m)])[n:]

    def profiles(self) -> tuple[DepthProfile, DepthProfile]:
        """(ahead, beside): the profile of the credible points in view ahead (a point's sigma
        at most ``CREDIBLE`` of the distance left to it), and of those beside the path too
        (against at least ``SIDE_SAFE_M``: what passes beside is kept as it leaves the view,
        while a far, noisy measurement carried close is not a surface beside)."""
        front = (self.z >= MIN_AHEAD_M) & (self.sz <= CREDIBLE * self.z)
        beside = self.sz <= CREDIBLE * np.maximum(self.z, np.float32(SIDE_SAFE_M))
        return (
            DepthProfile.of(self.x[front], self.z[front]),
            DepthProfile.of(self.x[beside], self.z[beside]),
        )
