"""Where a mission goes: targets, the legs between them, and the vehicle's place on a leg.

Pure geometry in the autopilot's local frame (LOCAL_POSITION_NED: metres north and east of
its origin, which on ArduPilot and PX4 is where the position estimate started, normally the
take-off point). A target given by latitude/longitude is placed in that frame from one
GLOBAL_POSITION_INT / LOCAL_POSITION_NED pair taken at the same moment (an equirectangular
projection about it: within 0.1 % over a few kilometres, far below GPS error).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from beesight.control.types import Course

EARTH_RADIUS_M = 6_378_137.0  # WGS-84 equatorial radius


@dataclass(frozen=True)
class Target:
    """A place to fly to, in local NED metres, reached within ``radius_m``."""

    north_m: float
    east_m: float
    radius_m: float = 1.0
    label: str = ""

    @property
    def ne_m(self) -> tuple[float, float]:
        return (self.north_m, self.east_m)


@dataclass(frozen=True)
class GlobalTarget:
    """A place given by latitude and longitude (degrees, WGS-84)."""

    lat_deg: float
    lon_deg: float
    radius_m: float = 1.0
    label: str = ""

    def local(
        self, ref_lat_deg: float, ref_lon_deg: float, ref_ne_m: tuple[float, float]
    ) -> Target:
        """This target in the local frame, from a reference fix: the vehicle's latitude and
        longitude and, at the same moment, its local position ``ref_ne_m``."""
        dn = math.radians(self.lat_deg - ref_lat_deg) * EARTH_RADIUS_M
        de = (
            math.radians(self.lon_deg - ref_lon_deg)
            * EARTH_RADIUS_M
            * math.cos(math.radians(ref_lat_deg))
        )
        return Target(ref_ne_m[0] + dn, ref_ne_m[1] + de, self.radius_m, self.label)


def heading_error_rad(target_rad: float, heading_rad: float) -> float:
    """``target - heading`` wrapped to [-pi, pi): + is a turn to the right (clockwise)."""
    return (target_rad - heading_rad + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class Leg:
    """The straight line from where a leg began toward its target (or, given
    ``heading_rad``, along that heading: the target still ends the leg)."""

    start_ne_m: tuple[float, float]
    target: Target
    heading_rad: float | None = None

    @property
    def bearing_rad(self) -> float:
        """Direction of the line (0 north, + clockwise, NED yaw)."""
        if self.heading_rad is not None:
            return self.heading_rad
        dn = self.target.north_m - self.start_ne_m[0]
        de = self.target.east_m - self.start_ne_m[1]
        return math.atan2(de, dn) if (dn or de) else 0.0

    def to_go_m(self, position_ne_m) -> float:
        """Straight-line distance to the target."""
        return math.hypot(
            self.target.north_m - position_ne_m[0], self.target.east_m - position_ne_m[1]
        )

    def arrived(self, position_ne_m) -> bool:
        return self.to_go_m(position_ne_m) <= self.target.radius_m

    def cross_track_m(self, position_ne_m) -> float:
        """Signed distance from the line: + right of it (looking along the leg)."""
        b = self.bearing_rad
        dn = position_ne_m[0] - self.start_ne_m[0]
        de = position_ne_m[1] - self.start_ne_m[1]
        return -dn * math.sin(b) + de * math.cos(b)

    def along_to_go_m(self, position_ne_m) -> float:
        """How far the target still is along the line (negative once past it)."""
        b = self.bearing_rad
        dn = self.target.north_m - position_ne_m[0]
        de = self.target.east_m - position_ne_m[1]
        return dn * math.cos(b) + de * math.sin(b)

    def course(self, position_ne_m, yaw_rad: float) -> Course:
        """The leg as the controller reads it, in the vehicle's body axes: how far right of
        the line it is (the cross-track error seen along its right axis) and how far ahead
        the target is."""
        err = heading_error_rad(self.bearing_rad, yaw_rad)
        return Course(
            offset_right_m=self.cross_track_m(position_ne_m) * math.cos(err),
            to_go_m=max(0.0, self.along_to_go_m(position_ne_m)) * max(0.0, math.cos(err)),
        )
