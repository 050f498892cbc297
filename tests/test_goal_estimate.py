"""f_λ, the goal estimate carried through silence: hand-computed poses, averaging, reset, bad input.

Poses are [forward, rightward, heading (rad, left positive), step] relative to the start, as the env's
``pose`` observation. Each expected offset below was worked out by hand from where the goal lies in the
start frame. (Checked to fail: swapping the sign of sin in ``heading_rotation`` breaks every turn case.)
"""

from __future__ import annotations

import numpy as np
import pytest

from savibench.envs.audionav import make_batch
from savibench.envs.runtime import TaskRuntime
from savibench.errors import SavibenchError
from savibench.goal_estimate import UNHEARD_LOCATION, GoalEstimate, to_agent_frame, to_start_frame
from savibench.planning import STOP, TURN_LEFT, TURN_RIGHT

QUARTER = np.pi / 2


def pose(forward: float, rightward: float, quarter_turns_left: int, step: int = 0) -> np.ndarray:
    return np.array([[forward, rightward, quarter_turns_left * QUARTER, step]])


def heard_at_start(offset=(2.0, 1.0)) -> GoalEstimate:
    """An estimate that heard the goal 2 m ahead and 1 m to the right of the start pose, then silence."""
    estimate = GoalEstimate(1)
    estimate.update([0], pose(0, 0, 0), [True], np.array([offset]))
    return estimate


def test_before_any_sound_the_estimate_is_ten_ten_and_the_category_uniform():
    estimate, poses = GoalEstimate(2), np.vstack([pose(0, 0, 0), pose(3, 1, 1)])
    estimate.update([0, 1], poses, [False, False], np.ones((2, 2)), np.ones((2, 21)))
    np.testing.assert_allclose(estimate.locations([0, 1], poses), [UNHEARD_LOCATION, UNHEARD_LOCATION])
    np.testing.assert_allclose(estimate.categories([0, 1]), np.full((2, 21), 1 / 21))


@pytest.mark.parametrize(("where", "expected"), [
    (pose(0, 0, 1, 1), (-1.0, 2.0)),   # turned left: the goal is 1 m behind, 2 m to the right
    (pose(0, 0, -1, 1), (1.0, -2.0)),  # turned right: 1 m ahead, 2 m to the left
    (pose(0, 0, 2, 2), (-2.0, -1.0)),  # turned around
    (pose(1, 0, 0, 1), (1.0, 1.0)),    # moved 1 m forward
    (pose(0, -1, 1, 2), (-2.0, 2.0)),  # turned left, then moved 1 m (to the start's left)
    (pose(2, 1, 0, 4), (0.0, 0.0)),    # standing on it
])
def test_through_silence_the_estimate_stays_where_it_was_heard(where, expected):
    estimate = heard_at_start()
    estimate.update([0], where, [False], np.array([[9.0, 9.0]]))  # a silent step's prediction is ignored
    np.testing.assert_allclose(estimate.locations([0], where)[0], expected, atol=1e-12)
    np.testing.assert_allclose(estimate.goal_points([0], where)[0], (2.0, 1.0), atol=1e-12)


def test_while_sounding_the_new_prediction_is_averaged_with_the_carried_estimate():
    estimate = heard_at_start()
    here = pose(1, 0, 1, 1)  # moved 1 m forward, turned left: the old estimate is 1 m behind, 1 m right
    estimate.update([0], here, [True], np.array([[3.0, 1.0]]))  # heard: 3 m ahead, 1 m right
    np.testing.assert_allclose(estimate.locations([0], here)[0], (1.0, 1.0))  # 0.5·(3, 1) + 0.5·(−1, 1)
    np.testing.assert_allclose(estimate.goal_points([0], here)[0], (2.0, -1.0))


def test_the_category_logits_are_averaged_while_sounding_and_kept_through_silence():
    estimate = GoalEstimate(1)
    first, second = np.zeros((1, 21)), np.zeros((1, 21))
    first[0, 3], second[0, 5] = 4.0, 2.0
    estimate.update([0], pose(0, 0, 0), [True], logits=first)
    np.testing.assert_allclose(estimate.categories([0]), first)  # the first sound is taken as it is
    estimate.update([0], pose(0, 0, 1, 1), [True], logits=second)
    estimate.update([0], pose(0, 0, 2, 2), [False], logits=np.full((1, 21), 50.0))
    np.testing.assert_allclose(estimate.categories([0]), 0.5 * first + 0.5 * second)


def test_weight_one_keeps_only_the_latest_prediction_and_reset_forgets_the_episode():
    estimate = GoalEstimate(1, weight=1.0)
    estimate.update([0], pose(0, 0, 0), [True], np.array([[2.0, 1.0]]))
    estimate.update([0], pose(1, 0, 0, 1), [True], np.array([[5.0, 0.0]]))
    np.testing.assert_allclose(estimate.goal_points([0], pose(1, 0, 0, 1))[0], (6.0, 0.0))
    estimate.reset(0)
    np.testing.assert_allclose(estimate.locations([0], pose(0, 0, 0))[0], UNHEARD_LOCATION)


def test_slots_are_independent_and_batched_in_the_order_given():
    estimate = GoalEstimate(3)
    poses = np.vstack([pose(0, 0, 0), pose(0, 0, 1)])
    estimate.update([2, 0], poses, [True, True], np.array([[1.0, 0.0], [0.0, 1.0]]))
    np.testing.assert_allclose(estimate.goal_points([0, 2], poses[::-1]), [[1.0, 0.0], [1.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(estimate.locations([1], pose(0, 0, 0))[0], UNHEARD_LOCATION)


def test_the_two_frames_are_inverse():
    rng = np.random.default_rng(0)
    poses = np.column_stack([rng.normal(size=(5, 2)), rng.integers(-2, 3, 5) * QUARTER, np.arange(5)])
    offsets = rng.normal(size=(5, 2))
    np.testing.assert_allclose(to_agent_frame(to_start_frame(offsets, poses), poses), offsets, atol=1e-12)


def test_carried_from_the_first_step_it_matches_the_envs_goal_vector_along_an_oracle_walk():
    runtime = TaskRuntime("unheard", episode_count=1)
    batch = make_batch(runtime, 1, observation_keys=("pose",))
    batch.reset_env(0, runtime.episodes[0])
    estimate, turned = GoalEstimate(1), False
    for step in range(40):
        info, poses = batch.info(0)["privileged"], batch.observations()["pose"]
        estimate.update([0], poses, [step == 0], info["goal_vector"][None, :2])  # told once, then silent
        np.testing.assert_allclose(estimate.locations([0], poses)[0], info["goal_vector"][:2], atol=1e-4)
        if info["oracle_action"] == STOP:
            break
        turned |= info["oracle_action"] in (TURN_LEFT, TURN_RIGHT)
        batch.step(np.array([info["oracle_action"]]), with_infos=False)
    assert step > 3 and turned  # the walk moved and turned


def test_bad_input_is_a_one_line_error():
    with pytest.raises(SavibenchError, match="λ"):
        GoalEstimate(1, weight=0.0)
    with pytest.raises(SavibenchError, match="2 poses and 1 sounding flags for 2 env slots"):
        GoalEstimate(2).update([0, 1], np.vstack([pose(0, 0, 0)] * 2), [True])
