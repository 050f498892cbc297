"""Scene statistics used to calibrate presets: size, rooms, openings, objects, and random-walk success.

The random walker is the paper's Random baseline with perfect stopping: uniform over MOVE_FORWARD,
TURN_LEFT and TURN_RIGHT, and it succeeds the first time it stands on a view point of the goal
instance within 500 steps. Starts are episode-like: geodesic distance to the goal > 4 m and
geodesic / Euclidean > 1.1 (:mod:`savibench.episodes`). From the same starts, :func:`openings_on_path` counts the
doorways and wide openings a shortest path to the goal passes through (walking from one zone of an open
area into another crosses no opening).
"""

from __future__ import annotations

from collections import Counter

import numpy as np
from scipy.sparse.csgraph import dijkstra

from savibench.sim import navgrid
from savibench.sim.scene import Scene
from savibench.sim.types import DOOR, WIDE_OPENING, ZONE_BOUNDARY, doorway_kinds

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


def openings_on_path(scene: Scene, goal_id: int, starts: np.ndarray) -> np.ndarray:
    """Per start node, how many doorways and wide openings a shortest path to the goal's view points crosses.

    The path is the one scipy's Dijkstra search from the view points finds (ties broken by it); every
    change of open area along it (:attr:`Scene.node_area`) passes through exactly one opening.
    """
    sources = list(scene.object(goal_id).view_points)
    _, previous, _ = dijkstra(navgrid.adjacency(scene.forward_table).tocsr(), directed=False, indices=sources,
                              unweighted=True, min_only=True, return_predecessors=True)
    node = np.asarray(starts, dtype=np.int64).copy()
    area = scene.node_area
    crossed = np.zeros(len(node), dtype=np.int64)
    while (walking := previous[node] >= 0).any():
        step = np.where(walking, previous[node], node)
        crossed += area[step] != area[node]
        node = step
    return crossed


def scene_statistics(scene: Scene, rng: np.random.Generator, goals: int = 20, walkers: int = 20) -> dict:
    """Nodes, rooms by type, openings, objects, instances per category, random-walk success of one scene.

    ``openings_on_path`` lists, for every episode-like start drawn, the openings on its shortest path.
    """
    counts = Counter(o.category for o in scene.objects)
    chosen = rng.choice(len(scene.objects), size=min(goals, len(scene.objects)), replace=False)
    successes, shared, crossed = [], [], []
    for goal_id in chosen:
        starts = episode_like_starts(scene, int(goal_id), rng, walkers)
        if len(starts):
            successes.append(random_walk_success(scene, int(goal_id), starts, rng).mean())
            crossed += openings_on_path(scene, int(goal_id), starts).tolist()
        shared.append(counts[scene.objects[goal_id].category] > 1)
    kinds = doorway_kinds(scene.doorways)
    areas: dict[str, list[int]] = {}
    for room in scene.rooms:
        x0, y0, x1, y1 = room.bounds
        areas.setdefault(room.type, []).append((x1 - x0) * (y1 - y0))
    return {
        "scene_id": scene.scene_id,
        "nodes": scene.num_nodes,
        "rooms": len(scene.rooms),
        "room_types": {t: len(a) for t, a in sorted(areas.items())},
        "room_areas": {t: a for t, a in sorted(areas.items())},
        "doors": kinds[DOOR],
        "wide_openings": kinds[WIDE_OPENING],
        "zone_boundaries": kinds[ZONE_BOUNDARY],
        "areas": len(set(scene.node_area.tolist())),
        "openings_on_path": crossed,
        "objects": len(scene.objects),
        "categories": len(counts),
        "instances_per_category": float(np.mean(list(counts.values()))) if counts else 0.0,
        "goal_has_other_instance": float(np.mean(shared)) if shared else 0.0,
        "random_walk_success": float(np.mean(successes)) if successes else float("nan"),
        "category_counts": dict(counts),
    }
