"""``savibench bench descriptor``: the goal descriptor scored as an agent walks test episodes."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_supervised import CONFIG, TINY, pairs, tiny_width  # noqa: F401 - fixtures

from savibench.bench import descriptor as bench
from savibench.train.supervised import CategoryObjective, LocationObjective, train_supervised


class Constant(torch.nn.Module):
    """A 'predictor' that always answers the same offset."""

    def __init__(self, value):
        super().__init__()
        self.value = torch.tensor(value, dtype=torch.float32)

    def forward(self, spectrogram, category=None):
        return self.value.expand(len(spectrogram), -1)


@pytest.fixture(scope="module")
def checkpoints(pairs, tmp_path_factory):  # noqa: F811 - the fixture of test_supervised
    train, val = pairs
    root = tmp_path_factory.mktemp("descriptor")
    config = CONFIG.__class__(**{**CONFIG.__dict__, "epochs": 1})
    for objective in (LocationObjective(), CategoryObjective()):
        train_supervised(objective, train, val, root / objective.name, config)
    return str(root / "location" / "best.pt"), str(root / "category" / "best.pt")


def test_the_descriptor_bench_scores_sounding_and_aggregated_steps_by_distance(checkpoints, tmp_path, monkeypatch):
    location, category = checkpoints
    r = bench.run_descriptor_bench(location, category, episodes=2, num_envs=2)
    assert r["episodes"] == 2 and r["per_step"]["steps"] > 0
    assert r["aggregated"]["steps"] >= r["per_step"]["steps"]  # silent steps after the first sound count too
    for kind in ("per_step", "aggregated"):
        assert sum(b[kind]["steps"] for b in r["by_distance"]) == r[kind]["steps"]
        assert 0.0 <= r[kind]["category_accuracy"] <= 1.0 and np.isfinite(r[kind]["location_error_m"])
    assert r["baseline"] == "predict the train mean" and len(r["baseline_offset"]) == 2
    assert bench.plot_descriptor(r, tmp_path / "descriptor.png").stat().st_size > 10_000
    # A predictor that answers the train mean scores exactly the baseline on the sounding steps.
    mean = r["baseline_offset"]
    real_load = bench.load_trained_module
    monkeypatch.setattr(bench, "load_trained_module",
                        lambda path: Constant(mean) if path == location else real_load(path))
    constant = bench.run_descriptor_bench(location, category, episodes=2, num_envs=2)
    assert constant["per_step"]["location_error_m"] == pytest.approx(constant["per_step"]["baseline_error_m"])
    # ...and, through f_λ, exactly the aggregated baseline (not the per-step one, which re-reads it every step)
    assert constant["aggregated"]["location_error_m"] == pytest.approx(constant["aggregated"]["baseline_error_m"])
    assert r["aggregated_baseline"] == "f_λ"
    assert constant["per_step"]["steps"] == r["per_step"]["steps"]  # the same walk (the oracle is deterministic)


def test_gan_walks_to_its_predicted_goal_and_refuses_a_checkpoint_of_another_module(checkpoints):
    from savibench_agents.gan import GanAgent

    from savibench.envs.runtime import TaskRuntime
    from savibench.errors import SavibenchError
    from savibench.evaluate import run_episodes

    location, category = checkpoints
    agent = GanAgent(checkpoint=location)
    assert agent.budget["training_objective"] == "location" and agent.budget["training_pairs"] == 64
    assert agent.budget["training_seed"] == CONFIG.seed  # results files and the report name the training seed
    runtime = TaskRuntime("unheard", split="test", episode_count=2)
    records: list = []
    run_episodes(agent, runtime, runtime.episodes, 0, False, 2, records.append)
    assert len(records) == 2 and all(r["actions"][-1] == 0 for r in records if len(r["actions"]) < 500)
    silent = {"spectrogram": np.zeros((1, 65, 26, 2), dtype=np.float32)}
    _, sounding = agent._predict([0], silent, [{}])
    assert not sounding[0]  # an all-zero spectrogram is silence: the estimate is carried, not updated
    with pytest.raises(SavibenchError, match="trains module 'category'"):
        GanAgent(checkpoint=category)


def test_exported_descriptor_weights_are_float16_and_predict_like_the_checkpoint(checkpoints, tmp_path):
    from savibench.train.supervised import export_module_weights, load_trained_module

    location, _ = checkpoints
    out = tmp_path / "location-fp16.pt"
    exported = export_module_weights(location, out)
    assert exported["exported"] and all(v.dtype == torch.float16 for v in exported["module"].values()
                                        if v.is_floating_point())
    assert "optimizer" not in torch.load(out, weights_only=True)
    spectrogram = torch.rand(4, 65, 26, 2)
    with torch.no_grad():
        original, shipped = load_trained_module(location)(spectrogram), load_trained_module(out)(spectrogram)
    torch.testing.assert_close(shipped, original, atol=0.05, rtol=0.01)
