"""Benchmark of the goal descriptor as an agent actually walks: location error and category accuracy, per step
and with the aggregation f_λ, against the geodesic distance to the goal (the SAVi paper's supplementary
figure; its figures: 8.1 m / 64.5 % with aggregation, 8.4 m / 53.6 % without).

A *walker* agent (any plugin; the oracle by default) plays the task's episodes through the one evaluation
loop. A recording wrapper hands it only what it declares and, beside it, reads each step's spectrogram and
pose and the privileged truth (goal offset, category, geodesic distance, whether the target sounds). The
location predictor f_D^L and the category predictor f_D^C (supervised checkpoints of ``savibench data
train``) predict on every sounding step; :class:`savibench.goal_estimate.GoalEstimate` aggregates them.

Figures: *per step* is the raw prediction on sounding steps; *aggregated* is f_λ's estimate on every step
after the first sound (silent ones included: that is what an agent carries). The baseline ignores the sound: it
predicts the training pairs' mean offset (their dataset, named in the location checkpoint, when it is in the
cache; else (0, 0), which that mean is up to sampling noise, since the pairs' headings are drawn uniformly from
the four), per step on the same sounding steps, and *aggregated by the same f_λ* on the same steps after the
first sound, so that both rows compare an estimate with one of the same kind that knows nothing. (Files written
before ``aggregated_baseline`` was recorded compared the aggregated estimate with the per-step baseline.)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from savibench.agents import get_plugin, make_agent
from savibench.data.audio_pairs import AudioPairsSpec, load_audio_pairs
from savibench.envs.runtime import TaskRuntime
from savibench.errors import SavibenchError
from savibench.evaluate import run_episodes
from savibench.goal_estimate import GoalEstimate
from savibench.sim.acoustics import simulator_versions, versions_text
from savibench.train.supervised import load_supervised_checkpoint, load_trained_module

TRUTH = ("goal_vector", "category", "geodesic_distance", "sound_on")
DISTANCE_BINS = (0.0, 4.0, 8.0, 12.0, 16.0, 20.0, 30.0, np.inf)


class _Recorder:
    """Wraps a walker agent: the walker acts; each step's descriptor inputs and the truth are recorded."""

    def __init__(self, walker, location: torch.nn.Module, category: torch.nn.Module, baseline: np.ndarray):
        self.walker, self.location, self.category, self.baseline = walker, location, category, baseline
        self.name = walker.name
        self.observation_keys = tuple(dict.fromkeys((*walker.observation_keys, "spectrogram", "pose")))
        self.privileged_keys = tuple(dict.fromkeys((*walker.privileged_keys, *TRUTH)))
        self.estimate, self.baseline_estimate = GoalEstimate(), GoalEstimate()
        self.rows: list[dict[str, np.ndarray]] = []

    def begin_episode(self, env_index: int, seed: int) -> None:
        self.walker.begin_episode(env_index, seed)
        self.estimate.reset(env_index)
        self.baseline_estimate.reset(env_index)

    @torch.inference_mode()
    def act(self, env_indices: list[int], observations: dict[str, np.ndarray], privileged: list[dict]) -> np.ndarray:
        spectrogram = torch.as_tensor(np.asarray(observations["spectrogram"], dtype=np.float32))
        offsets = self.location(spectrogram).double().numpy()
        logits = self.category(spectrogram).double().numpy()
        sounding = np.array([bool(p["sound_on"]) for p in privileged])
        poses = np.asarray(observations["pose"], dtype=np.float64)
        self.estimate.update(env_indices, poses, sounding, offsets, logits)
        baseline = np.broadcast_to(self.baseline, offsets.shape)
        self.baseline_estimate.update(env_indices, poses, sounding, baseline)
        self.rows.append({"offset": offsets, "aggregated": self.estimate.locations(env_indices, poses),
                          "baseline": baseline,
                          "aggregated_baseline": self.baseline_estimate.locations(env_indices, poses),
                          "category": logits.argmax(1), "aggregated_category": self.estimate.categories(
                              env_indices).argmax(1), "heard": self.estimate.heard[np.asarray(env_indices)].copy(),
                          "sounding": sounding, "true_offset": np.array([p["goal_vector"][:2] for p in privileged]),
                          "true_category": np.array([p["category"] for p in privileged]),
                          "distance": np.array([p["geodesic_distance"] for p in privileged])})
        own = {key: observations[key] for key in self.walker.observation_keys}
        return self.walker.act(env_indices, own, [{k: p[k] for k in self.walker.privileged_keys} for p in privileged])


def train_mean_offset(location_checkpoint: str) -> tuple[np.ndarray, str]:
    """The mean goal offset of the location predictor's training pairs and a label for it; (0, 0) when that
    dataset is not in this machine's cache (the label says so)."""
    config = load_supervised_checkpoint(location_checkpoint)["config"]
    try:
        pairs = load_audio_pairs(AudioPairsSpec(**config["train"]))
    except (SavibenchError, KeyError, TypeError):
        return np.zeros(2), "predict (0, 0)"
    return pairs.goal_offset.double().mean(0).numpy(), "predict the train mean"


def _scores(rows: dict[str, np.ndarray], mask: np.ndarray, predicted: str, category: str,
            baseline: str) -> dict[str, float]:
    """Mean location error of the ``predicted`` row and of the ``baseline`` row, and the accuracy of the
    ``category`` row, over the ``mask``ed steps."""
    error = np.hypot(*(rows[predicted][mask] - rows["true_offset"][mask]).T)
    base = np.hypot(*(rows[baseline][mask] - rows["true_offset"][mask]).T)
    return {"steps": int(mask.sum()), "location_error_m": float(error.mean()) if mask.any() else float("nan"),
            "baseline_error_m": float(base.mean()) if mask.any() else float("nan"),
            "category_accuracy": float(np.mean(rows[category][mask] == rows["true_category"][mask]))
            if mask.any() else float("nan")}


def run_descriptor_bench(location_checkpoint: str, category_checkpoint: str, task: str = "unheard",
                         split: str = "test", episodes: int = 100, walker: str = "oracle", seed: int = 0,
                         num_envs: int = 16) -> dict:
    """Walk ``episodes`` of ``task``'s ``split`` with ``walker``; the descriptor's figures (module docstring)."""
    location, category = load_trained_module(location_checkpoint), load_trained_module(category_checkpoint)
    baseline, baseline_name = train_mean_offset(location_checkpoint)
    recorder = _Recorder(make_agent(get_plugin(walker).load()), location.float(), category.float(), baseline)
    runtime = TaskRuntime(task, split=split)
    records: list[dict] = []
    run_episodes(recorder, runtime, runtime.episodes[:episodes], seed, False, num_envs, records.append)
    rows = {key: np.concatenate([row[key] for row in recorder.rows]) for key in recorder.rows[0]}
    sounding, heard = rows["sounding"], rows["heard"]
    bins = np.digitize(rows["distance"], DISTANCE_BINS[1:-1])
    by_distance = [{"from_m": DISTANCE_BINS[b], "to_m": DISTANCE_BINS[b + 1],
                    "per_step": _scores(rows, sounding & (bins == b), "offset", "category", "baseline"),
                    "aggregated": _scores(rows, heard & (bins == b), "aggregated", "aggregated_category",
                                          "aggregated_baseline")}
                   for b in range(len(DISTANCE_BINS) - 1)]
    return {"task": task, "split": split, "episodes": len(records), "walker": walker, "simulator": simulator_versions(),
            "location_checkpoint": str(location_checkpoint), "category_checkpoint": str(category_checkpoint),
            "baseline": baseline_name, "baseline_offset": baseline.tolist(), "aggregated_baseline": "f_λ",
            "per_step": _scores(rows, sounding, "offset", "category", "baseline"),
            "aggregated": _scores(rows, heard, "aggregated", "aggregated_category", "aggregated_baseline"),
            "by_distance": by_distance}


def plot_descriptor(result: dict, out: Path, made_on: str | None = None) -> Path:
    """Location error and category accuracy against geodesic distance, per step and aggregated (PNG). ``made_on``
    names the homes and acoustics (default: the versions ``result`` records)."""
    import matplotlib.pyplot as plt

    from savibench.figures import save_figure

    figure, (left, right) = plt.subplots(1, 2, figsize=(11, 4.4))
    bins = result["by_distance"]
    # A bin's middle; the open last bin (30 m and beyond) is drawn 5 m past its start.
    centres = [(b["from_m"] + b["to_m"]) / 2 if np.isfinite(b["to_m"]) else b["from_m"] + 5.0 for b in bins]
    kinds = {"per_step": ("o-", "per sounding step"),
             "aggregated": ("s-", "aggregated by f_λ (steps after the first sound)")}
    for kind, (style, label) in kinds.items():
        left.plot(centres, [b[kind]["location_error_m"] for b in bins], style, label=label)
        right.plot(centres, [b[kind]["category_accuracy"] * 100 for b in bins], style, label=label)
    left.plot(centres, [b["per_step"]["baseline_error_m"] for b in bins], "k--",
              label=f"baseline: {result['baseline']}")
    if result.get("aggregated_baseline"):
        left.plot(centres, [b["aggregated"]["baseline_error_m"] for b in bins], "k:",
                  label="baseline aggregated by f_λ")
    ticks = [f"{b['from_m']:g}-{b['to_m']:g}" if np.isfinite(b["to_m"]) else f"{b['from_m']:g}+" for b in bins]
    ticks = [f"{tick}\nn={b['per_step']['steps']:,}" for tick, b in zip(ticks, bins, strict=True)]
    for axis in (left, right):
        axis.set_xticks(centres, ticks, fontsize=7)
        axis.grid(alpha=0.3)
    figure.supxlabel("geodesic distance to the goal (m); n = sounding steps in the bin (per-step curve)", fontsize=9)
    left.set(ylabel="location error (m)")
    right.set(ylabel="category accuracy (%)", ylim=(0, 104))
    left.set_ylim(bottom=0)
    left.legend(fontsize=7, loc="best")  # where it covers the fewest points
    right.legend(fontsize=7, loc="best")
    simulator = result.get("simulator") or {}
    made_on = made_on or versions_text(simulator.get("generator_version", "not recorded"),
                                       simulator.get("acoustics_version", "not recorded"))
    figure.suptitle(f"goal descriptor on {result['task']} {result['split']}, {result['episodes']} episodes walked by "
                    f"{result['walker']} ({made_on})\nlocation predictor {_run_name(result['location_checkpoint'])}, "
                    f"category predictor {_run_name(result['category_checkpoint'])}", fontsize=10)
    return save_figure(figure, out)


def _run_name(checkpoint: str) -> str:
    """The run of a checkpoint path: 'runs/gan-unheard-cpu-g4a2-s0/best.pt' -> 'gan-unheard-cpu-g4a2-s0' (a
    two-stage run's 'RUN/stage-1/best.pt' -> 'RUN/stage-1')."""
    path = Path(checkpoint)
    if path.suffix != ".pt" or not path.parent.name:
        return path.name
    return f"{path.parent.parent.name}/stage-1" if path.parent.name == "stage-1" else path.parent.name
