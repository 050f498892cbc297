"""Benchmark of the observations themselves: how much a sounding step's spectrogram says about the goal.

It walks uniformly random movements (no STOP) through a task's episodes and, on every step whose
target still sounds, reads two cues from the observed spectrogram, as an agent could:

* the interaural level difference (ILD) of the 3-8 kHz band, where a spherical head shadows the far
  ear most, set against the oracle's next action (the privileged fewest-actions move). Its spread
  within the LEFT and RIGHT turns, and their separation d' = (mean_L - mean_R) / pooled sd, say how
  well the cue alone tells which way to turn;
* the mean level (dB of the magnitude, both ears), per band of geodesic distance to the goal.

The ILD figures are given over all sounding steps and apart for steps in the goal's area (its room, or
the open-plan area its zone belongs to) and in another, where the sound arrives through doorways and
the listener's room's reverberation. ``openings`` is the share of sounding steps 0, 1 and 2 or more
openings (doors, wide openings) away from the goal along the shortest path
(:func:`savibench.sim.stats.openings_on_path`).

These are the numbers to read when a learner does not pick up the sound: a cue whose d' is well
below 1 needs many samples to be of any use. ``samples`` keeps the per-step values (numpy arrays)
that :func:`plot_cues` draws.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from savibench.envs.runtime import TaskRuntime
from savibench.envs.vector import BatchedAudioNavEnv
from savibench.errors import SavibenchError
from savibench.planning import MOVE_FORWARD, TURN_LEFT, TURN_RIGHT
from savibench.sim.stats import openings_on_path

HIGH_BAND = slice(24, None)  # spectrogram rows from 3 kHz (each row pools four 31.25 Hz STFT bins)
DISTANCE_BANDS = ((0.0, 5.0), (5.0, 10.0), (10.0, 20.0), (20.0, np.inf))  # m of geodesic distance
ILD_BANDS = ((-np.inf, -6.0), (-6.0, -2.0), (-2.0, 2.0), (2.0, 6.0), (6.0, np.inf))  # dB


def _decibels(magnitude: np.ndarray) -> np.ndarray:
    """Mean magnitude per (sample, ear) in dB: (B, rows, 26, 2) -> (B, 2)."""
    return 20.0 * np.log10(magnitude.mean(axis=(1, 2)) + 1e-9)


def run_cue_bench(task: str = "unheard", split: str = "val", episodes: int = 100, steps: int = 3000,
                  num_envs: int = 16, seed: int = 0) -> dict:
    """Walk ``steps`` random movements in each of ``num_envs`` envs; the cue statistics described above."""
    if steps < 1 or num_envs < 1:
        raise SavibenchError(f"the cue benchmark needs at least 1 step and 1 env; got {steps} steps, {num_envs} envs.")
    runtime = TaskRuntime(task, split=split, episode_count=episodes)
    env = BatchedAudioNavEnv(num_envs, runtime=runtime, observation_keys=("spectrogram",))
    rng = np.random.default_rng(seed)
    observations, infos = env.reset(seed=seed)
    ild, level, oracle, distance, openings = [], [], [], [], []
    from_goal: dict[tuple[str, int], np.ndarray] = {}  # (scene, object) -> openings from every node
    for _ in range(steps):
        facts = infos["privileged"]
        sounding = np.asarray(facts["sound_on"], dtype=bool)
        for s in env.batch.states:
            key = (s.scene.scene_id, s.episode.object_id)
            if key not in from_goal:
                from_goal[key] = openings_on_path(s.scene, s.episode.object_id, np.arange(s.scene.num_nodes))
        crossed = [from_goal[(s.scene.scene_id, s.episode.object_id)][s.node] for s in env.batch.states]
        openings.append(np.array(crossed)[sounding])
        magnitude = np.expm1(observations["spectrogram"][sounding].astype(np.float64))  # undo the log1p
        high = _decibels(magnitude[:, HIGH_BAND])
        ild.append(high[:, 0] - high[:, 1])
        level.append(_decibels(magnitude).mean(axis=1))
        oracle.append(np.asarray(facts["oracle_action"])[sounding])
        distance.append(np.asarray(facts["geodesic_distance"], dtype=float)[sounding])
        observations, _, _, _, infos = env.step(rng.integers(MOVE_FORWARD, TURN_RIGHT + 1, num_envs))
    env.close()
    ild, level, oracle, distance, openings = (np.concatenate(parts)
                                              for parts in (ild, level, oracle, distance, openings))
    everywhere, same_room = np.ones(len(ild), dtype=bool), openings == 0
    by_room = {where: _ild_by_action(ild[chosen], oracle[chosen])
               for where, chosen in (("all", everywhere), ("goal area", same_room), ("other areas", ~same_room))}
    return {"task": task, "split": split, "steps": steps * num_envs, "sounding": len(ild),
            "ild_by_action": by_room["all"][0], "d_prime": by_room["all"][1],
            "by_room": {where: {"steps": int(n), "ild_by_action": figures[0], "d_prime": figures[1]}
                        for (where, figures), n in zip(by_room.items(), (len(ild), same_room.sum(), (~same_room).sum()),
                                                       strict=True)},
            "openings": {k: float(np.mean(openings == n) if n < 2 else np.mean(openings >= 2)) if len(ild) else 0.0
                         for k, n in (("0", 0), ("1", 1), ("2+", 2))},
            "ild_bands": [(lo, hi, float(np.mean((ild >= lo) & (ild < hi))) if len(ild) else 0.0)
                          for lo, hi in ILD_BANDS],
            "level_by_distance": [(lo, hi, float(level[m].mean()), float(level[m].std()), int(m.sum()))
                                  for lo, hi in DISTANCE_BANDS if (m := (distance >= lo) & (distance < hi)).any()],
            "level_distance_correlation": float(np.corrcoef(level, distance)[0, 1]) if len(ild) > 1 else float("nan"),
            "samples": {"ild": ild, "oracle": oracle, "same_room": same_room, "level": level, "distance": distance}}


def _ild_by_action(ild: np.ndarray, oracle: np.ndarray) -> tuple[dict, float]:
    """(mean, sd, count) of the ILD per oracle movement, and the LEFT vs RIGHT d' (nan without two of each)."""
    by_action = {name: (float(ild[oracle == action].mean()), float(ild[oracle == action].std()),
                        int((oracle == action).sum()))
                 for name, action in (("forward", MOVE_FORWARD), ("left", TURN_LEFT), ("right", TURN_RIGHT))
                 if (oracle == action).any()}
    d_prime = float("nan")
    if by_action.get("left", (0, 0, 0))[2] >= 2 and by_action.get("right", (0, 0, 0))[2] >= 2:
        (mean_l, sd_l, _), (mean_r, sd_r, _) = by_action["left"], by_action["right"]
        d_prime = (mean_l - mean_r) / max(np.sqrt((sd_l**2 + sd_r**2) / 2), 1e-9)
    return by_action, float(d_prime)


def plot_cues(result: dict, out) -> Path:
    """Histograms of the 3-8 kHz ILD per oracle movement, in the goal's area and elsewhere; level against
    distance. Writes the PNG ``out`` and returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from savibench.figures import save_figure

    samples = result["samples"]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    bins = np.linspace(-10, 10, 61)
    rooms = (("goal area", samples["same_room"]), ("other areas", ~samples["same_room"]))
    for ax, (where, chosen) in zip(axes[:2], rooms, strict=True):
        for name, action, colour in (("forward", MOVE_FORWARD, "grey"), ("left", TURN_LEFT, "tab:blue"),
                                     ("right", TURN_RIGHT, "tab:red")):
            values = samples["ild"][chosen & (samples["oracle"] == action)]
            if len(values):
                ax.hist(values, bins=bins, density=True, histtype="step", color=colour, linewidth=1.5,
                        label=f"oracle {name} ({len(values):,})")
        ax.set(title=f"{where}: d' = {result['by_room'][where]['d_prime']:.2f}",
               xlabel="ILD 3-8 kHz (dB, left - right)", ylabel="density")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    axes[2].scatter(samples["distance"], samples["level"], s=3, alpha=0.3)
    axes[2].set(title=f"level vs distance (r = {result['level_distance_correlation']:+.2f})",
                xlabel="geodesic distance to the goal (m)", ylabel="mean level (dB)")
    fig.suptitle(f"what a sounding spectrogram says: {result['task']} / {result['split']}, "
                 f"{result['sounding']:,} sounding steps of random movements", fontsize=10)
    return save_figure(fig, out, dpi=110)
