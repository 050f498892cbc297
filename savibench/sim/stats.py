"""Scene statistics used to calibrate presets: size, objects, and how often a random walker succeeds.

The random walker is the paper's Random baseline with perfect stopping: uniform over MOVE_FORWARD,
TURN_LEFT and TURN_RIGHT, and it succeeds the first time it stands on a view point of the goal
instance within 500 steps. Starts are episode-like: geodesic distance to the goal > 4 m and
geodesic / Euclidean > 1.1 (DESIGN.md §4).
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from savibench.sim.scene import Scene

MAX_STEPS = 500


def episode_like_starts(scene: Scene, goal_id: int, rng: np.random.Generator, count: int) -> np.ndarray:
    """Up to ``count`` start nodes satisfying the episode rules for goal ``goal_id`` (may be empty)."""
    obj = scene.object(goal_id)
    geodesic = scene.distance_to_object(obj)
    vp = scene.node_positions[list(obj.view_points)]
    euclid = np.linalg.norm(scene.node_positions[:, None, :2] - vp[None, :, :2], axis=2).min(axis=1)
    ok = np.nonzero((geodesic > 4.0) & np.isfinite(geodesic) & (geodesic > 1.1 * np.maximum(euclid, 1e-9)))[0]
    if len(ok) == 0:
        return ok
    return rng.choice(ok, size=count, replace=True)


def random_walk_success(scene: Scene, goal_id: int, starts: np.ndarray, rng: np.random.Generator,
                        max_steps: int = MAX_STEPS) -> np.ndarray:
    """Per start, whether a uniform random walker with perfect stopping reaches the goal in time."""
    goal = np.zeros(scene.num_nodes, dtype=bool)
    goal[list(scene.object(goal_id).view_points)] = True
    node = starts.copy()
    heading = rng.integers(0, 4, size=len(starts))
    success = goal[node].copy()
    for _ in range(max_steps):
        action = rng.integers(1, 4, size=len(node))  # 1 forward, 2 left, 3 right
        ahead = scene.forward_table[node, heading]
        move = (action == 1) & (ahead >= 0)
        node = np.where(move, ahead, node)
        heading = np.where(action == 2, (heading + 1) % 4, np.where(action == 3, (heading - 1) % 4, heading))
        success |= goal[node]
    return success


def scene_statistics(scene: Scene, rng: np.random.Generator, goals: int = 20, walkers: int = 20) -> dict:
    """Nodes, rooms, objects, instances per present category, and random-walk success of one scene."""
    counts = Counter(o.category for o in scene.objects)
    chosen = rng.choice(len(scene.objects), size=min(goals, len(scene.objects)), replace=False)
    successes, shared = [], []
    for goal_id in chosen:
        starts = episode_like_starts(scene, int(goal_id), rng, walkers)
        if len(starts):
            successes.append(random_walk_success(scene, int(goal_id), starts, rng).mean())
        shared.append(counts[scene.objects[goal_id].category] > 1)
    return {
        "scene_id": scene.scene_id,
        "nodes": scene.num_nodes,
        "rooms": len(scene.rooms),
        "objects": len(scene.objects),
        "categories": len(counts),
        "instances_per_category": float(np.mean(list(counts.values()))) if counts else 0.0,
        "goal_has_other_instance": float(np.mean(shared)) if shared else 0.0,
        "random_walk_success": float(np.mean(successes)) if successes else float("nan"),
        "category_counts": dict(counts),
    }
