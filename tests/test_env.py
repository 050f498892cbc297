"""The gymnasium, vector and batch envs: API conformance, determinism, rewards, oracles, bad input."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import savibench.envs  # noqa: F401  (registers the env)
from savibench import tasks
from savibench.envs import ENV_ID
from savibench.envs.audionav import SemanticAudioNavEnv, make_batch
from savibench.envs.core import STOP
from savibench.envs.pipeline import EnvGroups, group_slices
from savibench.envs.runtime import TaskRuntime
from savibench.envs.vector import BatchedAudioNavEnv
from savibench.episodes import fewest_actions
from savibench.errors import SavibenchError
from savibench.planning import fewest_actions_action
from savibench.tasks import task_names
from savibench.train.policy import policy_inputs

SMALL = 4  # episodes per small runtime: they land in the first scenes of the split
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def unheard_runtime():
    return TaskRuntime("unheard", episode_count=SMALL)


@pytest.mark.parametrize("task", task_names())
def test_check_env_every_task(task):
    env = gymnasium.make(ENV_ID, task=task, episode_count=SMALL)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert set(obs) == set(env.unwrapped.runtime.task.observations)


def test_a_wheel_carries_every_task_file_where_tasks_dir_looks(tmp_path, monkeypatch):
    # setuptools' build_py, configured by pyproject.toml alone, as `pip install .` runs it
    from setuptools import find_packages
    from setuptools.config.pyprojecttoml import apply_configuration
    from setuptools.dist import Distribution

    monkeypatch.chdir(REPO)
    dist = apply_configuration(Distribution(), REPO / "pyproject.toml")
    found = find_packages(str(REPO), include=["savibench", "savibench.*"])
    assert sorted(dist.packages) == sorted([*found, "savibench._tasks"]), "pyproject.toml's package list is stale"
    dist.include_package_data = False  # no egg_info run, so nothing is written into the repository
    dist.script_name = "setup.py"  # what build_py excludes from the modules; a real build names it too
    build_py = dist.get_command_obj("build_py")
    build_py.build_lib = str(tmp_path)
    build_py.ensure_finalized()
    build_py.run()
    installed = tmp_path / tasks.PACKAGED_TASKS.relative_to(Path(tasks.__file__).resolve().parents[1])
    assert sorted(p.name for p in installed.glob("*.toml")) == sorted(p.name for p in (REPO / "tasks").glob("*.toml"))
    assert (tmp_path / "savibench" / "tasks.py").is_file()


def test_tasks_dir_prefers_an_installed_wheels_task_files_then_the_repository(tmp_path, monkeypatch):
    monkeypatch.delenv("SAVIBENCH_TASKS", raising=False)
    assert tasks.tasks_dir() == tasks.REPOSITORY_TASKS  # the tests run on a checkout (an editable install)
    packaged = tmp_path / "_tasks"
    packaged.mkdir()
    shutil.copy(REPO / "tasks" / "unheard.toml", packaged)
    monkeypatch.setattr(tasks, "PACKAGED_TASKS", packaged)
    assert tasks.tasks_dir() == packaged and tasks.task_names() == ["unheard"]
    assert tasks.load_task("unheard").path == str(packaged / "unheard.toml")
    monkeypatch.setattr(tasks, "PACKAGED_TASKS", tmp_path / "missing")
    assert tasks.tasks_dir() == tasks.REPOSITORY_TASKS
    monkeypatch.setenv("SAVIBENCH_TASKS", str(packaged))
    monkeypatch.setattr(tasks, "PACKAGED_TASKS", REPO / "tasks")
    assert tasks.tasks_dir() == packaged


def test_same_seed_same_observations(unheard_runtime):
    def rollout(seed):
        env = SemanticAudioNavEnv(runtime=unheard_runtime)
        obs, _ = env.reset(seed=seed)
        frames = [obs]
        rng = np.random.default_rng(seed)
        for _ in range(12):
            obs, *_ = env.step(int(rng.integers(1, 4)))
            frames.append(obs)
        return frames

    a, b = rollout(5), rollout(5)
    for fa, fb in zip(a, b, strict=True):
        for key in fa:
            assert np.array_equal(fa[key], fb[key]), key
    assert any(np.abs(f["spectrogram"]).sum() > 0 for f in a)


def test_sound_stops_after_duration(unheard_runtime):
    env = SemanticAudioNavEnv(runtime=unheard_runtime)
    episode = unheard_runtime.episodes[0]
    obs, info = env.reset(options={"episode_id": episode.episode_id})
    assert np.abs(obs["spectrogram"]).sum() > 0 and info["privileged"]["sound_on"]
    for _ in range(episode.duration + 1):
        obs, _, terminated, truncated, info = env.step(2)  # turning never ends an episode
    assert not (terminated or truncated)
    assert not info["privileged"]["sound_on"]
    assert np.all(obs["spectrogram"] == 0)


def test_reward_and_termination(unheard_runtime):
    env = SemanticAudioNavEnv(runtime=unheard_runtime)
    _, info = env.reset(options={"episode_id": unheard_runtime.episodes[1].episode_id})
    total, d0 = 0.0, info["privileged"]["geodesic_distance"]
    while True:
        _, reward, terminated, truncated, info = env.step(info["privileged"]["oracle_action"])
        total += reward
        if terminated or truncated:
            break
    steps = len(info["actions"])
    assert terminated and info["metrics"]["success"] == 1.0 and info["metrics"]["spl"] == 1.0
    assert total == pytest.approx(10.0 + d0 - 0.01 * steps, abs=1e-4)


def test_vector_env_make_vec_and_autoreset(unheard_runtime):
    vec = gymnasium.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", task="unheard",
                             episode_count=SMALL)
    obs, _ = vec.reset(seed=0)
    assert obs["rgb"].shape == (3, 64, 64, 3) and obs["spectrogram"].shape == (3, 65, 26, 2)
    _, _, terminated, _, infos = vec.step(np.zeros(3, dtype=np.int64))  # STOP ends every episode
    assert terminated.all() and "final_info" in infos
    assert vec.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP


def test_vector_infos_match_the_single_env_infos_stacked(unheard_runtime):
    from savibench.envs.vector import BatchedAudioNavEnv, stack_infos

    def same(a, b):
        if isinstance(a, dict):
            return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
        if isinstance(a, np.ndarray) and a.dtype == object:
            return b.dtype == object and len(a) == len(b) and all(
                np.array_equal(x, y) for x, y in zip(a, b, strict=True))
        return a.dtype.kind == b.dtype.kind and np.array_equal(a, b)

    vec = BatchedAudioNavEnv(3, runtime=unheard_runtime)
    _, infos = vec.reset(seed=3)
    rng = np.random.default_rng(3)
    for step in range(40):
        assert same(infos, stack_infos([vec.batch.info(i) for i in range(3)]))
        pose = vec.batch.observations()["pose"]
        for i, s in enumerate(vec.batch.states):  # pose relative to the start, from first principles
            delta = s.scene.node_positions[s.node] - s.scene.node_positions[s.episode.start_node]
            f = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]])[s.episode.start_heading]
            assert np.allclose(pose[i, :2], [delta[:2] @ f, delta[0] * f[1] - delta[1] * f[0]])
            assert pose[i, 3] == s.steps
        actions = rng.integers(0, 4, 3) if step % 9 == 8 else rng.integers(1, 4, 3)
        _, _, terminated, truncated, infos = vec.step(actions)
        for i in np.flatnonzero(terminated | truncated):
            assert "metrics" in infos["final_info"] and infos["final_info"]["_metrics"][i]
        infos = {k: v for k, v in infos.items() if not k.lstrip("_").startswith("final")}


def _reference_geodesic_action(scene, goal_distance, node, heading):
    """The per-node search the table replaced: of the moves that get closer, the fewest turns, lowest heading."""
    if goal_distance[node] == 0:
        return STOP
    best = None
    for h in range(4):
        target = scene.forward_table[node, h]
        if target >= 0 and goal_distance[target] < goal_distance[node]:
            cost = min((h - heading) % 4, 4 - (h - heading) % 4)
            best = (cost, h) if best is None or cost < best[0] else best
    if best is None:
        return STOP
    if best[1] == heading:
        return 1
    return 2 if (best[1] - heading) % 4 in (1, 2) else 3  # TURN_LEFT takes h to h + 1


def test_geodesic_action_table_matches_the_per_node_search(unheard_runtime):
    from savibench.planning import geodesic_actions

    batch = make_batch(unheard_runtime, 1)
    for episode in unheard_runtime.episodes:
        batch.reset_env(0, episode)
        s = batch.states[0]
        table = geodesic_actions(s.scene, s.goal_distance)
        assert table.shape == (s.scene.num_nodes, 4)
        reference = [[_reference_geodesic_action(s.scene, s.goal_distance, n, h) for h in range(4)]
                     for n in range(s.scene.num_nodes)]
        assert np.array_equal(table, reference)


def test_bad_input(unheard_runtime):
    env = SemanticAudioNavEnv(runtime=unheard_runtime)
    env.reset(seed=0)
    with pytest.raises(SavibenchError, match="out of range"):
        env.step(7)
    with pytest.raises(SavibenchError, match="unknown episode id"):
        env.reset(options={"episode_id": "nope"})
    with pytest.raises(SavibenchError, match="unknown task"):
        TaskRuntime("unhaerd")


def _play_all(policy: str) -> list[dict]:
    runtime = TaskRuntime("unheard")  # all 1000 test episodes
    batch = make_batch(runtime, 1, observation_keys=())
    metrics = []
    for episode in runtime.episodes:
        batch.reset_env(0, episode)
        state = batch.states[0]
        table = fewest_actions(state.scene, episode.view_points) if policy == "fewest" else None
        while True:
            if policy == "fewest":
                action = fewest_actions_action(state.scene, table, state.node, state.heading)
            else:
                action = batch.info(0)["privileged"]["oracle_action"]
            _, terminated, truncated, infos = batch.step(np.array([action]))
            if terminated[0] or truncated[0]:
                metrics.append(infos[0]["metrics"])
                break
    return metrics


def test_oracles_over_all_unheard_test_episodes():
    shortest = _play_all("geodesic")
    assert len(shortest) == 1000
    assert all(m["success"] == 1.0 and m["spl"] == 1.0 for m in shortest)
    fewest = _play_all("fewest")
    assert all(m["success"] == 1.0 and m["sna"] == 1.0 for m in fewest)


def test_stop_on_another_instance_fails(unheard_runtime):
    runtime = unheard_runtime
    for episode in runtime.episodes:
        scene = runtime.scene(episode.scene_id)
        twins = [o for o in scene.objects if o.category == episode.object_category and o.id != episode.object_id
                 and set(o.view_points) - set(episode.view_points)]
        if twins:
            break
    else:
        raise AssertionError("none of the small set's episodes has a second instance of its category")
    batch = make_batch(runtime, 1, observation_keys=())
    batch.reset_env(0, episode)
    node = sorted(set(twins[0].view_points) - set(episode.view_points))[0]
    batch.states[0].node = node  # teleport onto the other instance's view point
    _, terminated, _, infos = batch.step(np.array([STOP]))
    assert terminated[0] and infos[0]["metrics"]["success"] == 0.0


def test_env_groups_in_a_worker_match_the_envs_stepped_here_and_report_errors_in_one_line(unheard_runtime):
    def make_groups():
        return [BatchedAudioNavEnv(size, runtime=unheard_runtime) for size in (1, 2)]

    groups, local = EnvGroups(make_groups), make_groups()
    assert groups.num_groups == 2 and group_slices(3, 2) == [slice(0, 2), slice(2, 3)]
    assert group_slices(1, 2) == [slice(0, 1)]
    for g in range(2):
        remote, here = groups.reset(g, seed=g), local[g].reset(seed=g)
        np.testing.assert_array_equal(remote[0]["spectrogram"], here[0]["spectrogram"])
    rng = np.random.default_rng(0)
    for _ in range(5):
        actions = [rng.integers(1, 4, size=n) for n in (1, 2)]
        for g in range(2):
            groups.step_async(g, actions[g])
        for g in range(2):
            remote, here = groups.step_wait(g), local[g].step(actions[g])
            np.testing.assert_array_equal(remote[0]["spectrogram"], here[0]["spectrogram"])
            np.testing.assert_array_equal(remote[1], here[1])
    with pytest.raises(SavibenchError, match="out of order"):
        groups.step_async(0, np.array([1]))
        groups.step_wait(1)
    groups.step_wait(0)
    groups.step_async(1, np.array([7, 1]))
    with pytest.raises(SavibenchError, match="actions must be 2 integers in 0..3"):
        groups.step_wait(1)
    groups._process.kill()
    groups._process.join()
    with pytest.raises(SavibenchError, match="env worker process died"):
        groups.reset(0, seed=0)
    groups.close()


def test_the_env_worker_exits_when_its_learner_dies(tmp_path):
    script = tmp_path / "learner.py"
    script.write_text(textwrap.dedent("""
        import os
        from savibench.envs.pipeline import EnvGroups

        class Idle:
            def close(self):
                pass

        groups = EnvGroups(lambda: [Idle()])
        print(groups._process.pid, flush=True)
        os._exit(0)  # no cleanup, as under SIGKILL
    """))
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    worker = int(proc.stdout.split()[0])
    status = Path(f"/proc/{worker}/status")
    for _ in range(100):
        if not status.exists() or "zombie" in status.read_text():
            break
        time.sleep(0.05)
    assert not status.exists() or "zombie" in status.read_text(), "the env worker outlived its learner"


def test_an_env_worker_whose_learner_dies_mid_step_exits_without_a_traceback(tmp_path):
    script = tmp_path / "learner.py"
    script.write_text(textwrap.dedent("""
        import os, time
        import numpy as np
        from savibench.envs.pipeline import EnvGroups

        class Slow:
            def step(self, actions):
                time.sleep(0.5)
                return actions

            def close(self):
                pass

        groups = EnvGroups(lambda: [Slow()])
        groups.step_async(0, np.array([1]))
        os._exit(0)  # killed while the worker is stepping
    """))
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr  # stderr closes when the worker exits


def test_the_privileged_goal_vector_is_the_goal_in_the_agents_heading_frame(unheard_runtime):
    episode = unheard_runtime.episodes[0]
    scene = unheard_runtime.scene(episode.scene_id)
    batch = make_batch(unheard_runtime, 1, observation_keys=())
    batch.reset_env(0, episode)
    gx, gy, _ = episode.goal_position
    for node in (0, len(scene.node_positions) // 2):
        x, y, _ = scene.node_positions[node]
        # heading 0 faces +x, and each left turn adds a quarter turn counterclockwise (+x -> +y)
        for heading, expected in ((0, (gx - x, -(gy - y))), (1, (gy - y, gx - x)), (2, (x - gx, gy - y)),
                                  (3, (y - gy, x - gx))):
            batch.states[0].node, batch.states[0].heading = node, heading
            vector = batch.info(0)["privileged"]["goal_vector"]
            np.testing.assert_allclose(vector, [*expected, np.hypot(gx - x, gy - y)], atol=1e-5)
    vector_env = BatchedAudioNavEnv(3, runtime=unheard_runtime, observation_keys=())
    _, infos = vector_env.reset(seed=0)
    inputs = policy_inputs({}, infos["privileged"], (), ("goal_vector",))  # as a policy reads it: (B, 3)
    assert inputs["goal_vector"].shape == (3, 3) and inputs["goal_vector"].dtype == torch.float32
