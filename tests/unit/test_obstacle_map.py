"""The local obstacle map (control.obstacle_map) and the checks of every move against it
(control.map_check): pure, with hand-made frames in the body frame."""

from __future__ import annotations

import math

import numpy as np
import pytest

from beesight.companion.loop.map_log import MapLog, replay
from beesight.control.config import FrontalConfig
from beesight.control.map_check import MapCheck
from beesight.control.obstacle_map import CELL_M, HALF_CELLS, ObstacleMap
from beesight.control.types import Guard, Pose

RADIUS_M = 0.45


def new_map(allowance_m: float = 0.2, lane_keep_s: float = 10.0) -> ObstacleMap:
    return ObstacleMap(RADIUS_M, allowance_m, lane_keep_s)


def view(depth_m: float = 4.0, n: int = 120):
    """Samples measured across the whole view (the ground ahead, at ``depth_m``): the
    camera's free rays reach that far in every direction."""
    tan = np.linspace(-0.95, 0.95, n).astype(np.float32)
    return tan, np.full(n, depth_m, np.float32)


def wall_in_view(right_m: float, from_m: float, to_m: float):
    """Surface points of a wall parallel to the path at ``right_m`` (+ right), between
    forward ``from_m`` and ``to_m``, where the 90-degree view sees it (forward > |right|)."""
    z = np.arange(max(from_m, abs(right_m) + 0.05), to_m, 0.05, dtype=np.float32)
    x = np.full(z.size, right_m, np.float32)
    return x, z, np.full(z.size, 0.03, np.float32)


def fly(m: ObstacleMap, north_from: float, north_to: float, surface_at, t0: float = 0.0):
    """Fly north 0.1 m a frame; ``surface_at(north)`` gives the frame's body-frame points."""
    t = t0
    for north in np.arange(north_from, north_to, 0.1):
        t += 0.1
        m.update(Pose(float(north), 0.0, 0.0), t, surface_at(north), view())
    return t


def test_a_wall_seen_8_m_back_is_still_there_when_beside():
    """Flown 10 m along a wall 1.0 m to the right, then held a minute seeing none of it: the
    right is closed beside the vehicle (last seen ~1 m of flight back, at the view's edge)
    and 8 m back, where the surface memory forgot it after 1.5 m of flight or 12 s; the left
    stays open."""
    m = new_map()
    t = fly(m, 0.0, 10.05, lambda north: wall_in_view(1.0, 1.0, 5.0))
    for north in (10.0, 2.0):
        here = Pose(north, 0.0, 0.0)
        m.update(Pose(10.0, 0.0, 0.0), t + 60.0, None, view())  # a minute later, held still
        right, right_seen = m.clearance_m(here, 0.0, 1.0)
        assert right <= 0.6 and right_seen <= 0.6, (north, right, right_seen)
    left, _ = m.clearance_m(Pose(10.0, 0.0, 0.0), 0.0, -1.0)
    assert left > 2.0, left


def test_a_column_beside_out_of_view_closes_that_side():
    """A column (0.3 m across) seen 3 m ahead and 0.9 m right: flown up beside it, out of the
    view, a sidestep right is stopped short of it; with no map it would not be."""
    m = new_map()

    def column(north):
        z = 3.0 - north
        if z < 1.0:  # leaving the view at 45 degrees
            return None
        x = np.repeat(np.array([0.75, 0.9, 1.05], np.float32), 4)
        return x, np.full(x.size, z, np.float32), np.full(x.size, 0.03, np.float32)

    fly(m, 0.0, 3.0, column)
    here = Pose(3.0, 0.0, 0.0)
    right, _ = m.clearance_m(here, 0.0, 1.0)
    left, left_seen = m.clearance_m(here, 0.0, -1.0)
    assert right <= 0.9 - 0.15 - RADIUS_M + 0.1, right
    assert left_seen > 2.0, left_seen
    cfg = FrontalConfig()
    check = MapCheck(cfg)
    check.map, check.pose = m, here
    check.clear = check.clear.__class__(right, left, 2.5, 2.5, right, left_seen, 2.5)
    _, r, g = check.bound(0.0, 0.7, Guard.NORMAL)
    assert 0.0 < r < 0.5 and g is Guard.EVADING_AHEAD, r  # what stops within ~0.3 m
    assert check.bound(0.0, -0.7, Guard.NORMAL)[1] == -0.7


def test_space_never_seen_blocks_a_sideways_move_beyond_the_allowance():
    """At the start only the vehicle's own place is known: a sidestep may go the allowance
    into the unknown (or, something coming, anywhere not known to be a surface); once the
    camera has seen the space beside (flown 2 m past it), the move is free."""
    m = new_map(allowance_m=0.2)
    here = Pose(0.0, 0.0, 0.0)
    m.update(here, 0.0, None, None)
    known, with_unseen = m.clearance_m(here, 0.0, 1.0)
    assert known == pytest.approx(2.5) and 0.2 <= with_unseen <= 0.35, (known, with_unseen)
    fly(m, -2.5, 0.05, lambda n: None)
    _, with_unseen = m.clearance_m(here, 0.0, 1.0)
    assert with_unseen >= 1.5, with_unseen
    strict = new_map(allowance_m=0.0)
    strict.update(here, 0.0, None, None)
    assert strict.clearance_m(here, 0.0, 1.0)[1] <= 0.15


def test_a_mis_track_is_erased_when_seen_through_but_a_surface_stays():
    m = new_map()
    here = Pose(0.0, 0.0, 0.0)
    post = np.array([-0.1, 0.0, 0.1], np.float32)  # a post 0.3 m across, 2 m ahead
    once = (post, np.full(3, 2.0, np.float32), np.full(3, 0.03, np.float32))
    for k in range(3):  # three frames agree: occupied
        m.update(here, 0.1 * k, once, view())
    assert m.clearance_m(here, 1.0, 0.0)[0] < 2.0
    for k in range(3, 12):  # then seen through, nothing there: free again
        m.update(here, 0.1 * k, None, view())
    assert m.clearance_m(here, 1.0, 0.0)[0] == pytest.approx(2.5)


def test_a_movers_lane_stays_closed_for_a_while_then_opens():
    """Something moving across the view at ground contact 4 m ahead: the lane it walks is
    closed ahead (forward clearance short of it) over its whole width, kept lane_keep_s."""
    m = new_map(lane_keep_s=5.0)
    here = Pose(0.0, 0.0, 0.0)
    tan = np.linspace(-0.4, 0.4, 20).astype(np.float32)
    mover = (tan, np.zeros_like(tan), 4.0, np.zeros(tan.size, bool))  # standing still
    m.update(here, 0.0, None, view(), [mover])
    right, left, forward, back = m.axes_m(here)
    ahead = forward[1]  # to a surface or a live lane
    assert 1.5 <= ahead <= 2.3, ahead  # 4 m less the lane's depth, its width and the disc
    assert forward[0] == right[1] == pytest.approx(2.5), "a lane holds forward moves only"
    m.update(here, 4.0, None, view())
    assert m.axes_m(here)[2][1] == ahead
    m.update(here, 5.5, None, view())
    assert m.axes_m(here)[2][1] == pytest.approx(2.5)


def test_the_map_scrolls_with_the_vehicle_and_keeps_what_it_passed():
    """Flown 40 m along a wall 1.0 m to the right: the arrays stay their size, the wall is
    where it was after every scroll, and what is behind is still closed beside."""
    m = new_map()
    size = m.evidence.shape
    fly(m, 0.0, 40.0, lambda n: wall_in_view(1.0, 1.0, 5.0))
    assert m.evidence.shape == size == (2 * HALF_CELLS, 2 * HALF_CELLS)
    assert abs(m.origin_ne_m[0] - 40.0) <= 3.0 + CELL_M
    for north in (39.0, 34.0):
        right, _ = m.clearance_m(Pose(north, 0.0, 0.0), 0.0, 1.0)
        left, _ = m.clearance_m(Pose(north, 0.0, 0.0), 0.0, -1.0)
        assert right <= 0.6 and left > 2.0, (north, right, left)


def test_the_odometry_frame_turns_with_the_heading():
    """The same wall seen heading north and heading east lies in the odometry frame where it
    is: a vehicle turned east has it on its left."""
    m = new_map()
    north = Pose(0.0, 0.0, 0.0)
    pts = wall_in_view(1.0, 1.2, 3.0)
    for k in range(4):
        m.update(north, 0.1 * k, pts, view())
    # the wall runs north 1.2-3.0 m at east +1.0: turned east at north 2, it is 1 m ahead
    east = Pose(2.0, 0.0, math.pi / 2)
    ahead, _ = m.clearance_m(east, 1.0, 0.0)
    assert ahead <= 0.6, ahead
    assert m.clearance_m(east, 0.0, 1.0)[0] == pytest.approx(2.5)  # its right is south
    assert m.clearance_m(Pose(2.0, 0.0, 0.0), 0.0, 1.0)[0] <= 0.6  # heading north: right


def test_the_map_log_replays_every_frames_cells(tmp_path):
    class Stage:
        check = MapCheck(FrontalConfig())

    class Event:
        def __init__(self, i):
            self.index, self.capture_s = i, 0.1 * i

    stage = Stage()
    log = MapLog(tmp_path / "map.npz", stage)
    states = []
    for i, north in enumerate(np.arange(0.0, 6.0, 0.1)):
        pose = Pose(float(north), 0.0, 0.0)
        stage.check.pose = pose
        stage.check.map.update(pose, 0.1 * i, wall_in_view(1.0, 1.0, 4.0), view())
        log.on_frame(Event(i))
        states.append(stage.check.map.state_codes().copy())
    log.close()
    replayed = list(replay(tmp_path / "map.npz"))
    assert len(replayed) == len(states)
    for (row, state), want in zip(replayed, states, strict=True):
        assert np.array_equal(state, want), row["frame"]


def _ahead_m(reach_tan: float) -> float:
    """Clearance ahead to a lane of a mover 4 m off whose samples span tan -0.9..-0.7 (3.6-
    2.8 m left), each reaching ``reach_tan`` right while the lane is kept."""
    m = new_map()
    here = Pose(0.0, 0.0, 0.0)
    tan = np.linspace(-0.9, -0.7, 5).astype(np.float32)
    mover = (tan, np.full(5, reach_tan, np.float32), 4.0, np.zeros(5, bool))
    m.update(here, 0.0, None, view(), [mover])
    return m.axes_m(here)[2][1]


def test_a_movers_lane_reaches_as_far_as_it_goes_while_kept():
    """Standing still or walking away, its lane stays where it is, clear of the path; walking
    toward the path at a speed that takes it 0.3 tan (1.2 m at 4 m) while the lane is kept,
    the lane stops 1.2 m short of the path; at one that takes it across (0.8 tan), the path
    is closed short of the mover's depth."""
    assert _ahead_m(0.0) == pytest.approx(2.5)
    assert _ahead_m(-0.3) == pytest.approx(2.5)
    assert _ahead_m(0.3) == pytest.approx(2.5)
    closed = _ahead_m(0.8)
    assert 1.5 <= closed <= 2.3, closed


def _pacing(m: ObstacleMap, t0: float, tan_from: float, tan_to: float, width: float = 0.3):
    """A mover 4 m ahead whose inner edge walks from ``tan_from`` to ``tan_to`` at 0.25 tan/s
    (1 m/s), seen hovering each 0.1 s: its samples span ``width`` left of the edge; walking
    toward the path it reaches across it (control.map_check's rule), away from it its own
    2 s of motion. Returns the time after it and the path's clearance when the lane was
    last placed."""
    here = Pose(0.0, 0.0, 0.0)
    step = 0.025 * math.copysign(1.0, tan_to - tan_from)
    t, ahead = t0, math.inf
    for edge in np.arange(tan_from, tan_to, step):
        t += 0.1
        tan = (edge - np.linspace(0.0, width, 6)).astype(np.float32)
        outward = np.sign(step) * tan > 0.0
        across = np.abs(tan) + (RADIUS_M + 0.4) / 4.0
        reach = np.where(outward, 2.0 * 0.25 * np.sign(step), np.sign(step) * across)
        m.update(here, t, None, view(), [(tan, reach.astype(np.float32), 4.0, outward)])
        ahead = m.axes_m(here)[2][1]
    return t, ahead


def test_a_door_that_turns_short_of_the_path_closes_it_only_until_seen_turning():
    """A door sliding in from the left to 1.2 m short of the path and back, over and over:
    the first time it comes, it is yielded to (it might cross); seen going back, where it
    was seen is where it goes, and the path stays open the next times it comes. A person
    pacing across the path (seen in it) still closes it each time they walk toward it."""
    m = new_map(lane_keep_s=2.0)
    t, ahead = _pacing(m, 0.0, -0.9, -0.3)
    assert ahead < 2.3, "the first time it comes, it might cross"
    for _ in range(3):
        t, _ = _pacing(m, t, -0.3, -0.9)  # going back
        t, ahead = _pacing(m, t, -0.9, -0.3)
        assert ahead == pytest.approx(2.5), "seen turning short of the path: it does again"
    person = new_map(lane_keep_s=2.0)
    t, _ = _pacing(person, 0.0, -0.9, 0.9, width=0.05)  # across the path, then back
    for _ in range(2):
        t, _ = _pacing(person, t, 0.9, 0.3, width=0.05)
        assert person.axes_m(Pose(0.0, 0.0, 0.0))[2][1] < 2.3, "walking toward the path"
        t, _ = _pacing(person, t, 0.3, -0.9, width=0.05)
        t, _ = _pacing(person, t, -0.9, -0.3, width=0.05)
        assert person.axes_m(Pose(0.0, 0.0, 0.0))[2][1] < 2.3
        t, _ = _pacing(person, t, -0.3, 0.9, width=0.05)


def _walk(m: ObstacleMap, t: float, here: Pose, east_from: float, east_to: float, closed=None):
    """A person 3 m north of the start walking east from ``east_from`` to ``east_to`` at 1
    m/s (its leading 0.3 m seen; its ground contact read 0.4 m deep of it), seen from
    ``here`` each 0.1 s; ``closed``: a list to which each frame appends whether the path
    ahead is closed. Returns the time."""
    sign = 1.0 if east_to > east_from else -1.0
    for edge in np.arange(east_from, east_to, 0.1 * sign):
        t += 0.1
        depth = 3.0 - here.north_m
        tan = ((edge - sign * np.linspace(0.0, 0.3, 6) - here.east_m) / depth).astype(np.float32)
        outward = sign * tan > 0.0
        across = np.abs(tan) + (RADIUS_M + 0.4) / depth
        reach = np.where(outward, 2.0 * sign / depth, sign * across).astype(np.float32)
        m.update(here, t, None, view(), [(tan, reach, depth + 0.4, outward)])
        if closed is not None:
            closed.append(m.axes_m(here)[2][1] < 2.3)
    return t


@pytest.mark.parametrize("moved", [(0.0, 0.6), (0.6, 0.0)])
def test_a_person_pacing_across_the_path_still_closes_it_from_elsewhere(moved):
    """A person walking back and forth across the path 3 m ahead, watched from one place,
    then from 0.6 m right or ahead as they walk in again: the path is closed from the first
    frame, as from the first place (their lane is where they were seen, from anywhere:
    cutting it to the places seen from both places opened the path for 2-3 s)."""
    m = new_map(lane_keep_s=2.0)
    here, t = Pose(0.0, 0.0, 0.0), 0.0
    for _ in range(3):
        t = _walk(m, t, here, -3.0, 1.5)
        t = _walk(m, t, here, 1.5, -3.0)
    closed: list[bool] = []
    _walk(m, t, Pose(moved[0], moved[1], 0.0), -3.0, -0.5, closed)
    assert all(closed), closed
