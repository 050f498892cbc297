"""How much goal direction a learner can read from one sounding step: a supervised probe.

:mod:`savibench.bench.cues` measures one hand-picked cue (the high-band level difference). This
benchmark asks the learner's own question: trained with labels, how well does an audio CNN of the
training preset's size predict, from a single sounding spectrogram,

* the oracle's next action (MOVE_FORWARD, TURN_LEFT or TURN_RIGHT: the first move of a shortest path,
  :func:`savibench.planning.geodesic_actions`, which is where the sound's path through the doorways
  leads; a path that starts behind the agent is a TURN_LEFT), and
* the quadrant of the goal's straight-line bearing (ahead, left, behind, right)?

Steps come from uniformly random movements; each walk STOPs after :data:`WALK_STEPS` steps, so that
most steps lie within the sound's duration (silent steps, and steps whose oracle action is STOP, are
dropped). The probe trains on the train split's homes and clips and is scored on another split's (default
val): unseen homes, and on a task whose sounds are unheard also unseen clips. Each
accuracy is set against its majority baseline (always answering the most common label of the scored
steps). A probe that barely beats its baseline says the single-step cue is weak, whatever the RL.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from savibench.envs.core import STOP
from savibench.envs.runtime import TaskRuntime
from savibench.envs.vector import BatchedAudioNavEnv
from savibench.errors import SavibenchError
from savibench.planning import MOVE_FORWARD, TURN_LEFT, TURN_RIGHT
from savibench.train.encoders import AudioEncoder, network_sizes

WALK_STEPS = 20  # random movements before a walk STOPs and a new episode (with its sound) begins
MOVES = (MOVE_FORWARD, TURN_LEFT, TURN_RIGHT)
QUADRANTS = ("ahead", "left", "behind", "right")
BATCH = 256


def bearing_quadrant(forward: np.ndarray, rightward: np.ndarray) -> np.ndarray:
    """Indices into :data:`QUADRANTS` of goal offsets in the agent's frame (90-degree sectors centred on
    ahead, left, behind and right)."""
    bearing = np.arctan2(-rightward, forward)  # counter-clockwise from ahead: left is +90 degrees
    return np.floor((bearing + np.pi / 4) / (np.pi / 2)).astype(int) % 4


def collect_sounding_steps(task: str, split: str, episodes: int | None, steps: int, num_envs: int = 32,
                           seed: int = 0) -> dict[str, torch.Tensor]:
    """Random walks' sounding steps: ``spectrogram`` (n, 65, 26, 2), ``action`` (n,) indices into
    :data:`MOVES` and ``quadrant`` (n,) indices into :data:`QUADRANTS`."""
    if steps < 1 or num_envs < 1:
        raise SavibenchError(f"the probe needs at least 1 step and 1 env; got {steps} steps, {num_envs} envs.")
    env = BatchedAudioNavEnv(num_envs, runtime=TaskRuntime(task, split=split, episode_count=episodes),
                             observation_keys=("spectrogram",))
    rng = np.random.default_rng(seed)
    observations, infos = env.reset(seed=seed)
    age = np.zeros(num_envs, dtype=int)
    parts: dict[str, list] = {"spectrogram": [], "action": [], "quadrant": []}
    for _ in range(steps):
        facts = infos["privileged"]
        oracle = np.asarray(facts["oracle_action"])
        # STOP is the oracle's action on a goal view point (and where the goal cannot be reached)
        sounding = np.asarray(facts["sound_on"], dtype=bool) & (oracle != STOP)
        if sounding.any():
            forward, rightward, _ = np.stack(facts["goal_vector"])[sounding].T
            parts["spectrogram"].append(observations["spectrogram"][sounding])
            parts["action"].append(np.searchsorted(MOVES, oracle[sounding]))
            parts["quadrant"].append(bearing_quadrant(forward, rightward))
        actions = np.where(age >= WALK_STEPS, STOP, rng.integers(1, 4, num_envs))
        observations, _, terminated, truncated, infos = env.step(actions)
        age = np.where(terminated | truncated, 0, age + 1)
    if not parts["spectrogram"]:
        raise SavibenchError(f"no sounding step in {steps} steps of {task} / {split}; walk more steps.")
    return {key: torch.as_tensor(np.concatenate(value)) for key, value in parts.items()}


def fit_probe(train: dict[str, torch.Tensor], test: dict[str, torch.Tensor], preset: str = "cpu", epochs: int = 8,
              seed: int = 0) -> list[dict[str, float]]:
    """Train the preset's audio CNN with a linear head on both labels of ``train``; per epoch, the loss and
    the accuracies on ``test``."""
    torch.manual_seed(seed)
    encoder = AudioEncoder(network_sizes(preset))
    head = nn.Linear(encoder.output_size, len(MOVES) + len(QUADRANTS))
    optimizer = torch.optim.Adam([*encoder.parameters(), *head.parameters()], lr=1e-3)
    levels, test_levels = AudioEncoder.prepare(train["spectrogram"]), AudioEncoder.prepare(test["spectrogram"])
    generator = torch.Generator().manual_seed(seed)
    history = []
    for _ in range(epochs):
        total, count = 0.0, 0
        for batch in torch.randperm(len(levels), generator=generator).split(BATCH):
            out = head(encoder(levels[batch]))
            loss = (nn.functional.cross_entropy(out[:, :len(MOVES)], train["action"][batch])
                    + nn.functional.cross_entropy(out[:, len(MOVES):], train["quadrant"][batch]))
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            total, count = total + float(loss.detach()) * len(batch), count + len(batch)
        with torch.no_grad():
            out = torch.cat([head(encoder(chunk)) for chunk in test_levels.split(BATCH * 4)])
        history.append({"loss": total / count,
                        "action": float((out[:, :len(MOVES)].argmax(1) == test["action"]).float().mean()),
                        "quadrant": float((out[:, len(MOVES):].argmax(1) == test["quadrant"]).float().mean())})
    return history


def majority_baseline(labels: torch.Tensor) -> float:
    """Accuracy of always answering the most common of ``labels``."""
    return float(torch.bincount(labels).max()) / len(labels)


def run_probe_bench(task: str = "unheard", test_split: str = "val", preset: str = "cpu", train_steps: int = 1200,
                    test_steps: int = 300, epochs: int = 8, num_envs: int = 32, seed: int = 0) -> dict:
    """Collect train-split and ``test_split`` sounding steps, fit the probe; its per-epoch history and baselines."""
    if test_split == "train":
        raise SavibenchError("the probe trains on the train split; score it on another (--split val or test).")
    train = collect_sounding_steps(task, "train", None, train_steps, num_envs, seed)
    test = collect_sounding_steps(task, test_split, None, test_steps, num_envs, seed + 1)
    return {"task": task, "test_split": test_split, "preset": preset, "train_samples": len(train["action"]),
            "test_samples": len(test["action"]), "history": fit_probe(train, test, preset, epochs, seed),
            "baseline": {"action": majority_baseline(test["action"]), "quadrant": majority_baseline(test["quadrant"])}}
