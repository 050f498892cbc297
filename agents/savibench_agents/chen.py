"""Chen et al. (AV-Nav, SoundSpaces): RGB-D CNN + audio CNN + GRU actor-critic, trained end to end with PPO.

Model: the RGB-D view and the binaural spectrogram are encoded separately (three convolutions and a
fully connected layer each, :mod:`savibench.train.encoders`), concatenated, and fed to a GRU whose
state drives a categorical policy over STOP / FORWARD / LEFT / RIGHT and a value head. It sees no
pose and keeps no map; it must learn to STOP itself. On the distractor task it also reads the
target's one-hot category (``optional_observation_keys``), concatenated with the embeddings.

Sizes per training preset (``--preset``):
    paper   conv channels 32-64-32 (vision and audio), 512-wide embeddings, GRU 512 (the paper's)
    cpu     conv channels 8-16-16, 128-wide embeddings, GRU 128
Training: PPO with the training preset's settings (``paper``: SAVi's official ones; ``cpu``: the
same but 32 envs, 64-step rollouts and lr 1e-3, see :mod:`savibench.train.trainer`); actions are sampled per
episode slot with a seeded generator (:class:`savibench.train.agent.LearnedAgent`). The audio CNN
reads the spectrogram as log levels (:func:`savibench.train.encoders.audio_levels`).

Shipped weights (``weights/chen-unheard-cpu.pt``, float16): seed 0 of ``savibench train --agent chen
--task unheard --preset cpu --steps 2000000`` on homes g4 with acoustics a2 (the plan's budget, in
the repository's ``leaderboards/plan.toml``); ``savibench eval --agent chen`` uses them when no --checkpoint is given.
Its run (metrics, resumable checkpoint) is the repository's ``leaderboards/runs/chen-unheard-cpu-g4a2-s0``. On the
distractor task, whose target category the policy reads as an extra input, it uses ``weights/chen-distractor-cpu.pt``
instead: the same recipe with ``--task distractor`` (``leaderboards/runs/chen-distractor-cpu-g4a2-s0``).

    savibench train --agent chen --task unheard --preset cpu --out runs/chen
    savibench eval --agent chen --checkpoint runs/chen/best.pt --task unheard
"""

from __future__ import annotations

import torch
from torch import nn

from savibench.sim.semantics import CATEGORIES
from savibench.train.agent import LearnedAgent, shipped_weights
from savibench.train.encoders import AudioEncoder, NetworkSizes, VisualEncoder, network_sizes
from savibench.train.policy import RecurrentActorCritic


class AudioVisualEncoder(nn.Module):
    """RGB-D embedding and audio embedding, concatenated; plus the target's one-hot category where
    the task gives it (the paper's distractor setting: "we input the one-hot encoding of the target
    object to all models and concatenate it with their state features")."""

    def __init__(self, sizes: NetworkSizes, with_category: bool = False):
        super().__init__()
        self.visual = VisualEncoder(sizes)
        self.audio = AudioEncoder(sizes)
        self.with_category = with_category
        self.output_size = self.visual.output_size + self.audio.output_size + (len(CATEGORIES) if with_category else 0)

    def prepare(self, observations: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """``rgb``, ``depth``, ``spectrogram`` and, if built with it, ``category`` -> the RGB-D ``view``, the
        ``audio_levels`` and ``category``."""
        prepared = {"view": self.visual.prepare(observations["rgb"], observations["depth"]),
                    "audio_levels": self.audio.prepare(observations["spectrogram"])}
        if self.with_category:
            prepared["category"] = observations["category"]
        return prepared

    def forward(self, inputs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Prepared inputs (B, ...) -> (B, output_size)."""
        parts = [self.visual(inputs["view"]), self.audio(inputs["audio_levels"])]
        if self.with_category:
            parts.append(inputs["category"].float())
        return torch.cat(parts, dim=-1)


class ChenAgent(LearnedAgent):
    """AV-Nav: audio-visual GRU actor-critic."""

    name = "chen"
    version = "1.0"
    observation_keys: tuple[str, ...] = ("rgb", "depth", "spectrogram")
    default_checkpoint = shipped_weights("savibench_agents", "chen-unheard-cpu.pt")
    task_checkpoints = {"distractor": shipped_weights("savibench_agents", "chen-distractor-cpu.pt")}
    privileged_keys: tuple[str, ...] = ()

    optional_observation_keys: tuple[str, ...] = ("category",)

    @classmethod
    def build_policy(cls, preset: str, observation_keys: tuple[str, ...] | None = None) -> RecurrentActorCritic:
        """A fresh AV-Nav policy with ``preset``'s widths (reading ``category`` too if it is among the keys)."""
        sizes = network_sizes(preset)
        return RecurrentActorCritic(AudioVisualEncoder(sizes, "category" in (observation_keys or ())), sizes.hidden)
