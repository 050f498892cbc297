"""`savibench data audio`: the offline dataset of labelled sounding steps.

Every dataset here is a few dozen pairs on the first train home of the cpu preset (``homes=1``), so one
scene and its acoustics build per test session.
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys

import numpy as np
import pytest
import torch

from savibench.data import audio_pairs
from savibench.data.audio_pairs import (
    MANIFEST,
    AudioPairsSpec,
    build_audio_pairs,
    dataset_dir,
    load_audio_pairs,
    shard_plans,
)  # fmt: skip
from savibench.envs.runtime import TaskRuntime
from savibench.envs.vector import BatchedAudioNavEnv
from savibench.episodes import Episode
from savibench.errors import SavibenchError
from savibench.sim.scene import load_scene
from savibench.sim.sounds import load_sound_bank

SPEC = AudioPairsSpec(split="train", pairs=48, seed=3, homes=1)


@pytest.fixture(scope="module")
def small_shards(monkeypatch_module):
    """SPEC built with 16-pair shards (three shards), so resuming can be tested on a few pairs."""
    monkeypatch_module.setattr(audio_pairs, "SHARD_PAIRS", 16)
    build_audio_pairs(SPEC)
    return SPEC


@pytest.fixture(scope="module")
def monkeypatch_module():
    with pytest.MonkeyPatch.context() as patch:
        yield patch


def shard_arrays(spec: AudioPairsSpec) -> list[dict[str, np.ndarray]]:
    return list(audio_pairs._shards(spec, dataset_dir(spec)))


def test_the_same_arguments_give_byte_identical_arrays_and_another_seed_others(small_shards):
    first = shard_arrays(small_shards)
    assert len(first) == len(shard_plans(small_shards)) == 3
    shutil.rmtree(dataset_dir(small_shards))  # everything is drawn again
    build_audio_pairs(small_shards)
    again = shard_arrays(small_shards)
    for a, b in zip(first, again, strict=True):
        assert a.keys() == b.keys() and all(a[k].tobytes() == b[k].tobytes() for k in a)
    other = dataclasses.replace(small_shards, seed=4)
    build_audio_pairs(other)
    assert dataset_dir(other) != dataset_dir(small_shards)
    assert shard_arrays(other)[0]["node"].tobytes() != first[0]["node"].tobytes()


def test_an_interrupted_build_resumes_by_skipping_finished_shards(small_shards, monkeypatch):
    folder = dataset_dir(small_shards)
    reference = shard_arrays(small_shards)
    (folder / MANIFEST).unlink()  # a build killed before its end has no manifest ...
    (folder / "shard-00001.npz").unlink()  # ... and lacks its later shards
    (folder / "shard-00002.npz").write_bytes(b"truncated")  # or has a damaged one (atomic writes prevent it)
    with pytest.raises(SavibenchError, match="no finished train audio dataset"):
        load_audio_pairs(small_shards)
    drawn = []
    original = audio_pairs.draw_shard
    monkeypatch.setattr(audio_pairs, "draw_shard", lambda spec, plan, renderer: (
        drawn.append(plan.index), original(spec, plan, renderer))[1])
    with pytest.warns(UserWarning, match="corrupt or truncated"):
        build_audio_pairs(small_shards)
    assert drawn == [1, 2]  # shard 0 was kept, not drawn again
    for a, b in zip(reference, shard_arrays(small_shards), strict=True):
        assert all(a[k].tobytes() == b[k].tobytes() for k in a)


def test_the_spectrogram_and_labels_are_what_the_env_observes_at_that_pose(small_shards):
    data = load_audio_pairs(small_shards)
    arrays = np.concatenate([shard["spectrogram"] for shard in shard_arrays(small_shards)])
    assert torch.equal(data.spectrogram, torch.from_numpy(arrays)) and len(data) == 48
    shards = shard_arrays(small_shards)
    scene = load_scene("train", 0, "cpu")
    episodes = []
    for k in range(6):  # a one-step episode per pair: starting at the pair's pose, the env plays window `offset`
        pair = {key: value[k] for key, value in shards[0].items()}
        obj = scene.object(int(pair["object_id"]))
        episodes.append(Episode(
            episode_id=f"pair-{k}", scene_id=str(pair["scene_id"]), start_node=int(pair["node"]),
            start_heading=int(pair["heading"]), object_id=obj.id, object_category=obj.category,
            goal_position=tuple(obj.position), view_points=obj.view_points, goal_room=obj.room, sound_id=obj.category,
            offset=int(pair["window"]), duration=15, geodesic_distance=0.0, num_action=0))
    env = BatchedAudioNavEnv(len(episodes), runtime=TaskRuntime("unheard", split="train", episodes=episodes),
                             observation_keys=("spectrogram",))
    observations, infos = env.reset(seed=0, options={"episode_ids": [e.episode_id for e in episodes]})
    observed = observations["spectrogram"]
    assert np.abs(observed).max() > 0.01  # the env hears something, so equality below is not between silences
    np.testing.assert_array_equal(data.spectrogram[:6].numpy(), observed.astype(np.float16))
    facts = infos["privileged"]
    np.testing.assert_allclose(data.goal_offset[:6].numpy(), np.stack(facts["goal_vector"])[:, :2], atol=1e-5)
    np.testing.assert_allclose(data.euclidean_distance[:6].numpy(), np.stack(facts["goal_vector"])[:, 2], atol=1e-5)
    np.testing.assert_allclose(data.geodesic_distance[:6].numpy(), facts["geodesic_distance"], atol=1e-5)
    assert data.category[:6].tolist() == list(facts["category"])


def test_distractor_pairs_keep_the_targets_draws_and_sound_as_the_distractor_task_env_does(small_shards):
    spec = dataclasses.replace(small_shards, pairs=16, task="distractor", distractor=True)
    build_audio_pairs(spec)
    plain_spec = dataclasses.replace(small_shards, pairs=16)
    build_audio_pairs(plain_spec)
    mixed, plain = shard_arrays(spec)[0], shard_arrays(plain_spec)[0]
    for key in ("node", "heading", "object_id", "window", "category", "goal_offset"):  # the target's draws
        assert mixed[key].tobytes() == plain[key].tobytes(), key
    assert not np.array_equal(mixed["spectrogram"], plain["spectrogram"])  # (it fails if the distractor is silent)
    scene = load_scene("train", 0, "cpu")
    names = load_sound_bank().distractor_names("train")  # the distractor task's train homes hear the train set
    episodes = []
    for k in range(4):  # the distractor task's env at the pair's pose, with the pair's distractor where it was put
        obj = scene.object(int(mixed["object_id"][k]))
        episodes.append(Episode(
            episode_id=f"pair-{k}", scene_id=scene.scene_id, start_node=int(mixed["node"][k]),
            start_heading=int(mixed["heading"][k]), object_id=obj.id, object_category=obj.category,
            goal_position=tuple(obj.position), view_points=obj.view_points, goal_room=obj.room, sound_id=obj.category,
            offset=int(mixed["window"][k]), duration=15, geodesic_distance=0.0, num_action=0,
            distractor_sound_id=names[int(mixed["distractor_index"][k])],
            distractor_position_index=int(mixed["distractor_node"][k])))
        assert scene.distances[episodes[-1].distractor_position_index, list(obj.view_points)].min() >= 3.0
    env = BatchedAudioNavEnv(len(episodes), runtime=TaskRuntime("distractor", split="train", episodes=episodes),
                             observation_keys=("spectrogram",))
    observations, _ = env.reset(seed=0, options={"episode_ids": [e.episode_id for e in episodes]})
    np.testing.assert_array_equal(mixed["spectrogram"][:4], observations["spectrogram"].astype(np.float16))


def test_pairs_are_spread_over_homes_and_cut_into_shards():
    size = audio_pairs.SHARD_PAIRS  # (16 while this module's fixture holds it lowered)
    plans = shard_plans(AudioPairsSpec(split="val", pairs=2 * size * 11 + 11))  # 2 full shards + 1 pair per home
    assert len(plans) == 11 * 3 and [p.index for p in plans] == list(range(33))
    assert sum(p.count for p in plans) == 2 * size * 11 + 11 and max(p.count for p in plans) == size
    assert {p.home for p in plans} == set(range(11))


@pytest.mark.parametrize("arguments, message", [
    (["--split", "tarin", "--pairs", "10"], "unknown split 'tarin'. Did you mean 'train'?"),
    (["--split", "train", "--pairs", "0"], "--pairs 0 must be a positive"),
])
def test_bad_input_is_one_line_and_exit_2_with_nothing_written(arguments, message, tmp_path):
    env = {"SAVIBENCH_CACHE": str(tmp_path), "PATH": "/usr/bin:/bin", "PYTHONPATH": ":".join(sys.path)}
    proc = subprocess.run([sys.executable, "-m", "savibench", "data", "audio", *arguments], capture_output=True,
                          text=True, env=env, timeout=120)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert message in proc.stderr
    assert not (tmp_path / "datasets").exists()


@pytest.mark.parametrize("fields, message", [
    ({"split": "train", "pairs": -5}, "--pairs -5 must be a positive"),
    ({"split": "val", "pairs": 10, "homes": 12}, "--homes 12 is out of range"),
    ({"split": "val", "pairs": 10, "preset": "huge"}, "unknown preset 'huge'"),
    ({"split": "test", "pairs": 10, "task": "unhread"}, "unknown task 'unhread'"),
    ({"split": "train", "pairs": 10, "distractor": True}, "task 'unheard' has no distractor sounds"),
])
def test_a_bad_dataset_spec_is_refused_before_anything_is_drawn(fields, message):
    with pytest.raises(SavibenchError, match=message):
        AudioPairsSpec(**fields)
