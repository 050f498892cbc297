"""The simulator's contract: determinism, navigation grid, view points, priors, rendering, calibration."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from savibench.errors import SavibenchError
from savibench.sim import load_scene
from savibench.sim.cache import load_entry
from savibench.sim.layout import floor_plan_from_rooms
from savibench.sim.navgrid import components
from savibench.sim.presets import SPLIT_SIZES, scene_seed
from savibench.sim.scene import (
    build_scene,
    generate_layout,
    parse_scene_id,
    scene_cache_path,
    scene_from_plan,
)
from savibench.sim.semantics import CATEGORIES, ROOM_PRIORS
from savibench.sim.stats import scene_statistics
from savibench.sim.types import WALL_THICKNESS


def test_same_seed_gives_byte_identical_scene(cpu_test_scene):
    again = build_scene("test", 0, "cpu")
    assert again.content_hash == cpu_test_scene.content_hash
    assert np.array_equal(again.views_rgb, cpu_test_scene.views_rgb)
    assert np.array_equal(again.distances, cpu_test_scene.distances)


def test_different_seeds_differ(cpu_test_scene):
    other = build_scene("test", 1, "cpu", render=False)
    assert other.num_nodes != cpu_test_scene.num_nodes or not np.array_equal(
        other.node_positions, cpu_test_scene.node_positions)


def test_split_seeds_are_disjoint():
    seeds = {split: {scene_seed(split, i) for i in range(n)} for split, n in SPLIT_SIZES.items()}
    assert not seeds["train"] & seeds["val"]
    assert not seeds["train"] & seeds["test"]
    assert not seeds["val"] & seeds["test"]


def test_geodesic_at_least_euclidean(cpu_test_scene):
    s = cpu_test_scene
    rng = np.random.default_rng(0)
    a, b = rng.integers(0, s.num_nodes, size=(2, 500))
    euclid = np.linalg.norm(s.node_positions[a] - s.node_positions[b], axis=1)
    geo = s.distances[a, b]
    assert np.all(geo >= euclid - 1e-6)


def test_one_component_covers_every_room(cpu_test_scene):
    s = cpu_test_scene
    assert components(s.forward_table).max() == 0
    assert np.isfinite(s.distances).all()
    assert set(np.unique(s.node_room)) == {r.id for r in s.rooms}


def test_moves_are_symmetric_unit_steps(cpu_test_scene):
    s = cpu_test_scene
    for node in range(s.num_nodes):
        for heading in range(4):
            target = s.forward_table[node, heading]
            if target >= 0:
                assert s.forward_table[target, (heading + 2) % 4] == node
                step = s.node_positions[target] - s.node_positions[node]
                assert np.allclose(step, s.heading_vector(heading))


def test_view_points_near_footprint_and_reachable(cpu_test_scene):
    s = cpu_test_scene
    assert s.objects
    for obj in s.objects:
        assert obj.view_points, f"object {obj.id} ({obj.category}) has no view point"
        x0, y0, x1, y1 = obj.footprint
        for vp in obj.view_points:
            x, y, _ = s.node_positions[vp]
            gap = np.hypot(max(x0 - x, 0, x - x1), max(y0 - y, 0, y - y1))
            assert gap <= 1.0 + 1e-9
            assert np.isfinite(s.distances[0, vp])


def test_room_type_priors_respected_and_every_category_in_train():
    seen = Counter()
    for index in range(SPLIT_SIZES["train"]):
        plan, placements, _, _ = generate_layout("cpu", scene_seed("train", index))
        allowed = {room.id: {c for c, _ in ROOM_PRIORS[room.type]} for room in plan.rooms}
        for p in placements:
            assert p.category in allowed[p.room], f"{p.category} placed in a {plan.rooms[p.room].type}"
            seen[p.category] += 1
    assert set(seen) == set(CATEGORIES)


def test_no_toilet_in_a_kitchen():
    plan, placements, _, _ = generate_layout("paper", scene_seed("test", 0))
    kitchens = {r.id for r in plan.rooms if r.type == "kitchen"}
    assert kitchens
    assert not [p for p in placements if p.category == "toilet" and p.room in kitchens]


def test_depth_at_image_centre_is_distance_to_wall():
    # A 6 x 4 m empty room. From node (0.5, 1.5) facing +x the wall's inner face is at x = 6 - t/2.
    plan = floor_plan_from_rooms([("living_room", (0, 0, 6, 4))], doors=[])
    scene = scene_from_plan(plan, image_size=32)
    node = scene.node_at(0.5, 1.5)
    _, depth = scene.render(node, 0)
    centre = depth[15:17, 15:17, 0].mean() * 10.0
    assert abs(centre - (6 - WALL_THICKNESS / 2 - 0.5)) <= 0.02
    _, depth_up = scene.render(node, 1)  # facing +y: wall at y = 4 - t/2, 2.5 m minus half a wall
    assert abs(depth_up[15:17, 15:17, 0].mean() * 10.0 - (4 - WALL_THICKNESS / 2 - 1.5)) <= 0.02


def test_rgb_views_show_structure(cpu_test_scene):
    rgb, depth = cpu_test_scene.render(0, 0)
    assert rgb.shape == (64, 64, 3) and rgb.dtype == np.uint8
    assert depth.shape == (64, 64, 1) and depth.dtype == np.float32
    assert 0.0 <= depth.min() and depth.max() <= 1.0
    assert rgb.reshape(-1, 3).std(axis=0).mean() > 5  # not a flat colour


def test_corrupt_cache_entry_is_rebuilt(cpu_test_scene):
    path = scene_cache_path("test", 0, "cpu")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.warns(UserWarning, match="corrupt or truncated"):
        assert load_entry(path) is None
    rebuilt = load_scene("test", 0, "cpu")
    assert rebuilt.content_hash == cpu_test_scene.content_hash
    assert load_entry(path) is not None


@pytest.mark.parametrize("bad", ["cpu-test-99", "cpu-tset-00", "gpu-test-00", "nonsense"])
def test_bad_scene_ids(bad):
    with pytest.raises(SavibenchError):
        parse_scene_id(bad)


@pytest.mark.parametrize(("preset", "max_success", "min_instances"), [("cpu", 0.10, 2.0), ("paper", 0.03, 4.0)])
def test_calibration(preset, max_success, min_instances):
    rng = np.random.default_rng(1)
    rows = [scene_statistics(build_scene("test", i, preset, render=False), rng, goals=15, walkers=20)
            for i in range(3)]
    success = np.mean([r["random_walk_success"] for r in rows])
    assert success <= max_success
    assert np.mean([r["instances_per_category"] for r in rows]) >= min_instances
    if preset == "cpu":
        assert np.mean([r["goal_has_other_instance"] for r in rows]) >= 0.5
