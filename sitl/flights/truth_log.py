"""What only the SITL knows, beside the companion's logs: the world's outline and the clock
and frame that tie its truth to the companion's logs (``sitl.json``, read by the report), and
in the lockstep flight's ``flight.mcap`` the world as a 3-D scene and the truth pose."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import foxglove
from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel
from foxglove.messages import (
    Color,
    CubePrimitive,
    CylinderPrimitive,
    FrameTransform,
    FrameTransforms,
    Pose,
    SceneEntity,
    SceneUpdate,
    Timestamp,
    Vector3,
)
from mcap.reader import make_reader

from beesight.companion.telemetry.layout import CLOCK_METADATA, FRAME_ODOM, MCAP_FILE
from beesight.companion.telemetry.messages import flu_vector, flu_yaw_quaternion
from beesight.sitl.world.map import _box_corners_en
from beesight.sitl.world.model import World

SITL_FILE = "sitl.json"
TRUTH_MCAP = "truth.mcap"  # a process run's, in sitl/
FRAME_WORLD = "world"
FRAME_TRUTH = "truth"
TOPIC_WORLD = "/sitl/world"
TOPIC_TRUTH = "/sitl/truth_tf"


def _hex(world: World, material: str) -> str:
    r, g, b = world.materials[material].color_rgb
    return f"#{r:02x}{g:02x}{b:02x}"


def world_outline(world: World, t_s: float = 0.0) -> dict:
    """The world top-down: box footprints and cylinders (north, east, m), start, goal."""
    boxes = [
        {
            "label": b.label,
            "corners_ne_m": [
                (round(n, 3), round(e, 3)) for e, n in _box_corners_en(b, b.center_at(t_s))
            ],
            "color": _hex(world, b.material),
            "moving": b.motion is not None,
        }
        for b in world.boxes
    ]
    cylinders = [
        {
            "label": c.label,
            "center_ne_m": c.center_at(t_s),
            "radius_m": c.radius_m,
            "color": _hex(world, c.material),
            "moving": c.motion is not None,
        }
        for c in world.cylinders
    ]
    goal = None
    if world.goal is not None:
        g = world.goal
        goal = {"center_ne_m": g.center_ne_m, "radius_m": g.radius_m}
        if g.gate_half_width_m is not None:
            goal = {"gate_ne_m": g.gate_ends_ne_m()}
    return {
        "name": world.name,
        "description": world.description,
        "extent_ne_m": world.extent_ne_m,
        "start_ne_m": world.start.position_ned_m[:2],
        "start_yaw_deg": world.start.yaw_deg,
        "goal": goal,
        "boxes": boxes,
        "cylinders": cylinders,
    }


def write_sitl_json(
    out: Path, world: World, clock_offset_s: float | None, origin_ne_m, kind: str
) -> None:
    """``sitl.json``: the world, ``clock_offset_s`` (truth time + it = the companion's clock;
    None: the clocks are not tied), ``origin_ne_m`` (the autopilot's local origin in the
    world) and the ``kind`` of flight (lockstep, processes, firmware)."""
    record = {
        "kind": kind,
        "clock_offset_s": clock_offset_s,
        "origin_ne_m": None if origin_ne_m is None else list(origin_ne_m),
        "world": world_outline(world),
    }
    (out / SITL_FILE).write_text(json.dumps(record, indent=1))


def _rgba(hex_color: str, alpha: float = 0.8) -> Color:
    r, g, b = (int(hex_color[i : i + 2], 16) / 255 for i in (1, 3, 5))
    return Color(r=r, g=g, b=b, a=alpha)


class TruthLog:
    """Per frame of a lockstep flight, into the companion's MCAP: the world scene (moving
    obstacles where they are) and the truth pose; ``world`` in Foxglove's FLU (x north, y
    west, z up), the autopilot's ``odom`` frame at ``origin_ne_m``."""

    def __init__(self, context, ns: Callable[[float], int], world: World, origin_ned_m) -> None:
        """``ns``: a time on the clock given to :meth:`on_frame` as log-time nanoseconds."""
        self.ns, self.world, self.origin = ns, world, origin_ned_m
        self.scene = SceneUpdateChannel(TOPIC_WORLD, context=context)
        self.tf = FrameTransformsChannel(TOPIC_TRUTH, context=context)
        self._first = True

    def _entities(self, t_s: float, stamp: Timestamp, moving: bool) -> list[SceneEntity]:
        out = []
        for k, b in enumerate(self.world.boxes):
            if (b.motion is not None) != moving and not self._first:
                continue
            n, e = b.center_at(t_s)
            cube = CubePrimitive(
                pose=Pose(
                    position=flu_vector((n, e, -(b.base_m + b.size_m[2] / 2))),
                    orientation=flu_yaw_quaternion(math.radians(b.yaw_deg)),
                ),
                size=Vector3(x=b.size_m[0], y=b.size_m[1], z=b.size_m[2]),
                color=_rgba(_hex(self.world, b.material)),
            )
            out.append(
                SceneEntity(timestamp=stamp, frame_id=FRAME_WORLD, id=f"box{k}", cubes=[cube])
            )
        for k, c in enumerate(self.world.cylinders):
            if (c.motion is not None) != moving and not self._first:
                continue
            n, e = c.center_at(t_s)
            cyl = CylinderPrimitive(
                pose=Pose(
                    position=flu_vector((n, e, -(c.base_m + c.height_m / 2))),
                    orientation=flu_yaw_quaternion(0.0),
                ),
                size=Vector3(x=2 * c.radius_m, y=2 * c.radius_m, z=c.height_m),
                bottom_scale=1.0,
                top_scale=1.0,
                color=_rgba(_hex(self.world, c.material)),
            )
            out.append(
                SceneEntity(timestamp=stamp, frame_id=FRAME_WORLD, id=f"cyl{k}", cylinders=[cyl])
            )
        return out

    def on_frame(self, clock_s: float, world_t_s: float, state) -> None:
        """``clock_s`` on the companion's clock, ``world_t_s`` the world's time, ``state``
        the truth (:class:`VehicleState`)."""
        t = self.ns(clock_s)
        stamp = Timestamp(sec=t // 1_000_000_000, nsec=t % 1_000_000_000)
        entities = self._entities(world_t_s, stamp, moving=True)
        if entities:
            self.scene.log(SceneUpdate(entities=entities), log_time=t)
        n, e, d = state.position_ned_m
        transforms = [
            FrameTransform(
                timestamp=stamp,
                parent_frame_id=FRAME_WORLD,
                child_frame_id=FRAME_TRUTH,
                translation=flu_vector((n, e, d)),
                rotation=flu_yaw_quaternion(state.yaw_rad),
            )
        ]
        if self._first:
            on, oe, od = self.origin
            transforms.append(
                FrameTransform(
                    timestamp=stamp,
                    parent_frame_id=FRAME_WORLD,
                    child_frame_id=FRAME_ODOM,
                    translation=flu_vector((on, oe, od)),
                    rotation=flu_yaw_quaternion(0.0),
                )
            )
        self.tf.log(FrameTransforms(transforms=transforms), log_time=t)
        self._first = False


class _State:
    """A trajectory.csv row as the truth state TruthLog reads."""

    def __init__(self, row: dict) -> None:
        self.position_ned_m = (row["north_m"], row["east_m"], row["down_m"])
        self.yaw_rad = row["yaw_rad"]


def unix_minus_sitl_s(sitl_dir: Path) -> float | None:
    """Unix time minus the SITL's clock, from its journal's first event (None: no journal)."""
    try:
        with open(sitl_dir / "events.jsonl") as fh:
            first = json.loads(fh.readline())
        return float(first["unix_s"]) - float(first["t_s"])
    except (OSError, ValueError, KeyError):
        return None


def unix_minus_companion_s(fly_dir: Path) -> float | None:
    """Unix time minus the companion's loop clock, from its flight.mcap's clock metadata."""
    try:
        with open(fly_dir / MCAP_FILE, "rb") as fh:
            for record in make_reader(fh).iter_metadata():
                if record.name == CLOCK_METADATA:
                    return float(record.metadata["unix_minus_clock_s"])
    except (OSError, ValueError, KeyError):
        return None
    return None


def write_truth_mcap(
    path: Path, world: World, traj: list[dict], unix_minus_t_s: float, origin_ned_m
) -> None:
    """A process run's truth (its trajectory.csv) as an MCAP on Unix time, to open in
    Foxglove beside the companion's flight.mcap: the world scene and the truth pose."""
    ctx = foxglove.Context()
    writer = foxglove.open_mcap(path, allow_overwrite=True, context=ctx)
    try:
        log = TruthLog(ctx, lambda t: int((t + unix_minus_t_s) * 1e9), world, origin_ned_m)
        for row in traj:
            log.on_frame(row["t_s"], row["t_s"], _State(row))
    finally:
        writer.close()
