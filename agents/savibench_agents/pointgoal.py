"""PointGoal RL, a diagnostic: RGB-D CNN + the privileged goal vector + GRU, with perfect stopping.

Not one of the paper's agents. It answers where chen's learning stops: told exactly where the goal is
(habitat's PointGoal with GPS and compass: the goal's forward and rightward offset and its straight-line
distance, the declared privileged fact ``goal_vector``), does the same visual CNN, GRU and PPO budget learn to
navigate these homes? ``pointgoal-sounding`` gets the vector only while the target sounds, and zeros (with
a flag) once it has stopped, as an ideal listener would: the best any audio encoder could extract. Both use
the evaluator's perfect stopping, like ObjectGoal, so they measure navigation, not stopping. Results they
produce are flagged privileged and belong on no leaderboard.

    savibench train --agent pointgoal --task unheard --preset cpu --steps 1000000 --out runs/pointgoal
    savibench eval --agent pointgoal --checkpoint runs/pointgoal/best.pt --perfect-stopping
"""

from __future__ import annotations

import torch
from torch import nn

from savibench.train.agent import LearnedAgent
from savibench.train.encoders import NetworkSizes, VisualEncoder, network_sizes
from savibench.train.policy import RecurrentActorCritic

GOAL_SCALE = 10.0  # metres per unit of the goal vector the network reads
GOAL_EMBEDDING = 32


class GoalVisualEncoder(nn.Module):
    """RGB-D embedding concatenated with an embedding of [goal vector / 10 m, shown]."""

    def __init__(self, sizes: NetworkSizes, while_sounding: bool):
        super().__init__()
        self.visual = VisualEncoder(sizes)
        self.while_sounding = while_sounding
        self.goal = nn.Sequential(nn.Linear(4, GOAL_EMBEDDING), nn.ReLU())
        self.output_size = self.visual.output_size + GOAL_EMBEDDING

    def prepare(self, observations: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """``rgb``, ``depth``, ``goal_vector`` (and ``sound_on``) -> the RGB-D ``view`` and ``goal`` (..., 4)."""
        goal = observations["goal_vector"].float() / GOAL_SCALE
        shown = (observations["sound_on"].float().unsqueeze(-1) if self.while_sounding
                 else torch.ones_like(goal[..., :1]))
        return {"view": self.visual.prepare(observations["rgb"], observations["depth"]),
                "goal": torch.cat([goal * shown, shown], dim=-1)}

    def forward(self, inputs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Prepared inputs (B, ...) -> (B, output_size)."""
        return torch.cat([self.visual(inputs["view"]), self.goal(inputs["goal"])], dim=-1)


class PointGoalAgent(LearnedAgent):
    """Vision plus the true goal vector at every step, with perfect stopping."""

    name = "pointgoal"
    version = "1.0"
    observation_keys: tuple[str, ...] = ("rgb", "depth")
    privileged_keys: tuple[str, ...] = ("goal_vector",)
    perfect_stopping = True
    while_sounding = False

    @classmethod
    def build_policy(cls, preset: str, observation_keys: tuple[str, ...] | None = None) -> RecurrentActorCritic:
        """A fresh PointGoal policy with ``preset``'s widths."""
        sizes = network_sizes(preset)
        return RecurrentActorCritic(GoalVisualEncoder(sizes, cls.while_sounding), sizes.hidden, can_stop=False)


class SoundingPointGoalAgent(PointGoalAgent):
    """Vision plus the true goal vector while the target sounds (zeros after), with perfect stopping."""

    name = "pointgoal-sounding"
    privileged_keys: tuple[str, ...] = ("goal_vector", "sound_on")
    while_sounding = True
