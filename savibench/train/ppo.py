"""PPO with SAVi's official settings: clipped surrogate, clipped value loss, entropy bonus, Adam.

For DD-PPO the trainer passes ``sync_gradients``, which averages the gradients over the workers
between the backward pass and the step; every worker then applies the same update to the same
parameters, so they stay identical without ever exchanging weights.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from savibench.train.rollout import Minibatch, RolloutStorage

LOSS_NAMES = ("loss", "policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction")


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters; the defaults are the official SAVi configuration."""

    clip: float = 0.2  # ratio clip, and the value clip around the rollout's values
    epochs: int = 2  # passes over each rollout
    num_minibatches: int = 2  # recurrent minibatches per pass, split by env
    lr: float = 2.5e-4  # Adam learning rate, constant (no decay)
    adam_eps: float = 1e-5
    rollout_steps: int = 150  # env steps per env between updates
    gamma: float = 0.99  # discount
    gae_lambda: float = 0.95  # GAE λ
    value_coef: float = 0.5  # weight of the value loss
    entropy_coef: float = 0.05  # weight of the entropy bonus
    max_grad_norm: float = 0.2  # gradient-norm clip


def ppo_losses(policy: nn.Module, batch: Minibatch, config: PPOConfig) -> dict[str, torch.Tensor]:
    """The PPO objective's parts on one minibatch; ``loss`` is the total to minimise."""
    logits, values, _ = policy(batch.inputs, batch.hidden, batch.masks)
    all_log_probs = torch.log_softmax(logits, dim=-1)
    log_probs = all_log_probs.gather(-1, batch.actions.unsqueeze(-1)).squeeze(-1)
    entropy = -(all_log_probs.exp() * all_log_probs).sum(-1).mean()
    ratio = torch.exp(log_probs - batch.old_log_probs)
    surrogate = torch.min(ratio * batch.advantages,
                          ratio.clamp(1 - config.clip, 1 + config.clip) * batch.advantages)
    policy_loss = -surrogate.mean()
    clipped_values = batch.old_values + (values - batch.old_values).clamp(-config.clip, config.clip)
    value_loss = 0.5 * torch.max((values - batch.returns) ** 2, (clipped_values - batch.returns) ** 2).mean()
    loss = config.value_coef * value_loss + policy_loss - config.entropy_coef * entropy
    with torch.no_grad():
        approx_kl = (batch.old_log_probs - log_probs).mean()
        clip_fraction = ((ratio - 1).abs() > config.clip).float().mean()
    return {"loss": loss, "policy_loss": policy_loss, "value_loss": value_loss, "entropy": entropy,
            "approx_kl": approx_kl, "clip_fraction": clip_fraction}


class PPO:
    """The optimiser and the update step of one policy."""

    def __init__(self, policy: nn.Module, config: PPOConfig,
                 sync_gradients: Callable[[list[torch.Tensor]], None] | None = None):
        self.policy = policy
        self.config = config
        self.sync_gradients = sync_gradients
        self.optimizer = torch.optim.Adam(policy.parameters(), lr=config.lr, eps=config.adam_eps)

    def update(self, storage: RolloutStorage, rng: np.random.Generator) -> dict[str, float]:
        """``epochs`` passes of ``num_minibatches`` gradient steps over a rollout; the mean of each loss part."""
        totals = dict.fromkeys(LOSS_NAMES, 0.0)
        parameters = [p for p in self.policy.parameters() if p.requires_grad]
        count = 0
        for _ in range(self.config.epochs):
            for batch in storage.minibatches(self.config.num_minibatches, rng):
                parts = ppo_losses(self.policy, batch, self.config)
                self.optimizer.zero_grad()
                parts["loss"].backward()
                if self.sync_gradients is not None:
                    self.sync_gradients([p.grad for p in parameters])
                nn.utils.clip_grad_norm_(parameters, self.config.max_grad_norm)
                self.optimizer.step()
                for name in LOSS_NAMES:
                    totals[name] += float(parts[name].detach())
                count += 1
        return {name: total / count for name, total in totals.items()}

    @torch.no_grad()
    def evaluate_loss(self, storage: RolloutStorage) -> float:
        """The total PPO loss over a whole rollout as one batch (for checking that updates reduce it)."""
        (batch,) = storage.minibatches(1, np.random.default_rng(0))
        return float(ppo_losses(self.policy, batch, self.config)["loss"])
