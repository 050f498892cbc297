"""Object meshes and room appearance: size boxes, determinism, distinct shapes and colours."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import trimesh

from savibench.errors import SavibenchError
from savibench.sim.objects import (
    CEILING_COLOUR,
    DOOR_FRAME_COLOUR,
    WALL_MOUNTED,
    mount_height,
    object_mesh,
    object_size,
    room_colours,
)
from savibench.sim.semantics import CATEGORIES, ROOM_TYPES

SEEDS = (0, 1, 2)


def build(category: str, seed: int) -> tuple[tuple[float, float, float], trimesh.Trimesh]:
    rng = np.random.default_rng(seed)
    size = object_size(category, rng)
    return size, object_mesh(category, size, rng)


def surface_cells(mesh: trimesh.Trimesh, pitch: float = 0.1) -> set[tuple[int, int, int]]:
    """The metric voxels (local frame) that the mesh surface passes through."""
    points, _ = trimesh.sample.sample_surface(mesh, 4000, seed=0)
    return set(map(tuple, np.floor(points / pitch).astype(int)))


@pytest.mark.parametrize("category", CATEGORIES)
def test_mesh_fills_its_size_box(category: str) -> None:
    for seed in SEEDS:
        (sx, sy, height), mesh = build(category, seed)
        box = np.array([[-sx / 2, -sy / 2, 0.0], [sx / 2, sy / 2, height]])
        np.testing.assert_allclose(mesh.bounds, box, atol=1e-3)


@pytest.mark.parametrize("category", CATEGORIES)
def test_mesh_is_coloured_per_face_and_small(category: str) -> None:
    for seed in SEEDS:
        _, mesh = build(category, seed)
        colours = mesh.visual.face_colors
        assert mesh.visual.kind == "face"
        assert colours.dtype == np.uint8 and colours.shape == (len(mesh.faces), 4)
        assert (colours[:, 3] == 255).all()
        assert len(np.unique(colours, axis=0)) >= 2  # parts are told apart by colour too
        assert 12 <= len(mesh.faces) < 600


@pytest.mark.parametrize("category", CATEGORIES)
def test_same_seed_same_instance_and_seeds_vary_it(category: str) -> None:
    size_a, mesh_a = build(category, 7)
    size_b, mesh_b = build(category, 7)
    assert size_a == size_b
    np.testing.assert_array_equal(mesh_a.vertices, mesh_b.vertices)
    np.testing.assert_array_equal(mesh_a.faces, mesh_b.faces)
    np.testing.assert_array_equal(mesh_a.visual.face_colors, mesh_b.visual.face_colors)
    other_size, other = build(category, 8)
    assert other_size != size_a
    assert not np.array_equal(other.visual.face_colors[0], mesh_a.visual.face_colors[0])


def test_categories_have_different_shapes() -> None:
    """Shape alone separates categories: surface voxels of any two overlap by well under 70%."""
    for seed in (0, 1):
        cells = {category: surface_cells(build(category, seed)[1]) for category in CATEGORIES}
        for first, second in itertools.combinations(CATEGORIES, 2):
            overlap = len(cells[first] & cells[second]) / len(cells[first] | cells[second])
            assert overlap < 0.7, (first, second, overlap)


@pytest.mark.parametrize("category", ["chair", "sofa", "bed", "toilet", "seating", "gym_equipment"])
def test_tall_back_stands_at_plus_y(category: str) -> None:
    """The placer puts +y against the wall, so backs, headboards and tanks must be there."""
    (_, sy, height), mesh = build(category, 3)
    y, z = mesh.vertices[:, 1], mesh.vertices[:, 2]
    assert z[y > sy / 4].max() == pytest.approx(height)
    assert z[y < -sy / 4].max() < 0.85 * height


def test_sizes_are_realistic_and_fit_rooms() -> None:
    small = set()
    for category in CATEGORIES:
        for seed in range(20):
            sx, sy, height = object_size(category, np.random.default_rng(seed))
            assert 0 < sx <= 2.0 and 0 < sy <= 2.0 and height > 0
            assert mount_height(category) + height <= 2.2, category  # under the ceiling, door-high at most
        if max(sx, sy) <= 1.0:
            small.add(category)
    assert len(small) > len(CATEGORIES) / 2  # most objects block a single 1 m cell
    bed = object_size("bed", np.random.default_rng(0))
    toilet = object_size("toilet", np.random.default_rng(0))
    assert bed[0] * bed[1] > 2.5 and toilet[0] * toilet[1] < 0.35


def test_wall_mounted_objects_are_thin_and_raised() -> None:
    assert WALL_MOUNTED == {"picture", "towel"}
    for category in CATEGORIES:
        if category in WALL_MOUNTED:
            assert object_size(category, np.random.default_rng(0))[1] <= 0.1
            assert mount_height(category) >= 0.9
        else:
            assert mount_height(category) == 0.0


def test_room_types_are_told_apart_by_colour() -> None:
    """Every sampled room is nearer in (floor, wall) colour to its own type than to any other type."""
    samples = {
        room_type: np.array([np.concatenate(room_colours(room_type, np.random.default_rng(seed)))[[0, 1, 2, 4, 5, 6]]
                             for seed in range(20)], dtype=float)
        for room_type in ROOM_TYPES
    }
    means = np.array([samples[room_type].mean(axis=0) for room_type in ROOM_TYPES])
    for index, room_type in enumerate(ROOM_TYPES):
        distances = np.linalg.norm(samples[room_type][:, None, :] - means[None], axis=2)
        assert (distances.argmin(axis=1) == index).all(), room_type
        assert samples[room_type].std(axis=0).max() > 0  # rooms of one type still vary slightly
    floor, wall = room_colours("bathroom", np.random.default_rng(0))
    assert floor.dtype == np.uint8 and floor.shape == (4,) and wall.shape == (4,)
    assert CEILING_COLOUR.shape == (4,) and DOOR_FRAME_COLOUR.dtype == np.uint8


def test_unknown_names_raise_user_errors() -> None:
    with pytest.raises(SavibenchError, match="Did you mean 'toilet'"):
        object_size("toilett", np.random.default_rng(0))
    with pytest.raises(SavibenchError, match="object category"):
        mount_height("lamp")
    with pytest.raises(SavibenchError, match="room type"):
        room_colours("garage", np.random.default_rng(0))
    with pytest.raises(SavibenchError, match="three positive lengths"):
        object_mesh("chair", (0.5, 0.0, 0.9), np.random.default_rng(0))
