"""Benchmark of the observations themselves: how much a sounding step's spectrogram says about the goal.

It walks uniformly random movements (no STOP) through a task's episodes and, on every step whose
target still sounds, reads two cues from the observed spectrogram, as an agent could:

* the interaural level difference (ILD) of the 3-8 kHz band, where a spherical head shadows the far
  ear most, set against the oracle's next action (the privileged fewest-actions move). Its spread
  within the LEFT and RIGHT turns, and their separation d' = (mean_L - mean_R) / pooled sd, say how
  well the cue alone tells which way to turn;
* the mean level (dB of the magnitude, both ears), per band of geodesic distance to the goal.

These are the numbers to read when a learner does not pick up the sound: a cue whose d' is well
below 1 needs many samples to be of any use.
"""

from __future__ import annotations

import numpy as np

from savibench.envs.runtime import TaskRuntime
from savibench.envs.vector import BatchedAudioNavEnv
from savibench.planning import MOVE_FORWARD, TURN_LEFT, TURN_RIGHT

HIGH_BAND = slice(24, None)  # spectrogram rows from 3 kHz (each row pools four 31.25 Hz STFT bins)
DISTANCE_BANDS = ((0.0, 5.0), (5.0, 10.0), (10.0, 20.0), (20.0, np.inf))  # m of geodesic distance
ILD_BANDS = ((-np.inf, -6.0), (-6.0, -2.0), (-2.0, 2.0), (2.0, 6.0), (6.0, np.inf))  # dB


def _decibels(spectrogram: np.ndarray) -> np.ndarray:
    """Mean magnitude per (sample, ear) in dB of observed log1p spectrograms (B, 65, 26, 2) -> (B, 2)."""
    return 20.0 * np.log10(np.expm1(spectrogram.astype(np.float64)).mean(axis=(1, 2)) + 1e-9)


def run_cue_bench(task: str = "unheard", split: str = "val", episodes: int = 100, steps: int = 3000,
                  num_envs: int = 16, seed: int = 0) -> dict:
    """Walk ``steps`` random movements in each of ``num_envs`` envs; the cue statistics described above."""
    runtime = TaskRuntime(task, split=split, episode_count=episodes)
    env = BatchedAudioNavEnv(num_envs, runtime=runtime, observation_keys=("spectrogram",))
    rng = np.random.default_rng(seed)
    observations, infos = env.reset(seed=seed)
    ild, level, oracle, distance = [], [], [], []
    for _ in range(steps):
        facts = infos["privileged"]
        sounding = np.asarray(facts["sound_on"], dtype=bool)
        high = _decibels(observations["spectrogram"][:, HIGH_BAND])[sounding]
        ild.append(high[:, 0] - high[:, 1])
        level.append(_decibels(observations["spectrogram"])[sounding].mean(axis=1))
        oracle.append(np.asarray(facts["oracle_action"])[sounding])
        distance.append(np.asarray(facts["geodesic_distance"], dtype=float)[sounding])
        observations, _, _, _, infos = env.step(rng.integers(MOVE_FORWARD, TURN_RIGHT + 1, num_envs))
    env.close()
    ild, level, oracle, distance = (np.concatenate(parts) for parts in (ild, level, oracle, distance))
    by_action = {name: (float(ild[oracle == action].mean()), float(ild[oracle == action].std()),
                        int((oracle == action).sum()))
                 for name, action in (("forward", MOVE_FORWARD), ("left", TURN_LEFT), ("right", TURN_RIGHT))
                 if (oracle == action).any()}
    d_prime = float("nan")
    if "left" in by_action and "right" in by_action:
        (mean_l, sd_l, _), (mean_r, sd_r, _) = by_action["left"], by_action["right"]
        d_prime = (mean_l - mean_r) / max(np.sqrt((sd_l**2 + sd_r**2) / 2), 1e-9)
    return {"task": task, "split": split, "steps": steps * num_envs, "sounding": len(ild),
            "ild_by_action": by_action, "d_prime": d_prime,
            "ild_bands": [(lo, hi, float(np.mean((ild >= lo) & (ild < hi))) if len(ild) else 0.0)
                          for lo, hi in ILD_BANDS],
            "level_by_distance": [(lo, hi, float(level[m].mean()), float(level[m].std()), int(m.sum()))
                                  for lo, hi in DISTANCE_BANDS if (m := (distance >= lo) & (distance < hi)).any()],
            "level_distance_correlation": float(np.corrcoef(level, distance)[0, 1]) if len(ild) > 1 else float("nan")}
