"""Triangle meshes of a world: per vertex position (NED, m), outward normal, texture UV.

UVs are metres divided by the material's texture scale, so textures keep their physical size
on every face. Static geometry is batched per material; each moving obstacle gets its own
mesh around its placed position (the renderer adds its offset at time t).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from beesight.sitl.world.model import Box, Cylinder, World

FLOATS_PER_VERTEX = 8  # x y z, nx ny nz, u v
CYLINDER_SEGMENTS = 10  # triangles cost ~2.5 us each on llvmpipe
GROUND_MARGIN_M = 60.0


def _quad(p0, p1, p2, p3, normal, uv0, uv1, uv2, uv3) -> np.ndarray:
    """Two triangles (6 vertices) of a planar quad p0 p1 p2 p3 (any winding: ``build_mesh``
    makes every triangle counter-clockwise seen from its normal side)."""
    verts = []
    for p, uv in ((p0, uv0), (p1, uv1), (p2, uv2), (p0, uv0), (p2, uv2), (p3, uv3)):
        verts.append([*p, *normal, *uv])
    return np.array(verts, np.float32)


def box_triangles(box: Box, scale_m: float) -> np.ndarray:
    """(36, 8) vertices of an oriented box, at its placed (t = 0 offset-free) position."""
    length, width, height = box.size_m
    c, s = math.cos(math.radians(box.yaw_deg)), math.sin(math.radians(box.yaw_deg))
    ax = np.array([c, s, 0.0])  # along the box (north, east, down)
    ay = np.array([-s, c, 0.0])  # across
    centre = np.array([box.center_ne_m[0], box.center_ne_m[1], 0.0])
    d0, d1 = -box.base_m, -(box.base_m + height)  # bottom and top as NED down
    hl, hw = length / 2, width / 2

    def corner(i, j, down):
        return centre + i * hl * ax + j * hw * ay + np.array([0.0, 0.0, down])

    k = 1.0 / scale_m
    faces = []
    # four sides, each from its bottom edge (i, j) -> (i, j): outward normal and width
    sides = (
        ((1, -1), (1, 1), ax, width),
        ((-1, 1), (-1, -1), -ax, width),
        ((1, 1), (-1, 1), ay, length),
        ((-1, -1), (1, -1), -ay, length),
    )
    for (ia, ja), (ib, jb), normal, extent in sides:
        p0, p1 = corner(ia, ja, d0), corner(ib, jb, d0)
        p2, p3 = corner(ib, jb, d1), corner(ia, ja, d1)
        uv = ((0, 0), (extent * k, 0), (extent * k, height * k), (0, height * k))
        faces.append(_quad(p0, p1, p2, p3, normal, *uv))
    for down, normal in ((d1, (0.0, 0.0, -1.0)), (d0, (0.0, 0.0, 1.0))):
        p = [corner(-1, -1, down), corner(1, -1, down), corner(1, 1, down), corner(-1, 1, down)]
        uv = [((q[0]) * k, (q[1]) * k) for q in p]
        faces.append(_quad(*p, normal, *uv))
    return np.vstack(faces)


def cylinder_triangles(cyl: Cylinder, scale_m: float) -> np.ndarray:
    n = CYLINDER_SEGMENTS
    cn, ce = cyl.center_ne_m
    d0, d1 = -cyl.base_m, -(cyl.base_m + cyl.height_m)
    k = 1.0 / scale_m
    circumference = 2 * math.pi * cyl.radius_m
    faces = []
    for i in range(n):
        a0, a1 = 2 * math.pi * i / n, 2 * math.pi * (i + 1) / n
        q0 = (cn + cyl.radius_m * math.cos(a0), ce + cyl.radius_m * math.sin(a0))
        q1 = (cn + cyl.radius_m * math.cos(a1), ce + cyl.radius_m * math.sin(a1))
        am = (a0 + a1) / 2
        normal = (math.cos(am), math.sin(am), 0.0)
        u0, u1 = circumference * i / n * k, circumference * (i + 1) / n * k
        faces.append(
            _quad(
                (*q0, d0),
                (*q1, d0),
                (*q1, d1),
                (*q0, d1),
                normal,
                (u0, 0),
                (u1, 0),
                (u1, cyl.height_m * k),
                (u0, cyl.height_m * k),
            )
        )
        top = np.array(
            [
                [cn, ce, d1, 0, 0, -1, cn * k, ce * k],
                [*q0, d1, 0, 0, -1, q0[0] * k, q0[1] * k],
                [*q1, d1, 0, 0, -1, q1[0] * k, q1[1] * k],
            ],
            np.float32,
        )
        faces.append(top)
    return np.vstack(faces)


def plane_triangles(world: World, down_m: float, normal_down: float, scale_m: float) -> np.ndarray:
    """A horizontal plane over the world's extent plus a margin (ground or ceiling)."""
    (n0, n1), (e0, e1) = world.extent_ne_m
    n0, n1, e0, e1 = (
        n0 - GROUND_MARGIN_M,
        n1 + GROUND_MARGIN_M,
        e0 - GROUND_MARGIN_M,
        e1 + GROUND_MARGIN_M,
    )
    k = 1.0 / scale_m
    p = [(n0, e0, down_m), (n1, e0, down_m), (n1, e1, down_m), (n0, e1, down_m)]
    return _quad(*p, (0.0, 0.0, normal_down), *[(q[0] * k, q[1] * k) for q in p])


@dataclass(frozen=True, eq=False)
class MovingMesh:
    obstacle: Box | Cylinder
    material: str
    vertices: np.ndarray


@dataclass(frozen=True, eq=False)
class WorldMesh:
    static_by_material: dict[str, np.ndarray]
    moving: tuple[MovingMesh, ...]

    @property
    def triangle_count(self) -> int:
        n = sum(len(v) for v in self.static_by_material.values())
        n += sum(len(m.vertices) for m in self.moving)
        return n // 3


def build_mesh(world: World) -> WorldMesh:
    static: dict[str, list[np.ndarray]] = {}
    moving: list[MovingMesh] = []

    def scale(material: str) -> float:
        return world.materials[material].texture_scale_m

    for obstacle in (*world.boxes, *world.cylinders):
        s = scale(obstacle.material)
        tris = wind_to_normal(
            box_triangles(obstacle, s)
            if isinstance(obstacle, Box)
            else cylinder_triangles(obstacle, s)
        )
        if obstacle.motion is None:
            static.setdefault(obstacle.material, []).append(tris)
        else:
            moving.append(MovingMesh(obstacle, obstacle.material, tris))
    static.setdefault(world.ground_material, []).append(
        wind_to_normal(plane_triangles(world, 0.0, -1.0, scale(world.ground_material)))
    )
    if world.ceiling_height_m is not None and world.ceiling_material is not None:
        ceiling = plane_triangles(
            world, -world.ceiling_height_m, 1.0, scale(world.ceiling_material)
        )
        static.setdefault(world.ceiling_material, []).append(wind_to_normal(ceiling))
    return WorldMesh({m: np.vstack(v) for m, v in static.items()}, tuple(moving))


def wind_to_normal(vertices: np.ndarray) -> np.ndarray:
    """The triangles reordered to be counter-clockwise seen from the side their normal points
    to (right-handed NED), so that the renderer can cull back faces: half the fragments of a
    closed solid, about a third of the frame time on llvmpipe."""
    t = vertices.reshape(-1, 3, FLOATS_PER_VERTEX).copy()
    a, b, c = t[:, 0, :3], t[:, 1, :3], t[:, 2, :3]
    facing = np.einsum("ij,ij->i", np.cross(b - a, c - a), t[:, 0, 3:6])
    flip = facing < 0.0
    t[flip, 1], t[flip, 2] = t[flip, 2].copy(), t[flip, 1].copy()
    return t.reshape(-1, FLOATS_PER_VERTEX)
