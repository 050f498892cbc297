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

LOSS_NAMES = ("loss", "policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction")  # + auxiliary ones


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
    linear_lr_decay: bool = False  # the learning rate falls linearly to 0 over the run's env steps (AV-WaN's)


def ppo_losses(policy: nn.Module, batch: Minibatch, config: PPOConfig) -> dict[str, torch.Tensor]:
    """The PPO objective's parts on one minibatch, plus the policy's auxiliary loss terms under their own
    names; ``loss`` is the total to minimise (the auxiliary terms come weighted by the policy)."""
    output = policy(batch.inputs, batch.state, batch.masks)
    all_log_probs = torch.log_softmax(output.logits, dim=-1)
    log_probs = all_log_probs.gather(-1, batch.actions.unsqueeze(-1)).squeeze(-1)
    entropy = -(all_log_probs.exp() * all_log_probs).sum(-1).mean()
    ratio = torch.exp(log_probs - batch.old_log_probs)
    surrogate = torch.min(ratio * batch.advantages,
                          ratio.clamp(1 - config.clip, 1 + config.clip) * batch.advantages)
    policy_loss = -surrogate.mean()
    values = output.values
    clipped_values = batch.old_values + (values - batch.old_values).clamp(-config.clip, config.clip)
    value_loss = 0.5 * torch.max((values - batch.returns) ** 2, (clipped_values - batch.returns) ** 2).mean()
    loss = config.value_coef * value_loss + policy_loss - config.entropy_coef * entropy
    auxiliary = policy.auxiliary_losses(output, batch)
    clash = sorted(set(auxiliary) & set(LOSS_NAMES))
    if clash:
        raise ValueError(f"auxiliary loss names {clash} clash with PPO's own; rename them")
    for term in auxiliary.values():
        loss = loss + term
    with torch.no_grad():
        approx_kl = (batch.old_log_probs - log_probs).mean()
        clip_fraction = ((ratio - 1).abs() > config.clip).float().mean()
    return {"loss": loss, "policy_loss": policy_loss, "value_loss": value_loss, "entropy": entropy,
            "approx_kl": approx_kl, "clip_fraction": clip_fraction, **auxiliary}


class PPO:
    """The optimisers and the update step of one policy: the policy's rollout objectives first, each with
    its own optimiser, then PPO (with its auxiliary losses) over the policy's parameter groups."""

    def __init__(self, policy: nn.Module, config: PPOConfig,
                 sync_gradients: Callable[[list[torch.Tensor]], None] | None = None):
        self.policy = policy
        self.config = config
        self.sync_gradients = sync_gradients
        self.optimizer = torch.optim.Adam(policy.parameter_groups(config.lr), lr=config.lr, eps=config.adam_eps)
        self.objectives = policy.rollout_objectives()
        self.initial_lrs = [group["lr"] for group in self.optimizer.param_groups]

    def anneal(self, progress: float) -> None:
        """With ``linear_lr_decay``, set each parameter group's learning rate to its initial one times
        (1 - ``progress``), ``progress`` being the share of the run's env steps done; otherwise nothing."""
        if self.config.linear_lr_decay:
            for group, initial in zip(self.optimizer.param_groups, self.initial_lrs, strict=True):
                group["lr"] = initial * max(0.0, 1.0 - progress)

    def _step(self, loss: torch.Tensor, optimizer: torch.optim.Optimizer, max_grad_norm: float | None) -> None:
        parameters = [p for group in optimizer.param_groups for p in group["params"] if p.requires_grad]
        optimizer.zero_grad()
        loss.backward()
        if self.sync_gradients is not None:
            self.sync_gradients([p.grad for p in parameters])
        if max_grad_norm is not None:
            nn.utils.clip_grad_norm_(parameters, max_grad_norm)
        optimizer.step()

    def update(self, storage: RolloutStorage, rng: np.random.Generator) -> dict[str, float]:
        """The rollout objectives, then ``epochs`` passes of ``num_minibatches`` PPO steps over a rollout; the
        mean of each loss part (a rollout objective's under its name)."""
        totals: dict[str, float] = {}
        for objective in self.objectives:
            losses = []
            for _ in range(objective.epochs):
                for batch in storage.minibatches(objective.num_minibatches, rng):
                    loss = objective.loss(self.policy, batch)
                    self._step(loss, objective.optimizer, objective.max_grad_norm)
                    losses.append(float(loss.detach()))
            totals[objective.name] = float(np.mean(losses))
        sums: dict[str, float] = {}
        count = 0
        for _ in range(self.config.epochs):
            for batch in storage.minibatches(self.config.num_minibatches, rng):
                parts = ppo_losses(self.policy, batch, self.config)
                self._step(parts["loss"], self.optimizer, self.config.max_grad_norm)
                for name, value in parts.items():
                    sums[name] = sums.get(name, 0.0) + float(value.detach())
                count += 1
        return {**{name: total / count for name, total in sums.items()}, **totals}

    def state_dict(self) -> dict:
        """The optimisers' states (PPO's, and each rollout objective's by name)."""
        return {"ppo": self.optimizer.state_dict(),
                "objectives": {objective.name: objective.optimizer.state_dict() for objective in self.objectives}}

    def load_state_dict(self, state: dict) -> None:
        """The inverse of :meth:`state_dict`."""
        self.optimizer.load_state_dict(state["ppo"])
        for objective in self.objectives:
            if objective.name in state["objectives"]:
                objective.optimizer.load_state_dict(state["objectives"][objective.name])

    @torch.no_grad()
    def evaluate_loss(self, storage: RolloutStorage) -> float:
        """The total PPO loss over a whole rollout as one batch (for checking that updates reduce it)."""
        (batch,) = storage.minibatches(1, np.random.default_rng(0))
        return float(ppo_losses(self.policy, batch, self.config)["loss"])
