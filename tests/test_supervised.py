"""The supervised trainer: it fits a tiny dataset, keeps the best val checkpoint, resumes exactly, and its
checkpoints load with weights_only=True. Data: 64 train pairs in one train home, 32 val pairs in one val home."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import pytest
import torch

from savibench.data.audio_pairs import AudioPairsSpec, load_audio_pairs
from savibench.errors import SavibenchError
from savibench.sim.acoustics import simulator_versions
from savibench.train.descriptor import DESCRIPTOR_WIDTHS
from savibench.train.supervised import (
    CategoryObjective,
    LocationObjective,
    SupervisedConfig,
    load_supervised_checkpoint,
    load_trained_module,
    objective_named,
    train_supervised,
)  # fmt: skip

TINY = "tiny"  # a test-only width, a quarter of cpu's, so that a few epochs take seconds under load
CONFIG = SupervisedConfig(epochs=8, batch_size=16, lr=3e-3, seed=1, preset=TINY)


@pytest.fixture(scope="module", autouse=True)
def tiny_width():
    """The tiny width, on one thread: torch's threads wait on each other on a loaded machine (40x slower here)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    with pytest.MonkeyPatch.context() as patch:
        patch.setitem(DESCRIPTOR_WIDTHS, TINY, (4, 4, 8, 8))
        yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def pairs():
    return (load_audio_pairs(AudioPairsSpec(split="train", pairs=64, homes=1), build=True),
            load_audio_pairs(AudioPairsSpec(split="val", pairs=32, homes=1), build=True))


def records(run_dir) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


@pytest.mark.parametrize("objective", [CategoryObjective(), LocationObjective(),
                                       LocationObjective(category_input=True)], ids=lambda o: o.name)
def test_training_reduces_the_train_loss_and_keeps_the_best_val_checkpoint(objective, pairs, tmp_path):
    train, val = pairs
    history = train_supervised(objective, train, val, tmp_path, CONFIG)
    assert [r["epoch"] for r in history] == list(range(1, 9)) and records(tmp_path) == history
    assert history[-1]["train_loss"] < 0.7 * history[0]["train_loss"]
    best = min(history, key=lambda r: r["val_loss"])
    payload = torch.load(tmp_path / "best.pt", weights_only=True)
    assert payload["epoch"] == best["epoch"] == history[-1]["best_epoch"]
    assert payload["best_val_loss"] == pytest.approx(best["val_loss"])
    module = load_trained_module(tmp_path / "best.pt")
    batch = val.batch(torch.arange(len(val)))
    with torch.no_grad():
        assert float(objective.loss(module, batch)["loss"]) == pytest.approx(best["val_loss"], rel=1e-4)
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["objective"] == objective.name and run["config"]["train"]["pairs"] == 64
    assert set(run["baseline"]) == ({"majority_accuracy", "chance_accuracy"} if objective.name == "category"
                                    else {"mean_loss", "mean_error_m"})
    assert run["simulator"] == simulator_versions()  # which homes and acoustics the pairs came from


def test_a_resumed_run_ends_with_the_weights_of_an_uninterrupted_one(pairs, tmp_path):
    train, val = pairs
    config = SupervisedConfig(epochs=3, batch_size=16, seed=2, preset=TINY)
    train_supervised(CategoryObjective(), train, val, tmp_path / "straight", config)
    train_supervised(CategoryObjective(), train, val, tmp_path / "resumed", dataclasses.replace(config, epochs=1))
    with open(tmp_path / "resumed" / "metrics.jsonl", "a") as metrics:  # a line written just before a kill
        metrics.write(json.dumps({"epoch": 2, "val_loss": 0.0}) + "\n")
    train_supervised(CategoryObjective(), train, val, tmp_path / "resumed", config, resume=True)
    straight = load_supervised_checkpoint(tmp_path / "straight")
    resumed = load_supervised_checkpoint(tmp_path / "resumed")
    assert straight["epoch"] == resumed["epoch"] == 3
    assert all(torch.equal(straight["module"][k], resumed["module"][k]) for k in straight["module"])
    drop = {"seconds"}
    assert ([{k: v for k, v in r.items() if k not in drop} for r in records(tmp_path / "straight")]
            == [{k: v for k, v in r.items() if k not in drop} for r in records(tmp_path / "resumed")])


def test_bad_runs_are_refused_in_one_line(pairs, tmp_path):
    train, val = pairs
    config = SupervisedConfig(epochs=1, batch_size=32, preset=TINY)
    train_supervised(CategoryObjective(), train, val, tmp_path, config)
    with pytest.raises(SavibenchError, match="already holds a run; pass --resume"):
        train_supervised(CategoryObjective(), train, val, tmp_path, config)
    with pytest.raises(SavibenchError, match="trains module 'category', not 'location'"):
        train_supervised(LocationObjective(), train, val, tmp_path, config, resume=True)
    (tmp_path / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(SavibenchError, match="cannot be read"):
        train_supervised(CategoryObjective(), train, val, tmp_path, config, resume=True)
    with pytest.raises(SavibenchError, match="epochs 0 must be at least 1"):
        train_supervised(CategoryObjective(), train, val, tmp_path / "new", SupervisedConfig(epochs=0))


def test_the_data_train_command_trains_the_cpu_width_and_refuses_an_unknown_module(pairs, tmp_path):
    command = [sys.executable, "-m", "savibench", "data", "train", "--out", str(tmp_path), "--pairs", "64",
               "--val-pairs", "32", "--homes", "1", "--batch-size", "64", "--threads", "1", "--epochs", "1"]
    env = {**os.environ, "PYTHONPATH": ":".join(sys.path)}
    done = subprocess.run([*command, "--module", "location"], capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "epoch 1: val_loss" in done.stdout and [r["epoch"] for r in records(tmp_path)] == [1]
    assert load_supervised_checkpoint(tmp_path / "best.pt", "location")["preset"] == "cpu"
    with pytest.raises(SavibenchError, match="unknown supervised module 'locaton'. Did you mean 'location'"):
        objective_named("locaton")
