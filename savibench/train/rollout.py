"""Rollout storage: up to T steps of N envs, GAE returns, and recurrent minibatches split by env.

Everything is time-major (T, N, ...). ``masks[t]`` is 0 where the input at step t is the first of
a new episode (the previous one ended at t - 1), so the policy's state is reset there and no value
is bootstrapped across the boundary. Truncated episodes are treated like terminated ones, as in
habitat's PPO. A minibatch holds every stored step of a subset of the envs, so the policy can be
replayed from the state it had at the start of the rollout: any state dict of (N, ...) tensors (a GRU's
hidden state; a memory policy's stored embeddings, from which it rebuilds each step's memory).

A *step* here is a decision of the policy. For an agent acting through options (a waypoint walked by
a planner over several env steps, :mod:`savibench.train.options`) the reward stored is the sum over the
option's env steps; the trainer counts env steps for budgets separately.

``labels`` are training-only facts (an agent's ``label_keys``, e.g. the goal's offset for an auxiliary
loss), stored beside the inputs and handed to the losses in :attr:`Minibatch.labels`, never to the policy's
forward pass.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
import torch


@dataclass
class Minibatch:
    """Every stored step of some envs: inputs and labels (T, n, ...), the policy state before step 0 (n, ...),
    the rest (T, n)."""

    inputs: dict[str, torch.Tensor]
    state: dict[str, torch.Tensor]
    masks: torch.Tensor
    actions: torch.Tensor
    old_log_probs: torch.Tensor
    old_values: torch.Tensor
    returns: torch.Tensor
    advantages: torch.Tensor
    labels: dict[str, torch.Tensor] = field(default_factory=dict)


class RolloutStorage:
    """One rollout; filled step by step with :meth:`insert`, then :meth:`compute_returns`."""

    def __init__(self, num_steps: int, inputs: dict[str, torch.Tensor], state: dict[str, torch.Tensor],
                 labels: dict[str, torch.Tensor] | None = None):
        """``inputs`` and ``labels`` (N, ...) are the first step's; ``state`` the policy state before it."""
        first = next(iter(state.values()))
        num_envs, device = first.shape[0], first.device
        self.num_steps, self.num_envs = num_steps, num_envs
        self.inputs = self._buffers(inputs, device)
        self.labels = self._buffers(labels or {}, device)
        self.initial_state = {key: value.clone() for key, value in state.items()}
        self.masks = torch.zeros(num_steps + 1, num_envs, device=device)  # the first inputs start new episodes
        self.actions = torch.zeros(num_steps, num_envs, dtype=torch.long, device=device)
        self.log_probs = torch.zeros(num_steps, num_envs, device=device)
        self.values = torch.zeros(num_steps + 1, num_envs, device=device)
        self.rewards = torch.zeros(num_steps, num_envs, device=device)
        self.returns = torch.zeros(num_steps, num_envs, device=device)
        self.advantages = torch.zeros(num_steps, num_envs, device=device)
        self.steps = 0

    def _buffers(self, first: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
        """(T + 1, N, ...) buffers for per-step tensors, step 0 set to ``first``."""
        buffers = {key: torch.zeros(self.num_steps + 1, *value.shape, dtype=value.dtype, device=device)
                   for key, value in first.items()}
        for key, value in first.items():
            buffers[key][0].copy_(value)
        return buffers

    def current(self) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """The inputs (N, ...) and masks (N,) the policy acts on next."""
        return {key: value[self.steps] for key, value in self.inputs.items()}, self.masks[self.steps]

    def insert(self, actions: torch.Tensor, log_probs: torch.Tensor, values: torch.Tensor, rewards: torch.Tensor,
               next_inputs: dict[str, torch.Tensor], next_masks: torch.Tensor,
               next_labels: dict[str, torch.Tensor] | None = None) -> None:
        """Record one step: what was done on the current inputs, and the inputs (and labels) it led to."""
        t = self.steps
        self.actions[t], self.log_probs[t], self.values[t], self.rewards[t] = actions, log_probs, values, rewards
        for key, value in next_inputs.items():
            self.inputs[key][t + 1].copy_(value)
        for key, value in (next_labels or {}).items():
            self.labels[key][t + 1].copy_(value)
        self.masks[t + 1] = next_masks
        self.steps += 1

    def compute_returns(self, next_value: torch.Tensor, gamma: float, gae_lambda: float) -> None:
        """GAE(λ) returns and normalised advantages over the stored steps; ``next_value`` bootstraps the last."""
        steps = self.steps
        self.values[steps] = next_value
        gae = torch.zeros(self.num_envs, device=self.values.device)
        for t in reversed(range(steps)):
            keep = self.masks[t + 1]
            delta = self.rewards[t] + gamma * self.values[t + 1] * keep - self.values[t]
            gae = delta + gamma * gae_lambda * keep * gae
            self.returns[t] = gae + self.values[t]
        advantages = self.returns[:steps] - self.values[:steps]
        self.advantages[:steps] = (advantages - advantages.mean()) / (advantages.std() + 1e-5)

    def minibatches(self, num_minibatches: int, rng: np.random.Generator) -> Iterator[Minibatch]:
        """The stored steps split into ``num_minibatches`` groups of whole envs, in an order drawn from ``rng``."""
        steps = self.steps
        for group in np.array_split(rng.permutation(self.num_envs), num_minibatches):
            envs = torch.as_tensor(group, device=self.values.device)

            def pick(value: torch.Tensor, envs: torch.Tensor = envs) -> torch.Tensor:
                # index_select, not value[:steps, envs]: advanced indexing of image frames is ~12x
                # slower on CPU (13.6 vs 1.1 ms for 64 steps x 8 envs of uint8 RGB) for the same copy.
                return value[:steps].index_select(1, envs)

            yield Minibatch(
                inputs={key: pick(value) for key, value in self.inputs.items()},
                state={key: value.index_select(0, envs) for key, value in self.initial_state.items()},
                masks=pick(self.masks), actions=pick(self.actions), old_log_probs=pick(self.log_probs),
                old_values=pick(self.values), returns=pick(self.returns), advantages=pick(self.advantages),
                labels={key: pick(value) for key, value in self.labels.items()})

    def next_rollout(self, state: dict[str, torch.Tensor]) -> None:
        """Start the next rollout from the last stored inputs; ``state`` is the policy state before them."""
        for value in (*self.inputs.values(), *self.labels.values()):
            value[0].copy_(value[self.steps])
        self.masks[0] = self.masks[self.steps]
        self.initial_state = {key: value.clone() for key, value in state.items()}
        self.steps = 0
