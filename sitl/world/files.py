"""World files (TOML) -> :class:`sitl.world.model.World`, with errors naming the file and key.

Layout (see config/worlds/*.toml for complete examples):

    name = "straight_corridor"
    description = "..."
    [start]     position_ned_m = [0, 0, -1.5], yaw_deg = 0
    [goal]      center_ne_m = [30, 0], radius_m = 1.5, time_limit_s (the default duration)
    [lighting]  ambient, directional, direction_ned, sky_rgb
    [ground]    material = "floor"
    [ceiling]   height_m = 3.0, material = "roof"           (optional)
    [materials.NAME]  texture, color_rgb, texture_scale_m, seed, file
    [[walls]]     from_ne_m, to_ne_m, thickness_m, height_m, base_m, material, label, motion
    [[boxes]]     center_ne_m, size_m = [length, width, height], yaw_deg, base_m, ...
    [[cylinders]] center_ne_m, radius_m, height_m, base_m, material, label, motion
    motion = { kind = "waypoints", waypoints_ne_m = [[..], ..], speed_m_s, loop, start_delay_s }
           | { kind = "velocity", velocity_ne_m_s = [vn, ve], duration_s, loop, start_delay_s }
"""

from __future__ import annotations

import math
from pathlib import Path

from beesight.config.errors import ConfigError
from beesight.config.reader import TableReader
from beesight.config.schema import CONFIG_DIR, read_toml
from beesight.sitl.world.model import (
    Box,
    Cylinder,
    Goal,
    Lighting,
    Material,
    Motion,
    Start,
    World,
    wall_box,
)

WORLDS_DIR = CONFIG_DIR / "worlds"
TEXTURE_KINDS = ("noise", "checker", "bricks", "plain", "brick", "grass", "gravel", "file")
SHAPES = ("walls", "boxes", "cylinders")
_TOP_KEYS = {
    "name",
    "description",
    "start",
    "goal",
    "lighting",
    "ground",
    "ceiling",
    "materials",
    *SHAPES,
}


def _motion(r: TableReader) -> Motion:
    r = r.sub(
        "motion",
        {
            "kind",
            "waypoints_ne_m",
            "speed_m_s",
            "velocity_ne_m_s",
            "duration_s",
            "loop",
            "start_delay_s",
        },
    )
    kind = r.string("kind", choices=("waypoints", "velocity"))
    loop = r.string("loop", "cycle", choices=("cycle", "pingpong", "none"))
    delay = r.number("start_delay_s", 0.0, ge=0.0)
    if kind == "waypoints":
        pts = r.raw("waypoints_ne_m")
        if not isinstance(pts, list) or not pts:
            raise r.error("waypoints_ne_m", "must be a non-empty list of [north, east] offsets")
        waypoints = []
        for i, p in enumerate(pts):
            ok = (
                isinstance(p, list)
                and len(p) == 2
                and all(isinstance(x, int | float) and not isinstance(x, bool) for x in p)
            )
            if not ok:
                raise r.error(f"waypoints_ne_m[{i}]", f"must be [north, east]; got {p!r}")
            waypoints.append((float(p[0]), float(p[1])))
        return Motion(
            "waypoints",
            tuple(waypoints),
            r.number("speed_m_s", 1.0, gt=0.0),
            loop=loop,
            start_delay_s=delay,
        )
    return Motion(
        "velocity",
        velocity_ne_m_s=r.vector("velocity_ne_m_s", 2),
        duration_s=r.number("duration_s", gt=0.0),
        loop=loop,
        start_delay_s=delay,
    )


def _material(name: str, r: TableReader, world_dir: Path) -> Material:
    texture = r.string("texture", "noise", choices=TEXTURE_KINDS)
    file = None
    if texture == "file":
        rel = r.string("file")
        path = (world_dir / rel) if not Path(rel).is_absolute() else Path(rel)
        if not path.is_file():
            raise r.error("file", f"texture file not found: {path}")
        file = str(path)
    elif r.has("file"):
        raise r.error("file", 'only used with texture = "file"')
    color = r.vector("color_rgb", 3, (200, 200, 200), ge=0.0)
    if any(c > 255 for c in color):
        raise r.error("color_rgb", f"every item must be <= 255; got {list(color)}")
    return Material(
        name,
        texture,
        tuple(int(c) for c in color),
        r.number("texture_scale_m", 2.0, gt=0.0),
        r.integer("seed", 0),
        file,
    )


def _materials(top: TableReader, table: dict, source: str, world_dir: Path) -> dict:
    materials: dict[str, Material] = {"default": Material("default")}
    if top.has("materials"):
        raw_mats = table["materials"]
        names = set(raw_mats) if isinstance(raw_mats, dict) else set()
        mats = TableReader(raw_mats, "materials", source, names)
        for name in mats.table:
            mr = mats.sub(name, {"texture", "color_rgb", "texture_scale_m", "seed", "file"})
            materials[name] = _material(name, mr, world_dir)
    return materials


def _material_of(materials: dict, r: TableReader, default: str = "default") -> str:
    m = r.string("material", default)
    if m not in materials:
        raise r.error(
            "material", f"unknown material {m!r}; defined: {', '.join(sorted(materials))}"
        )
    return m


_COMMON = {"material", "label", "motion", "base_m"}
_SHAPE_KEYS = {
    "walls": _COMMON | {"from_ne_m", "to_ne_m", "thickness_m", "height_m"},
    "boxes": _COMMON | {"center_ne_m", "size_m", "yaw_deg"},
    "cylinders": _COMMON | {"center_ne_m", "radius_m", "height_m"},
}


def _shape(shape: str, r: TableReader, label: str, materials: dict) -> Box | Cylinder:
    """One ``[[walls]]``, ``[[boxes]]`` or ``[[cylinders]]`` table."""
    motion = _motion(r) if r.has("motion") else None
    label = r.string("label", label)
    base = r.number("base_m", 0.0, ge=0.0)
    if shape == "walls":
        a, b = r.vector("from_ne_m", 2), r.vector("to_ne_m", 2)
        if a == b:
            raise r.error("to_ne_m", "a wall needs two different end points")
        thickness, height = r.number("thickness_m", 0.2, gt=0.0), r.number("height_m", gt=0.0)
        return wall_box(a, b, thickness, height, _material_of(materials, r), motion, base, label)
    if shape == "boxes":
        return Box(
            r.vector("center_ne_m", 2),
            r.vector("size_m", 3, gt=0.0),
            r.number("yaw_deg", 0.0),
            base,
            _material_of(materials, r),
            motion,
            label,
        )
    return Cylinder(
        r.vector("center_ne_m", 2),
        r.number("radius_m", gt=0.0),
        r.number("height_m", gt=0.0),
        base,
        _material_of(materials, r),
        motion,
        label,
    )


def _shapes(top: TableReader, source: str, materials: dict) -> tuple[list, list]:
    boxes: list[Box] = []
    cylinders: list[Cylinder] = []
    for shape in SHAPES:
        items = top.raw(shape, [])
        if not isinstance(items, list):
            raise top.error(shape, "must be an array of tables ([[" + shape + "]])")
        for i, item in enumerate(items):
            key = f"{shape}[{i}]"
            made = _shape(shape, TableReader(item, key, source, _SHAPE_KEYS[shape]), key, materials)
            (cylinders if isinstance(made, Cylinder) else boxes).append(made)
    return boxes, cylinders


def _lighting(top: TableReader) -> Lighting:
    lighting = Lighting()
    if not top.has("lighting"):
        return lighting
    lr = top.sub("lighting", {"ambient", "directional", "direction_ned", "sky_rgb"})
    direction = lr.vector("direction_ned", 3, lighting.direction_ned)
    if math.hypot(*direction) == 0:
        raise lr.error("direction_ned", "must not be the zero vector")
    return Lighting(
        lr.number("ambient", lighting.ambient, ge=0.0, le=2.0),
        lr.number("directional", lighting.directional, ge=0.0, le=2.0),
        direction,
        tuple(int(c) for c in lr.vector("sky_rgb", 3, lighting.sky_rgb, ge=0.0)),
    )


def _start_and_goal(top: TableReader) -> tuple[Start, Goal | None]:
    start = Start()
    if top.has("start"):
        sr = top.sub("start", {"position_ned_m", "yaw_deg"})
        start = Start(
            sr.vector("position_ned_m", 3, start.position_ned_m), sr.number("yaw_deg", 0.0)
        )
    goal = None
    if top.has("goal"):
        gr = top.sub("goal", {"center_ne_m", "radius_m", "gate_half_width_m", "time_limit_s"})
        gate = gr.number("gate_half_width_m", 0.0, ge=0.0)
        goal = Goal(
            gr.vector("center_ne_m", 2),
            gr.number("radius_m", 1.5, gt=0.0),
            gate_half_width_m=gate or None,
            from_ne_m=(start.position_ned_m[0], start.position_ned_m[1]),
            time_limit_s=gr.number("time_limit_s", gt=0.0) if gr.has("time_limit_s") else None,
        )
    return start, goal


def parse_world(table: dict, source: str, world_dir: Path | None = None) -> World:
    top = TableReader(table, "", source, _TOP_KEYS)
    materials = _materials(top, table, source, world_dir or Path(source).parent)
    boxes, cylinders = _shapes(top, source, materials)
    ground_material = "default"
    if top.has("ground"):
        ground_material = _material_of(materials, top.sub("ground", {"material"}))
    ceiling_h = ceiling_mat = None
    if top.has("ceiling"):
        cr = top.sub("ceiling", {"height_m", "material"})
        ceiling_h, ceiling_mat = cr.number("height_m", gt=0.0), _material_of(materials, cr)
    start, goal = _start_and_goal(top)
    return World(
        name=top.string("name"),
        description=top.string("description", ""),
        materials=materials,
        boxes=tuple(boxes),
        cylinders=tuple(cylinders),
        ground_material=ground_material,
        ceiling_height_m=ceiling_h,
        ceiling_material=ceiling_mat,
        lighting=_lighting(top),
        start=start,
        goal=goal,
        source=source,
        extent_ne_m=_extent(boxes, cylinders, start, goal),
    )


def _extent(boxes, cylinders, start: Start, goal: Goal | None):
    """(north range, east range) covering everything, moving obstacles' paths included."""
    ns, es = [start.position_ned_m[0]], [start.position_ned_m[1]]
    if goal is not None:
        ns.append(goal.center_ne_m[0])
        es.append(goal.center_ne_m[1])
    for o in (*boxes, *cylinders):
        centres = [o.center_ne_m]
        if o.motion is not None:
            centres += [o.center_at(0.5 * t) for t in range(240)]
        if isinstance(o, Box):
            c, s = math.cos(math.radians(o.yaw_deg)), math.sin(math.radians(o.yaw_deg))
            hl, hw = o.size_m[0] / 2, o.size_m[1] / 2
            corners = [
                (i * hl * c - j * hw * s, i * hl * s + j * hw * c) for i in (-1, 1) for j in (-1, 1)
            ]
        else:
            corners = [(-o.radius_m, -o.radius_m), (o.radius_m, o.radius_m)]
        for cn, ce in centres:
            ns += [cn + dn for dn, _ in corners]
            es += [ce + de for _, de in corners]
    margin = 3.0
    return ((min(ns) - margin, max(ns) + margin), (min(es) - margin, max(es) + margin))


def world_path(name_or_path: str) -> Path:
    if "/" not in name_or_path and not name_or_path.endswith(".toml"):
        return WORLDS_DIR / f"{name_or_path}.toml"
    return Path(name_or_path)


def builtin_world_names() -> tuple[str, ...]:
    return tuple(sorted(p.stem for p in WORLDS_DIR.glob("*.toml")))


def load_world(name_or_path: str) -> World:
    """A built-in world by name (config/worlds/NAME.toml) or a world file by path."""
    path = world_path(name_or_path)
    if not path.is_file() and "/" not in name_or_path and not name_or_path.endswith(".toml"):
        raise ConfigError(
            f"no built-in world {name_or_path!r}; built-in: {', '.join(builtin_world_names())}",
            source=str(path),
        )
    return parse_world(read_toml(path), str(path), path.parent)
