"""Episode rules on generated episodes, n* against BFS, file round trip and bad files."""

from __future__ import annotations

import gzip
import json
from collections import deque

import numpy as np
import pytest

from savibench.envs.runtime import TaskRuntime
from savibench.episodes import (
    Episode,
    fewest_actions,
    generate_episodes,
    load_episodes,
    save_episodes,
)  # fmt: skip
from savibench.errors import SavibenchError
from savibench.sim.scene import build_scene


@pytest.fixture(scope="module")
def nav_scene():
    return build_scene("test", 2, "cpu", render=False)


def _bfs_actions(scene, start, heading, goals) -> int:
    """Plain breadth-first search over (node, heading): fewest actions incl. STOP."""
    seen = {(start, heading)}
    queue = deque([(start, heading, 0)])
    while queue:
        node, h, d = queue.popleft()
        if node in goals:
            return d + 1
        for nxt in ((scene.forward(node, h), h), (node, (h + 1) % 4), (node, (h - 1) % 4)):
            if nxt not in seen:
                seen.add(nxt)
                queue.append((*nxt, d + 1))
    raise AssertionError("unreachable")


def test_episode_rules_and_n_star_on_every_distractor_test_episode():
    runtime = TaskRuntime("distractor")  # the 1000 test episodes, each with a distractor
    assert len(runtime.episodes) == 1000
    for e in runtime.episodes:
        scene = runtime.scene(e.scene_id, views=False)
        assert e.view_points
        vps = list(e.view_points)
        assert e.geodesic_distance == pytest.approx(scene.distances[e.start_node, vps].min())
        assert e.geodesic_distance > 4.0
        nearest = vps[int(np.argmin(scene.distances[e.start_node, vps]))]
        euclid = np.linalg.norm(scene.node_positions[e.start_node] - scene.node_positions[nearest])
        assert e.geodesic_distance > 1.1 * euclid
        assert 5 <= e.duration <= 500
        assert scene.distances[e.distractor_position_index, vps].min() >= 3.0
        assert e.distractor_sound_id in runtime.bank.distractor_names("test")
        assert e.num_action == _bfs_actions(scene, e.start_node, e.start_heading, set(vps))


def test_fewest_actions_is_one_on_goal(nav_scene):
    table = fewest_actions(nav_scene, [5])
    assert (table[5] == 1).all()
    assert (table >= 1).all()


def test_generation_is_deterministic_and_round_trips(tmp_path):
    a, meta = generate_episodes("test", "cpu", count=30, seed=3)
    b, _ = generate_episodes("test", "cpu", count=30, seed=3)
    assert a == b
    c, _ = generate_episodes("test", "cpu", count=30, seed=4)
    assert a != c
    path = tmp_path / "test" / "test.json.gz"
    save_episodes(path, a, meta)
    loaded, loaded_meta = load_episodes(path)
    assert loaded == a and loaded_meta["seed"] == 3


def test_corrupt_and_foreign_files(tmp_path):
    path = tmp_path / "e.json.gz"
    path.write_bytes(b"not gzip")
    with pytest.raises(SavibenchError, match="not gzip"):
        load_episodes(path)
    path.write_bytes(gzip.compress(json.dumps({"hello": 1}).encode()))
    with pytest.raises(SavibenchError, match="'episodes'"):
        load_episodes(path)
    good = Episode("x", "cpu-test-00", 0, 0, 0, "toilet", (0, 0, 0), (1,), 0, "toilet", 0, 5, 5.0, 7)
    save_episodes(path, [good], {})
    payload = json.loads(gzip.decompress(path.read_bytes()))
    del payload["episodes"][0]["duration"]
    path.write_bytes(gzip.compress(json.dumps(payload).encode()))
    with pytest.raises(SavibenchError, match="'duration'"):
        load_episodes(path)
