"""Shortest-path planning on the navigation grid, for oracles, perfect stopping and planners.

Two notions of "best", which one path cannot always satisfy together (a view point 6 m ahead versus
one 5 m behind): the geodesic path (fewest metres, what SPL rewards) and the fewest-actions path
(moves plus turns, what SNA rewards).
"""

from __future__ import annotations

import numpy as np

from savibench.sim.scene import Scene

STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2, 3  # the task's actions; the envs import them from here


def geodesic_action(scene: Scene, goal_distance: np.ndarray, node: int, heading: int) -> int:
    """Next action on a shortest (metres) path to the nearest goal node; STOP on a goal node.

    ``goal_distance`` is (N,) geodesic distance to the nearest goal node. Among neighbours one metre
    closer, the one needing the fewest turns is taken (ties: the lowest heading index).
    """
    if goal_distance[node] == 0:
        return STOP
    best = None
    for h in range(4):
        target = scene.forward_table[node, h]
        if target >= 0 and goal_distance[target] < goal_distance[node]:
            turns = (h - heading) % 4
            cost = min(turns, 4 - turns)
            if best is None or cost < best[0]:
                best = (cost, h)
    want = best[1]
    if want == heading:
        return MOVE_FORWARD
    return TURN_LEFT if (want - heading) % 4 in (1, 2) else TURN_RIGHT


def fewest_actions_action(scene: Scene, actions_to_go: np.ndarray, node: int, heading: int) -> int:
    """Next action on a fewest-actions path; ``actions_to_go`` is (N, 4) from :func:`fewest_actions`."""
    here = actions_to_go[node, heading]
    if here == 1:
        return STOP
    candidates = [(actions_to_go[node, (heading + 1) % 4], TURN_LEFT),
                  (actions_to_go[node, (heading - 1) % 4], TURN_RIGHT)]
    ahead = scene.forward_table[node, heading]
    if ahead >= 0:
        candidates.insert(0, (actions_to_go[ahead, heading], MOVE_FORWARD))
    for cost, action in candidates:
        if cost == here - 1:
            return action
    raise AssertionError("no action decreases the fewest-actions count; the table is inconsistent")
