"""World files, scripted motion and distance queries against hand-computed cases."""

import math

import numpy as np
import pytest

from beesight.config.errors import ConfigError
from beesight.sitl.world.files import builtin_world_names, load_world, parse_world
from beesight.sitl.world.geometry import WorldGeometry
from beesight.sitl.world.model import Box, Cylinder, Motion

BUILTIN = (
    "straight_corridor",
    "tapered_corridor",
    "turn_corridor",
    "side_openings_corridor",
    "zigzag",
    "maze",
    "pillars",
    "dynamic",
    "textureless_corridor",
    "dark_room",
)


def test_every_builtin_world_is_there_and_loads():
    assert set(BUILTIN) <= set(builtin_world_names())
    for name in BUILTIN:
        w = load_world(name)
        assert w.name == name and w.goal is not None and (w.boxes or w.cylinders)
    assert load_world("dynamic").moving, "the dynamic world has moving obstacles"


def _world(**extra):
    table = {"name": "t", "materials": {"m": {"texture": "checker"}}}
    table.update(extra)
    return parse_world(table, "t.toml")


def test_box_distances_hand_computed():
    # box 2 m (north) x 1 m (east) x 3 m high centred at (10, 0)
    w = _world(boxes=[{"center_ne_m": [10, 0], "size_m": [2, 1, 3], "label": "b"}])
    g = WorldGeometry(w)
    assert g.distance_m((5, 0, -1.5), 0.0) == pytest.approx(4.0)  # 9 - 5
    assert g.distance_m((10, 3, -1.5), 0.0) == pytest.approx(2.5)  # 3 - 0.5
    assert g.distance_m((10, 0, -5.0), 0.0) == pytest.approx(2.0)  # above: 5 - 3
    assert g.distance_m((12, 1.5, -1.5), 0.0) == pytest.approx(math.hypot(1, 1))  # corner
    assert g.distance_m((10, 0, -1.5), 0.0) == pytest.approx(-0.5)  # inside: negative
    assert g.nearest((5, 0, -1.5), 0.0).label == "b"


def test_rotated_wall_and_cylinder_distances():
    w = _world(
        walls=[{"from_ne_m": [0, 0], "to_ne_m": [10, 10], "height_m": 3, "thickness_m": 0.2}],
        cylinders=[{"center_ne_m": [0, 20], "radius_m": 0.5, "height_m": 2, "label": "p"}],
    )
    g = WorldGeometry(w)
    # point (5, 7): distance to the line n = e is |5 - 7| / sqrt 2, minus half the thickness
    assert g.distance_m((5, 7, -1), 0.0) == pytest.approx(2 / math.sqrt(2) - 0.1)
    assert g.distance_m((0, 23, -1), 0.0) == pytest.approx(2.5)
    assert g.nearest((0, 23, -1), 0.0).label == "p"
    assert g.distance_m((0, 20, -4), 0.0) == pytest.approx(2.0)  # above the 2 m pillar


def test_ground_and_ceiling_count_only_when_asked():
    w = _world(ceiling={"height_m": 3.0}, boxes=[{"center_ne_m": [100, 0], "size_m": [1, 1, 1]}])
    g = WorldGeometry(w)
    assert g.distance_m((0, 0, -1.0), 0.0, include_ground=True) == pytest.approx(1.0)
    assert g.nearest((0, 0, -2.5), 0.0, include_ground=True).label == "ceiling"
    assert g.distance_m((0, 0, -1.0), 0.0) > 90


def test_moving_obstacles_are_where_their_script_says():
    cycle = Motion("waypoints", ((4.0, 0.0), (4.0, 3.0)), speed_m_s=1.0)
    assert cycle.offset_at(2.0) == pytest.approx((2.0, 0.0))
    assert cycle.offset_at(5.5) == pytest.approx((4.0, 1.5))
    assert cycle.offset_at(12.0) == pytest.approx((0.0, 0.0))  # 4 + 3 + 5 back: one lap
    ping = Motion("waypoints", ((2.0, 0.0),), speed_m_s=1.0, loop="pingpong")
    assert ping.offset_at(3.0) == pytest.approx((1.0, 0.0))
    once = Motion(
        "velocity", velocity_ne_m_s=(-0.5, 0.0), duration_s=4.0, loop="none", start_delay_s=1.0
    )
    assert once.offset_at(0.5) == (0.0, 0.0)
    assert once.offset_at(3.0) == pytest.approx((-1.0, 0.0))
    assert once.offset_at(100.0) == pytest.approx((-2.0, 0.0))


def test_distance_follows_a_moving_obstacle():
    w = _world(
        boxes=[
            {
                "center_ne_m": [20, 0],
                "size_m": [1, 1, 2],
                "label": "car",
                "motion": {
                    "kind": "velocity",
                    "velocity_ne_m_s": [-1.0, 0.0],
                    "duration_s": 30.0,
                    "loop": "none",
                },
            }
        ]
    )
    g = WorldGeometry(w)
    assert g.distance_m((0, 0, -1), 0.0) == pytest.approx(19.5)
    assert g.distance_m((0, 0, -1), 10.0) == pytest.approx(9.5)
    assert w.obstacle_positions(10.0)["car"] == pytest.approx((10.0, 0.0))
    assert g.collides((0, 0, -1), 19.3, radius_m=0.3)
    assert not g.collides((0, 0, -1), 18.0, radius_m=0.3)


def test_dynamic_world_obstacle_comes_head_on():
    w = load_world("dynamic")
    crate = next(o for o in w.moving if o.label == "oncoming_crate")
    n0 = crate.center_at(0.0)[0]
    assert crate.center_at(12.0)[0] == pytest.approx(n0 - 0.6 * 10.0)


@pytest.mark.parametrize(
    ("extra", "key", "message"),
    [
        ({"spheres": [{"radius_m": 1}]}, "spheres", "unknown key"),
        (
            {"boxes": [{"center_ne_m": [0, 0], "size_m": [1, -1, 1]}]},
            "boxes[0].size_m",
            "no negative or zero sizes",
        ),
        (
            {"cylinders": [{"center_ne_m": [0, 0], "radius_m": -0.5, "height_m": 1}]},
            "cylinders[0].radius_m",
            "> 0",
        ),
        (
            {"materials": {"m": {"texture": "file", "file": "nope.png"}}},
            "materials.m.file",
            "texture file not found",
        ),
        ({"materials": {"m": {"texture": "marble"}}}, "materials.m.texture", "must be one of"),
        (
            {"boxes": [{"center_ne_m": [0, 0], "size_m": [1, 1, 1], "colour": "red"}]},
            "boxes[0].colour",
            "unknown key",
        ),
        (
            {"boxes": [{"center_ne_m": [0, 0], "size_m": [1, 1, 1], "material": "gold"}]},
            "boxes[0].material",
            "unknown material 'gold'",
        ),
        (
            {"walls": [{"from_ne_m": [0, 0], "to_ne_m": [0, 0], "height_m": 1}]},
            "walls[0].to_ne_m",
            "two different end points",
        ),
        (
            {
                "boxes": [
                    {"center_ne_m": [0, 0], "size_m": [1, 1, 1], "motion": {"kind": "teleport"}}
                ]
            },
            "boxes[0].motion.kind",
            "must be one of",
        ),
        ({"lighting": {"ambient": -1}}, "lighting.ambient", ">= 0"),
    ],
)
def test_bad_world_files_give_clear_errors(extra, key, message):
    with pytest.raises(ConfigError) as err:
        _world(**extra)
    msg = str(err.value)
    assert "t.toml" in msg and f"'{key}'" in msg and message in msg, msg


def test_world_file_errors_name_the_file(tmp_path):
    bad = tmp_path / "mine.toml"
    bad.write_text('name = "x"\n[[boxes]]\ncenter_ne_m = [0, 0]\n')
    with pytest.raises(ConfigError, match=r"mine.toml: key 'boxes\[0\].size_m': missing"):
        load_world(str(bad))
    with pytest.raises(ConfigError, match="no built-in world 'atlantis'"):
        load_world("atlantis")


def test_extent_covers_obstacles_and_their_paths():
    w = load_world("dynamic")
    (n0, n1), (e0, e1) = w.extent_ne_m
    assert n0 < -2 and n1 > 34 and e0 < -2 and e1 > 2
    assert isinstance(w.boxes[0], Box) and not any(isinstance(b, Cylinder) for b in w.boxes)


def _sphere_trace(g, origin, direction, t_s, max_m=5.0):
    """The reference: march along the ray by the signed distance (exact, slow)."""
    (n0, e0, d0), (dn, de), s = origin, direction, 0.0
    for _ in range(20000):
        d = g.distance_m((n0 + s * dn, e0 + s * de, d0), t_s)
        if d < 1e-6:
            return s
        s += d
        if s >= max_m:
            return math.inf
    raise AssertionError("did not converge")


@pytest.mark.parametrize("world", ["maze", "trunks", "dynamic", "furniture_hallway"])
def test_ray_cast_matches_sphere_tracing_on_the_distance_field(world):
    """Rotated boxes, cylinders, moving obstacles, rays from inside and beside them."""
    w = load_world(world)
    g = WorldGeometry(w)
    rng = np.random.default_rng(1)
    n0, e0, _ = w.start.position_ned_m
    hits = 0
    for _ in range(80):
        origin = (n0 + rng.uniform(-2, 20), e0 + rng.uniform(-3, 3), -rng.uniform(0.3, 2.5))
        a, t = rng.uniform(0, 2 * math.pi), rng.uniform(0, 20)
        direction = (math.cos(a), math.sin(a))
        ref = _sphere_trace(g, origin, direction, t)
        got = g.ray_m(origin, direction, t)
        got = got if got < 5.0 else math.inf
        if math.isinf(ref):
            assert math.isinf(got), (origin, a, t)
        else:
            hits += 1
            assert got == pytest.approx(ref, abs=1e-4), (origin, a, t)
    assert hits >= 5  # the rays do hit things (trunks is sparse)
