"""The agent's own map and planner: depth -> occupancy on a hand-built room, egocentric crops, shortest paths on
known maps, replanning after a collision, determinism, bad input.

How the tests were checked to fail: flipping the rightward sign in ``depth_points`` moves the room's left wall to
the right (test_a_room_rendered_by_the_simulator...), dropping the collision memory keeps planning FORWARD into
what stopped it (test_a_collision_removes_the_move...), and a clearance band half a metre wide blocks the corridor
between two wall faces (test_wall_faces_beside_a_move_do_not_block_it).
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from savibench.errors import SavibenchError
from savibench.mapping import (
    FREE,
    OBSTACLE,
    UNEXPLORED,
    AcousticMap,
    LatticePlanner,
    Navigator,
    OccupancyMap,
    depth_points,
    egocentric_cells,
    received_intensity,
)
from savibench.planning import MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT
from savibench.sim.audio import spectrogram
from savibench.sim.render import MAX_DEPTH, render_views

QUARTER = np.pi / 2
NOTHING_SEEN = np.ones((64, 64, 1), dtype=np.float32)  # every pixel at the far limit


def box(x0, y0, z0, x1, y1, z1) -> trimesh.Trimesh:
    return trimesh.creation.box(bounds=[[x0, y0, z0], [x1, y1, z1]])


@pytest.fixture(scope="module")
def room_views():
    """Depth views (4 headings) from the world origin inside a room whose walls (2.5 m high) show their faces
    at x = 2.92 ahead, y = 1.52 on the left and y = -1.98 on the right (x = -1.98 behind); the floor at z = 0
    and a 0.3 m high crate at x 1.0-1.4, y -0.2-0.2. Faces sit inside cells, not on their edges."""
    parts = [box(-2.1, -2.1, -0.1, 3.1, 1.7, 0.0),  # floor
             box(2.92, -2.1, 0, 3.02, 1.7, 2.5), box(-2.08, -2.1, 0, -1.98, 1.7, 2.5),  # walls ahead and behind
             box(-2.1, 1.52, 0, 3.1, 1.62, 2.5), box(-2.1, -2.08, 0, 3.1, -1.98, 2.5),  # left and right walls
             box(1.0, -0.2, 0, 1.4, 0.2, 0.3)]  # a crate lower than the obstacle band
    _, depth = render_views(trimesh.util.concatenate(parts), np.zeros((1, 3)), 64)
    return depth[0, ..., None]  # (4 headings, 64, 64, 1)


def cell_state(occupancy: OccupancyMap, forward: float, rightward: float) -> int:
    a, b = occupancy.cells(np.array([[forward, rightward]]))[0]
    return int(occupancy.states()[a, b])


def test_a_room_rendered_by_the_simulator_maps_its_walls_floor_and_what_was_not_seen(room_views):
    occupancy = OccupancyMap()
    occupancy.add_view(room_views[0], np.array([0.0, 0.0, 0.0, 0.0]))  # world heading 0 (+x) is the start
    assert cell_state(occupancy, 2.9, 0.0) == OBSTACLE  # the wall ahead
    assert cell_state(occupancy, 2.9, -1.0) == OBSTACLE and cell_state(occupancy, 2.9, 1.0) == OBSTACLE
    assert cell_state(occupancy, 2.5, -1.5) == OBSTACLE  # the left wall (world +y: negative rightward) ...
    assert cell_state(occupancy, 2.5, 1.5) == FREE  # ... and floor where the right wall is not
    assert cell_state(occupancy, 2.0, 0.5) == FREE  # floor, seen from 1.5 m ahead onwards
    assert cell_state(occupancy, 1.2, 0.0) == FREE  # the crate is below 0.5 m: free to the map
    assert cell_state(occupancy, 0.5, 0.0) == UNEXPLORED  # below the camera's view
    assert cell_state(occupancy, -1.0, 0.0) == UNEXPLORED  # behind the agent
    assert cell_state(occupancy, 4.0, 0.0) == UNEXPLORED  # beyond the wall
    occupancy.add_view(room_views[1], np.array([0.0, 0.0, QUARTER, 1.0]))  # turned left: facing world +y
    assert cell_state(occupancy, 0.0, -1.5) == OBSTACLE and cell_state(occupancy, 0.0, 2.0) == UNEXPLORED
    assert cell_state(occupancy, 0.0, -1.0) == UNEXPLORED and cell_state(occupancy, 1.0, -1.5) == OBSTACLE
    occupancy.add_view(room_views[3], np.array([0.0, 0.0, -QUARTER, 2.0]))  # turned right: facing world -y
    assert cell_state(occupancy, 0.0, 2.0) == OBSTACLE and cell_state(occupancy, 0.5, 1.7) == FREE


def test_depth_points_back_project_a_flat_wall():
    points = depth_points(np.full((64, 64), 3.0 / MAX_DEPTH))  # a wall 3 m ahead fills the view
    np.testing.assert_allclose(points[:, 0], 3.0)
    assert np.abs(points[:, 1]).max() == pytest.approx(3.0 * 63 / 64)  # 90° field of view: ±3 m at 3 m
    assert points[:, 2].min() == pytest.approx(1.5 - 3.0 * 63 / 64) and points[:, 2].max() > 4.4
    assert len(depth_points(NOTHING_SEEN)) == 0


@pytest.mark.parametrize("size", [9, 20, 21])
@pytest.mark.parametrize("quarter_turns", [-1, 0, 1, 2, 3])
def test_a_lattice_pose_crops_the_cells_that_rounding_each_turned_offset_gives(size, quarter_turns):
    # The lattice fast path (whole-cell offsets turned exactly) against the general path, forced by a pose
    # 0.1 mm off the lattice, which rounds to the same cells; near the grid's edge some cells fall off it.
    for forward, right in ((0.0, 0.0), (3.0, -2.0), (-4.0, 4.0), (5.0, -5.0)):
        pose = np.array([forward, right, quarter_turns * QUARTER, 0.0])
        nudged = pose + np.array([1e-4, -1e-4, 0.0, 0.0])
        fast, fast_inside = egocentric_cells(pose, size, 0.1, 50, 101)
        general, general_inside = egocentric_cells(nudged, size, 0.1, 50, 101)
        np.testing.assert_array_equal(fast, general)
        np.testing.assert_array_equal(fast_inside, general_inside)


def test_the_egocentric_crop_turns_with_the_agent():
    occupancy = OccupancyMap(half_extent=5.0)
    a, b = occupancy.cells(np.array([[1.0, 0.0]]))[0]  # 1 m ahead of the start pose
    occupancy.explored[a, b] = occupancy.obstacle[a, b] = True
    centre = 10
    facing = occupancy.egocentric_crop(np.array([0.0, 0.0, 0.0, 0.0]), 21)
    assert facing[centre - 10, centre] == OBSTACLE and (facing == OBSTACLE).sum() == 1  # straight ahead: row 0
    left = occupancy.egocentric_crop(np.array([0.0, 0.0, QUARTER, 1.0]), 21)
    assert left[centre, centre + 10] == OBSTACLE  # turned left, it is on the agent's right
    right = occupancy.egocentric_crop(np.array([0.0, 0.0, -QUARTER, 1.0]), 21)
    assert right[centre, centre - 10] == OBSTACLE
    moved = occupancy.egocentric_crop(np.array([1.0, -1.0, 0.0, 2.0]), 21)
    assert moved[centre, centre + 10] == OBSTACLE  # 1 m to the right of (1, -1)
    assert occupancy.egocentric_crop(np.array([4.0, 4.0, 0.0, 3.0]), 21)[0, 0] == UNEXPLORED  # beyond the map


def test_the_acoustic_map_writes_the_first_intensity_then_averages_and_turns_its_crop():
    acoustic = AcousticMap(half_extent=10.0)
    here, ahead = np.array([0.0, 0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0, 1.0])
    acoustic.add(here, 4.0)
    acoustic.add(here + [0, 0, QUARTER, 1], 2.0)  # the same node, turned: averaged
    acoustic.add(ahead, 0.0)  # silent on a fresh node: stays 0, so the next value is written as it is
    acoustic.add(ahead, 6.0)
    acoustic.add(here + [0, 0, 0, 4], 0.0)  # silent on a written node: halved
    crop = acoustic.egocentric_crop(here, 20)  # AV-WaN's even crop: the agent at (10, 10)
    assert crop[10, 10] == pytest.approx(1.5) and crop[9, 10] == pytest.approx(6.0) and crop.sum() == 7.5
    turned = acoustic.egocentric_crop(np.array([0.0, 0.0, -QUARTER, 5.0]), 20)  # turned right: ahead is left
    assert turned[10, 9] == pytest.approx(6.0)


def obstacles(occupancy: OccupancyMap, forward: tuple[float, float], rightward: tuple[float, float]) -> None:
    """Mark the cells of a start-frame rectangle (metres, inclusive) as seen obstacles."""
    (a0, b0), (a1, b1) = occupancy.cells(np.array([[forward[0], rightward[0]], [forward[1], rightward[1]]]))
    occupancy.explored[a0:a1 + 1, b0:b1 + 1] = occupancy.obstacle[a0:a1 + 1, b0:b1 + 1] = True
    occupancy.bounds = (int(a0), int(a1), int(b0), int(b1))


def test_the_shortest_path_goes_around_a_mapped_wall_through_unexplored_space():
    occupancy = OccupancyMap(half_extent=10.0)
    obstacles(occupancy, (1.45, 1.55), (-2.0, 2.0))  # a wall across the way, 1.5 m ahead
    plan = LatticePlanner(occupancy).plan(np.array([0.0, 0.0, 0.0, 0.0]), np.array([3.0, 0.0]))
    assert plan.goal_node == (3, 0) and plan.length == 9.0  # 3 m aside, 3 m on, 3 m back
    assert plan.action in (TURN_LEFT, TURN_RIGHT) and all(abs(r) >= 3 for f, r, _ in plan.path if 1 <= f <= 2)
    turns = sum(a[2] != b[2] for a, b in zip(plan.path, plan.path[1:], strict=False))
    assert turns == 3  # of the 9 m paths, one with the fewest turns (aside, on, back; any final heading)


def test_wall_faces_beside_a_move_do_not_block_it():
    occupancy = OccupancyMap(half_extent=10.0)
    obstacles(occupancy, (-0.5, 4.5), (-0.55, -0.45))  # a 1 m corridor: wall faces 0.45 m from the nodes
    obstacles(occupancy, (-0.5, 4.5), (0.45, 0.55))
    plan = LatticePlanner(occupancy).plan(np.array([0.0, 0.0, 0.0, 0.0]), np.array([4.0, 0.0]))
    assert plan.action == MOVE_FORWARD and plan.length == 4.0


def test_the_goal_snaps_to_the_nearest_reachable_node_and_the_agent_stops_on_it():
    occupancy = OccupancyMap(half_extent=10.0)
    obstacles(occupancy, (1.6, 2.4), (-0.4, 0.4))  # furniture around node (2, 0), beside the goal point
    planner = LatticePlanner(occupancy)
    plan = planner.plan(np.array([0.0, 0.0, 0.0, 0.0]), np.array([1.9, 0.0]))
    assert plan.goal_node == (1, 0) and plan.action == MOVE_FORWARD  # (2, 0) is inside; (1, 0) comes next
    assert planner.plan(np.array([1.0, 0.0, 0.0, 1.0]), np.array([1.9, 0.0])).action == STOP


def test_reachable_nodes_are_those_a_path_leads_to_around_walls_and_through_unexplored_space():
    occupancy = OccupancyMap(half_extent=10.0)
    obstacles(occupancy, (1.45, 1.55), (-2.0, 2.0))  # a wall across the way: its far side is reached around it
    obstacles(occupancy, (-0.6, 0.6), (2.45, 2.55))  # a box of walls around node (0, 3), open to nothing
    obstacles(occupancy, (-0.6, 0.6), (3.45, 3.55))
    obstacles(occupancy, (-0.55, -0.45), (2.5, 3.5))
    obstacles(occupancy, (0.45, 0.55), (2.5, 3.5))
    nodes = np.array([[3, 0], [0, 3], [0, -3], [-4, 0], [7, 7], [99, 0]])
    reachable = LatticePlanner(occupancy).reachable(np.array([0.0, 0.0, 0.0, 0.0]), nodes)
    assert reachable.tolist() == [True, False, True, True, True, False]  # 99 m is beyond the 10 m map


def test_a_collision_removes_the_move_and_the_navigator_replans():
    navigator = Navigator()
    start, goal = np.array([0.0, 0.0, 0.0, 0.0]), np.array([3.0, 0.0])
    assert navigator.step(NOTHING_SEEN, start, goal).action == MOVE_FORWARD
    replanned = navigator.step(NOTHING_SEEN, start + [0, 0, 0, 1], goal)  # FORWARD did not move: it collided
    assert navigator.collisions == 1 and replanned.action in (TURN_LEFT, TURN_RIGHT) and replanned.length == 5.0
    assert (1, 0) not in [state[:2] for state in replanned.path[:3]]
    back = navigator.planner.plan(np.array([1.0, 0.0, 2 * QUARTER, 0.0]), np.array([0.0, 0.0]))
    assert back.action != MOVE_FORWARD  # the move is gone in both directions
    assert navigator.step(NOTHING_SEEN, start + [0, 0, 0, 2], goal).length == 5.0 and navigator.collisions == 1


def test_a_kept_path_is_walked_without_searching_until_an_obstacle_appears_on_it(monkeypatch):
    navigator = Navigator(reuse_paths=True)
    searches = []
    search = navigator.planner.plan
    monkeypatch.setattr(navigator.planner, "plan", lambda pose, goal: searches.append(goal) or search(pose, goal))
    appearing: list[tuple] = []

    def add_view(depth, pose):  # the obstacles the next view shows, as the rectangle helper marks them
        before = navigator.map.obstacle.copy()
        for rectangle in appearing:
            obstacles(navigator.map, *rectangle)
        return np.argwhere(navigator.map.obstacle & ~before)

    monkeypatch.setattr(navigator.map, "add_view", add_view)
    goal = np.array([4.0, 0.0])
    assert navigator.step(NOTHING_SEEN, np.array([0.0, 0.0, 0.0, 0.0]), goal).action == MOVE_FORWARD
    appearing.append(((1.0, 3.0), (0.6, 0.7)))  # a wall face beside the path: no new search
    kept = navigator.step(NOTHING_SEEN, np.array([1.0, 0.0, 0.0, 1.0]), goal)
    assert kept.action == MOVE_FORWARD and kept.length == 3.0 and len(searches) == 1
    appearing.append(((2.45, 2.55), (-0.3, 0.3)))  # furniture across the path: it searches again
    replanned = navigator.step(NOTHING_SEEN, np.array([2.0, 0.0, 0.0, 2.0]), goal)
    assert len(searches) == 2 and replanned.action in (TURN_LEFT, TURN_RIGHT) and replanned.length == 4.0
    navigator.step(NOTHING_SEEN, np.array([2.0, 0.0, 0.0, 3.0]), np.array([-3.0, 0.0]))  # another goal: search
    assert len(searches) == 3


def test_planning_is_deterministic(room_views):
    def run() -> list[tuple]:
        navigator, plans = Navigator(), []
        for heading, view in enumerate(room_views):
            plan = navigator.step(view, np.array([0.0, 0.0, heading * QUARTER, heading]), np.array([2.0, 1.5]))
            plans.append((plan.action, plan.goal_node, tuple(plan.path)))
        return plans

    assert run() == run()


def test_the_received_intensity_is_the_mean_square_at_the_onset_and_zero_in_silence():
    rng = np.random.default_rng(0)
    assert received_intensity(np.zeros((65, 26, 2), dtype=np.float32)) == 0.0
    for mean_square in (1e-6, 1e-2):
        heard = received_intensity(spectrogram(rng.normal(0.0, mean_square**0.5, (2, 16000))))
        assert 0.85 * mean_square < heard < 1.2 * mean_square
    late = np.zeros((2, 16000))
    late[:, 8000:] = rng.normal(0.0, 0.1, (2, 8000))  # silence, then a sound from 0.5 s on
    late[:, 12000:] *= 3.0  # nine times the power later: the onset's level is read, not the loudest
    assert 0.7e-2 < received_intensity(spectrogram(late)) < 1.1e-2


def test_bad_input_is_a_one_line_error():
    with pytest.raises(SavibenchError, match="cell size must divide 1 m"):
        OccupancyMap(cell_size=0.3)
    with pytest.raises(SavibenchError, match="must be square"):
        depth_points(np.ones((4, 6)))
    with pytest.raises(SavibenchError, match="at least 1 cell"):
        OccupancyMap(half_extent=2.0).egocentric_crop(np.zeros(4), 0)
    with pytest.raises(SavibenchError, match="beyond the map"):
        LatticePlanner(OccupancyMap(half_extent=5.0)).plan(np.array([9.0, 0.0, 0.0, 0.0]), np.zeros(2))
    with pytest.raises(SavibenchError, match=r"is \(65, 26, 2\)"):
        received_intensity(np.ones((65, 26)))
