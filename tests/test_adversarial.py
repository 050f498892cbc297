"""The sound attacker, the PettingZoo adversarial env and the per-distractor-type matrix task."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from savibench.envs.adversarial import ATTACKER, NAVIGATOR, parallel_env
from savibench.envs.attacker import GAIN_BUDGET, PEAK_GAIN, STANDOFF, ScriptedAttacker
from savibench.envs.audionav import SemanticAudioNavEnv
from savibench.envs.runtime import TaskRuntime
from savibench.errors import SavibenchError
from savibench.matrix import success_matrix
from savibench.tasks import load_task

SMALL = 1  # episode: it lands in the first test scene, the only one these tests build


@pytest.fixture(scope="module")
def adversarial_runtime():
    return TaskRuntime("adversarial", episode_count=SMALL)


@pytest.fixture(scope="module")
def matrix_runtime():
    return TaskRuntime("matrix", episode_count=SMALL)


def test_pettingzoo_parallel_api(adversarial_runtime):
    parallel_api_test(parallel_env(runtime=adversarial_runtime), num_cycles=60)
    parallel_seed_test(lambda: parallel_env(runtime=adversarial_runtime), num_cycles=20)


def test_zero_sum_and_navigator_matches_gymnasium_env(adversarial_runtime):
    episode_id = adversarial_runtime.episodes[0].episode_id
    env = parallel_env(runtime=adversarial_runtime)
    env.reset(seed=3, options={"episode_id": episode_id})
    single = SemanticAudioNavEnv(runtime=adversarial_runtime)
    single.reset(options={"episode_id": episode_id})
    rng = np.random.default_rng(3)
    for _ in range(15):
        move = int(rng.integers(1, 4))
        _, rewards, terminations, truncations, infos = env.step(
            {NAVIGATOR: move, ATTACKER: env.action_space(ATTACKER).sample()})
        _, reward, *_ = single.step(move)
        assert rewards[ATTACKER] == -rewards[NAVIGATOR]
        assert rewards[NAVIGATOR] == pytest.approx(reward)
        assert infos[ATTACKER]["privileged"]["geodesic_distance"] == infos[NAVIGATOR]["privileged"]["geodesic_distance"]
    _, _, terminations, truncations, infos = env.step({NAVIGATOR: 0, ATTACKER: np.array([0, 0, 0])})
    assert terminations == {NAVIGATOR: True, ATTACKER: True} and not any(truncations.values())
    assert env.agents == [] and "metrics" in infos[NAVIGATOR]


def test_attacker_gain_stays_within_budget(adversarial_runtime):
    env = parallel_env(runtime=adversarial_runtime)
    _, infos = env.reset(options={"episode_id": adversarial_runtime.episodes[0].episode_id})
    assert infos[ATTACKER]["attack"]["gain"] == 0.0  # silent until it first acts
    loudest = len(env.gain_levels) - 1
    gains = []
    for step in range(1, 30):
        _, _, _, _, infos = env.step({NAVIGATOR: 2, ATTACKER: np.array([1, step % len(env.distractors), loudest])})
        attack = infos[ATTACKER]["attack"]
        gains.append(attack["gain"])
        assert attack["gain"] <= PEAK_GAIN
        assert attack["spent"] <= GAIN_BUDGET * (step + 1) + 1e-9
    # The silent reset step saved one step's budget: one peak-loud step, then the budget's pace.
    assert gains[:3] == pytest.approx([PEAK_GAIN, GAIN_BUDGET, GAIN_BUDGET])
    with pytest.raises(SavibenchError, match="attacker action"):
        env.step({NAVIGATOR: 2, ATTACKER: np.array([5, 0, 0])})


def _scripted_rollout(runtime: TaskRuntime) -> tuple[list, list]:
    env = SemanticAudioNavEnv(runtime=runtime)
    obs, _ = env.reset(options={"episode_id": runtime.episodes[0].episode_id})
    states, spectrograms = [env.batch.states[0].attack], [obs["spectrogram"]]
    for _ in range(12):
        obs, *_ = env.step(2)  # the navigator turns on the spot
        states.append(env.batch.states[0].attack)
        spectrograms.append(obs["spectrogram"])
    return states, spectrograms


def test_scripted_attacker_is_deterministic_and_closes_in(adversarial_runtime):
    states, spectrograms = _scripted_rollout(adversarial_runtime)
    again, spectrograms_again = _scripted_rollout(TaskRuntime("adversarial", episodes=adversarial_runtime.episodes))
    assert states == again
    assert all(np.array_equal(a, b) for a, b in zip(spectrograms, spectrograms_again, strict=True))
    episode = adversarial_runtime.episodes[0]
    scene = adversarial_runtime.scene(episode.scene_id)
    assert states[0].node == episode.distractor_position_index and states[0].distractor == episode.distractor_sound_id
    distances = [scene.distances[s.node, episode.start_node] for s in states]
    assert all(b == a - 1 or b == a <= STANDOFF for a, b in zip(distances, distances[1:], strict=False))
    assert len({s.distractor for s in states}) == len(states)  # a new distractor sound each step
    assert all(0 <= s.gain <= GAIN_BUDGET for s in states)


def test_attacker_replaces_static_distractor_and_is_heard(adversarial_runtime):
    episode = adversarial_runtime.episodes[0]
    assert episode.distractor_sound_id is not None and adversarial_runtime.clip_ids(episode)[1] is None
    heard = []
    for level in (0, 2):
        env = parallel_env(runtime=adversarial_runtime)
        env.reset(options={"episode_id": episode.episode_id})
        obs, *_ = env.step({NAVIGATOR: 2, ATTACKER: np.array([0, 0, level])})
        heard.append(obs[NAVIGATOR]["spectrogram"])
    assert heard[1].sum() > heard[0].sum() > 0


def test_gain_scales_the_rir(adversarial_runtime):
    scene = adversarial_runtime.scene(adversarial_runtime.episodes[0].scene_id)
    x, y, _ = scene.node_positions[0]
    key = (scene.scene_id, (float(x), float(y), 1.0), 5, 1)
    np.testing.assert_allclose(adversarial_runtime.rir((*key, 0.25)), 0.25 * adversarial_runtime.rir(key))


def test_scripted_attacker_needs_distractors(adversarial_runtime):
    with pytest.raises(SavibenchError, match="at least one distractor"):
        ScriptedAttacker([], adversarial_runtime.distractor_clip)
    with pytest.raises(SavibenchError, match="no distractor sounds"):
        parallel_env(runtime=TaskRuntime("unheard", episodes=adversarial_runtime.episodes))
    with pytest.raises(SavibenchError, match="no distractor sounds"):
        TaskRuntime(replace(load_task("adversarial"), distractors="none"), episodes=adversarial_runtime.episodes)


def test_matrix_episodes_cover_every_distractor_type(matrix_runtime):
    types = matrix_runtime.bank.distractor_names("test")
    assert len(types) == 18
    episodes = matrix_runtime.episodes
    assert len(episodes) == 18 * SMALL
    assert {e.episode_id.rsplit("-", 1)[1] for e in episodes} == set(types)
    assert all(e.episode_id.endswith(f"-{e.distractor_sound_id}") for e in episodes)
    assert {e.distractor_sound_id for e in episodes} == set(types)
    base = TaskRuntime("distractor", episode_count=SMALL).episodes
    for episode in episodes:
        original = next(b for b in base if episode.episode_id.startswith(f"{b.episode_id}-"))
        assert (episode.scene_id, episode.start_node, episode.object_id, episode.distractor_position_index) == (
            original.scene_id, original.start_node, original.object_id, original.distractor_position_index)
    same = TaskRuntime("matrix", task_episodes=18 * SMALL)
    assert [e.episode_id for e in same.episodes] == [e.episode_id for e in episodes]
    with pytest.raises(SavibenchError, match="multiple of its 18 distractor types"):
        TaskRuntime("matrix", task_episodes=18 * SMALL + 1)


def test_success_matrix_by_category_and_type(matrix_runtime):
    template = matrix_runtime.episodes[0]
    cells = [("toilet", "fan_2", 1.0), ("toilet", "fan_2", 0.0), ("toilet", "siren_wail_2", 1.0),
             ("sofa", "fan_2", 0.0)]
    episodes = [replace(template, episode_id=f"e{k}-{kind}", object_category=category, distractor_sound_id=kind)
                for k, (category, kind, _) in enumerate(cells)]
    results = {"task": "matrix", "split": "test", "episodes": [
        {"episode_id": e.episode_id, "success": success} for e, (*_, success) in zip(episodes, cells, strict=True)]}
    categories, types, table = success_matrix(results, TaskRuntime("matrix", episodes=episodes))
    assert categories == ["sofa", "toilet"] and types == ["fan_2", "siren_wail_2"]  # category index order, names
    np.testing.assert_array_equal(table, [[0.0, np.nan], [0.5, 1.0]])


def test_success_matrix_rebuilds_the_runtime_from_results(matrix_runtime):
    records = [{"episode_id": e.episode_id, "success": float(k % 2)} for k, e in enumerate(matrix_runtime.episodes)]
    results = {"task": "matrix", "split": "test", "dataset": {"num_task_episodes": len(records)}, "episodes": records}
    categories, types, table = success_matrix(results)
    assert len(types) == 18 and len(categories) == len({e.object_category for e in matrix_runtime.episodes})
    assert np.array_equal(table, success_matrix(results, matrix_runtime)[2], equal_nan=True)
