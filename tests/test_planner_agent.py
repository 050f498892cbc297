"""The planner agents: the goal from a pluggable location source, carried through silence, walked to by the
planner and stopped on; both diagnostics on real episodes, deterministic.

Most tests walk an empty, unseen world (every depth pixel at the far limit) with a pose integrator, so the
expected actions can be written down by hand. (Checked to fail: with ``planner-sounding``'s λ set to 1 and its
source reading every step, the silent-steps test follows the decoy offset.)
"""

from __future__ import annotations

import numpy as np
import pytest
from savibench_agents.planner import PlannerAgent, SoundingPlannerAgent

from savibench.envs.runtime import TaskRuntime
from savibench.errors import SavibenchError
from savibench.evaluate import run_episodes
from savibench.goal_estimate import to_agent_frame
from savibench.planning import MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT

QUARTER = np.pi / 2
NOTHING_SEEN = np.ones((1, 64, 64, 1), dtype=np.float32)
F, L, R = MOVE_FORWARD, TURN_LEFT, TURN_RIGHT


def walk(agent, privileged_at, steps: int = 12) -> list[int]:
    """Actions of ``agent`` in slot 0 of an empty world until it STOPs; ``privileged_at(pose)`` -> its infos."""
    agent.begin_episode(0, seed=0)
    pose, actions = np.zeros(4), []
    for _ in range(steps):
        action = int(agent.act([0], {"depth": NOTHING_SEEN, "pose": pose[None].copy()}, [privileged_at(pose)])[0])
        actions.append(action)
        if action == STOP:
            break
        if action == MOVE_FORWARD:
            pose[:2] += np.rint([np.cos(pose[2]), -np.sin(pose[2])])
        pose[2] += {TURN_LEFT: QUARTER, TURN_RIGHT: -QUARTER}.get(action, 0.0)
        pose[3] += 1
    return actions


def goal_at(point, sounding_steps: int = 10**6, decoy=(-30.0, 30.0)):
    """Privileged infos for a goal at start-frame ``point``, sounding for the first steps, then a decoy offset."""
    def infos(pose):
        on = pose[3] < sounding_steps
        offset = to_agent_frame(np.array([point]), pose[None])[0] if on else np.array(decoy)
        return {"goal_vector": np.array([*offset, np.hypot(*offset)]), "sound_on": bool(on)}
    return infos


def test_told_the_goal_it_turns_walks_there_and_stops_on_the_goal_node():
    assert walk(PlannerAgent(), goal_at((0.0, 2.0))) == [R, F, F, STOP]  # 2 m to the right of the start
    assert walk(PlannerAgent(), goal_at((2.2, -0.1))) == [F, F, STOP]  # snapped to the nearest node


def test_the_sounding_diagnostic_carries_the_goal_through_silence():
    assert walk(SoundingPlannerAgent(), goal_at((3.0, 0.0), sounding_steps=1)) == [F, F, F, STOP]
    assert walk(PlannerAgent(), goal_at((3.0, 0.0), sounding_steps=1))[1] != F  # the decoy misleads it


def test_a_location_source_plugs_in_and_the_stop_radius_is_an_option():
    def ahead_three_metres(env_indices, observations, privileged):  # heard once, at the start
        heard = observations["pose"][:, 3] == 0
        return np.tile([3.0, 0.0], (len(env_indices), 1)), heard

    assert walk(PlannerAgent(location_source=ahead_three_metres), lambda pose: {}) == [F, F, F, STOP]
    near = PlannerAgent(location_source=ahead_three_metres, stop_radius=1.0)
    assert walk(near, lambda pose: {}) == [F, F, STOP]
    with pytest.raises(SavibenchError, match="has no weights"):
        PlannerAgent(checkpoint="weights.pt")
    with pytest.raises(SavibenchError, match="cannot be negative"):
        PlannerAgent(stop_radius=-1.0)


@pytest.fixture(scope="module")
def runtime():
    return TaskRuntime("unheard", episode_count=4)


def play(agent, episodes, runtime) -> list[dict]:
    records = []
    run_episodes(agent, runtime, episodes, seed=0, perfect_stopping=False, num_envs=2, on_record=records.append)
    return sorted(records, key=lambda r: r["episode_id"])


def test_both_diagnostics_find_goals_in_real_homes_and_are_deterministic(runtime):
    told = play(PlannerAgent(), runtime.episodes, runtime)
    assert sum(r["success"] for r in told) >= 2  # the true goal and a map: most goals are found
    assert all(r["actions"][-1] == STOP or len(r["actions"]) == 500 for r in told)
    shortest = min(runtime.episodes, key=lambda e: e.duration)  # the most silence
    again = {r["episode_id"]: r["actions"] for r in told}[shortest.episode_id]
    assert len(again) > shortest.duration + 1  # it walked on in silence
    assert play(PlannerAgent(), [shortest], runtime)[0]["actions"] == again
    # told the exact offset once, f_λ carries it through silence without loss: the same walk
    assert play(SoundingPlannerAgent(), [shortest], runtime)[0]["actions"] == again
