"""ObjectGoal RL: RGB-D CNN + the true goal category (one-hot) + GRU actor-critic, no audio.

The SAVi paper's baseline for what vision and the goal's category alone achieve. It reads the
category from the privileged key ``category`` (``info["privileged"]["category"]``, an index into
:data:`savibench.sim.semantics.CATEGORIES`) on every task, and is trained and evaluated with
*perfect stopping*: the evaluator issues STOP for it on a goal view point (``--perfect-stopping``),
so it only has to get there. Both are privileged; results files and leaderboards say so. Its policy
has no STOP of its own (version 1.1; 1.0 could STOP and ended 94 % of its test episodes that way,
below Random, which never STOPs).

Sizes per training preset (``--preset``):
    paper   conv channels 32-64-32, 512-wide visual embedding, GRU 512 (the paper's)
    cpu     conv channels 8-16-16, 128-wide visual embedding, GRU 128
Training: PPO with the training preset's settings (``paper``: SAVi's official ones; ``cpu``: the
same but 32 envs, 64-step rollouts and lr 1e-3, see :mod:`savibench.train.trainer`).

Shipped weights (``weights/objectgoal-unheard-cpu.pt``, float16): seed 0 of ``savibench train --agent
objectgoal --task unheard --preset cpu --steps 2000000``. It hears nothing, so the same weights serve every task.

    savibench train --agent objectgoal --task unheard --preset cpu --out runs/objectgoal
    savibench eval --agent objectgoal --checkpoint runs/objectgoal/best.pt --task unheard --perfect-stopping
"""

from __future__ import annotations

import torch
from torch import nn

from savibench.sim.semantics import CATEGORIES
from savibench.train.agent import LearnedAgent, shipped_weights
from savibench.train.encoders import NetworkSizes, VisualEncoder, network_sizes
from savibench.train.policy import RecurrentActorCritic


class CategoryVisualEncoder(nn.Module):
    """RGB-D embedding concatenated with the goal category's one-hot."""

    def __init__(self, sizes: NetworkSizes):
        super().__init__()
        self.visual = VisualEncoder(sizes)
        self.output_size = self.visual.output_size + len(CATEGORIES)

    def prepare(self, observations: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """``rgb``, ``depth`` and ``category`` -> the RGB-D ``view`` and ``category``."""
        return {"view": self.visual.prepare(observations["rgb"], observations["depth"]),
                "category": observations["category"]}

    def forward(self, inputs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Prepared inputs: ``view`` (B, ...) and ``category`` (B,) indices -> (B, output_size)."""
        category = nn.functional.one_hot(inputs["category"].long(), len(CATEGORIES)).float()
        return torch.cat([self.visual(inputs["view"]), category], dim=-1)


class ObjectGoalAgent(LearnedAgent):
    """Vision plus the true category, with perfect stopping."""

    name = "objectgoal"
    version = "1.1"
    observation_keys: tuple[str, ...] = ("rgb", "depth")
    default_checkpoint = shipped_weights("savibench_agents", "objectgoal-unheard-cpu.pt")
    privileged_keys: tuple[str, ...] = ("category",)
    perfect_stopping = True

    @classmethod
    def build_policy(cls, preset: str, observation_keys: tuple[str, ...] | None = None) -> RecurrentActorCritic:
        """A fresh ObjectGoal policy with ``preset``'s widths."""
        sizes = network_sizes(preset)
        return RecurrentActorCritic(CategoryVisualEncoder(sizes), sizes.hidden, can_stop=False)
