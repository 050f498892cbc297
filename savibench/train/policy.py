"""The policy protocol every learning agent's network follows, and the recurrent actor-critic most share.

A policy (:class:`ActorCritic`) maps *prepared inputs* and a *state* to action logits, values, the next
state and auxiliary outputs. The state is a dict of tensors whose first axis is the env, (N, ...): a GRU's
hidden state (``{"hidden": (N, H)}``), or a memory with its padding mask and write position; the trainer,
the rollout storage and the recurrent minibatches handle any such dict by slicing that axis, so a new kind
of memory needs no change outside its policy. Sequences are time-major: inputs (T, N, ...) and ``masks``
(T, N) holding 0 where a new episode starts at that step. A policy resets its state wherever a mask is 0.

What a policy may add to training, each optional:

- ``auxiliary_losses(output, batch)``: named loss terms (already weighted) added to PPO's objective on
  every minibatch and logged under their names (e.g. SAVi's descriptor on training-only labels, which
  ``batch.labels`` holds; see :mod:`savibench.train.rollout`).
- ``parameter_groups(lr)``: optimizer parameter groups, so parts of a network can have their own learning
  rate; the default is one group of every trainable parameter at ``lr``.
- ``rollout_objectives()``: objectives trained on each update's rollout *before* the PPO step, with their own
  optimizer, epochs and parameters (e.g. SAVi's on-policy location predictor: 5 epochs of MSE, Adam 1e-3,
  no RL gradient), see :class:`RolloutObjective`.
- ``reads_previous_action``: True gives the policy the previous step's action as the input ``prev_action``
  ((N,) long, :data:`NO_PREVIOUS_ACTION` at an episode's first step; SAVi's memory elements embed it).
- ``parts()``: named sub-networks that ``savibench train --freeze`` and ``--reinit`` address (two-stage
  training); the default names the policy's children and, prefixed ``encoder.``, its encoder's.

An agent supplies the observation encoder of a :class:`RecurrentActorCritic`: a module with an ``output_size``
that maps a dict of input tensors, each (B, ...), to features (B, output_size). An encoder may also have a
``prepare`` that maps observation tensors to its inputs (a float view, log levels); :meth:`ActorCritic.prepare`
applies it, once per observation (the trainer stores prepared inputs).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import torch
from torch import nn

NUM_ACTIONS = 4  # STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT
STOP_ACTION = 0
PREVIOUS_ACTION = "prev_action"  # the input a policy with reads_previous_action gets: the last action taken
NO_PREVIOUS_ACTION = NUM_ACTIONS  # its value at an episode's first step
# A fresh policy is near-uniform over the three movements and STOPs with probability ~2.7%
# (logit -2.5 against three zeros): its episodes then last ~37 steps rather than the ~4 of a
# uniform policy. Measured on chen / unheard / cpu: with a zero STOP logit, random continuation
# has a negative value (walks drift away from the goal and pay -0.01 a step), STOP's advantage is
# positive everywhere, and the policy settled on episodes of ~2 steps before it could learn
# anything else; from -2.5 it first drifts towards STOP, then its episodes lengthen and its
# reward turns positive (savibench's choice; the official code starts from zero).
INITIAL_STOP_LOGIT = -2.5
NO_STOP_LOGIT = -1e4  # the STOP logit of a policy that cannot STOP: probability exp(-1e4) = 0

State = dict[str, torch.Tensor]  # a policy's state: tensors whose first axis is the env


class PolicyOutput(NamedTuple):
    """What a policy's forward pass gives: logits (T, N, A), values (T, N), the state after the last step and
    auxiliary outputs (T, N, ...) by name (e.g. a descriptor's predictions, for its losses)."""

    logits: torch.Tensor
    values: torch.Tensor
    state: State
    aux: dict[str, torch.Tensor]


@dataclass
class RolloutObjective:
    """A loss trained on each rollout before the PPO step, with its own optimizer over ``parameters``.

    ``loss(policy, batch)`` returns the scalar to minimise on a :class:`~savibench.train.rollout.Minibatch`;
    ``epochs`` passes of ``num_minibatches`` steps of Adam at ``lr``. Its parameters should receive no
    gradient from PPO's loss (compute what the policy reads from them without gradient)."""

    name: str
    parameters: list[nn.Parameter]
    loss: Callable[[nn.Module, object], torch.Tensor]
    lr: float = 1e-3
    epochs: int = 5
    num_minibatches: int = 1
    max_grad_norm: float | None = None
    adam_eps: float = 1e-8
    optimizer: torch.optim.Optimizer | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.optimizer is None:
            self.optimizer = torch.optim.Adam(self.parameters, lr=self.lr, eps=self.adam_eps)


def policy_options(memory_size: int | None = None, ablation: str | None = None,
                   category_checkpoint: str | None = None) -> dict:
    """The keyword arguments of an agent's ``build_policy`` beyond preset and keys: only what was asked for, so
    agents without a memory (or ablations, or a pretrained category predictor) keep their two-argument
    ``build_policy``."""
    options = {"memory_size": None if memory_size is None else int(memory_size), "ablation": ablation,
               "category_checkpoint": category_checkpoint}
    return {key: value for key, value in options.items() if value is not None}


def policy_inputs(observations: dict[str, np.ndarray], privileged: dict[str, np.ndarray],
                  observation_keys: Sequence[str], privileged_keys: Sequence[str]) -> dict[str, torch.Tensor]:
    """The declared observations and privileged facts of a batch (each (B, ...)) as tensors."""
    inputs = {key: torch.as_tensor(observations[key]) for key in observation_keys}
    inputs.update(fact_tensors(privileged, privileged_keys))
    return inputs


def fact_tensors(facts: dict[str, np.ndarray], keys: Sequence[str]) -> dict[str, torch.Tensor]:
    """Batched privileged facts (or training labels) as tensors (B, ...)."""
    tensors = {}
    for key in keys:
        value = np.asarray(facts[key])
        # A vector fact (e.g. goal_vector) is an object array of per-env arrays in gymnasium's info layout.
        tensors[key] = torch.as_tensor(np.stack(value) if value.dtype == object else value)
    return tensors


def select_envs(state: State, envs: torch.Tensor | slice) -> State:
    """The state of some envs (an index tensor or a slice along the env axis)."""
    if isinstance(envs, slice):
        return {key: value[envs] for key, value in state.items()}
    return {key: value.index_select(0, envs) for key, value in state.items()}


def assign_envs(state: State, envs: slice, new: State) -> None:
    """Write ``new`` into the envs ``envs`` of ``state``, in place."""
    for key, value in new.items():
        state[key][envs] = value


def join_states(parts: Sequence[State]) -> State:
    """States of consecutive env groups joined along the env axis."""
    return {key: torch.cat([part[key] for part in parts]) for key in parts[0]}


class ActorCritic(nn.Module, ABC):
    """The policy protocol (see the module docstring): subclasses implement ``initial_state`` and ``forward``.

    ``can_stop`` False pins the STOP logit far below the others (not -inf, so entropies stay finite):
    an agent evaluated with perfect stopping gains nothing from its own STOP, and the stop warm-up
    masks it for a while."""

    can_stop: bool = True
    reads_previous_action: bool = False

    @torch.no_grad()
    def prepare(self, observations: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The network's inputs for observation tensors (any leading dims): the encoder's ``prepare``, if any.
        No gradient flows through it: prepared inputs are stored, so a ``prepare`` must not hold learnt
        parameters."""
        prepare = getattr(getattr(self, "encoder", None), "prepare", None)
        return observations if prepare is None else prepare(observations)

    @abstractmethod
    def initial_state(self, num_envs: int) -> State:
        """The state of ``num_envs`` fresh episodes, on the policy's device."""

    @abstractmethod
    def forward(self, inputs: dict[str, torch.Tensor], state: State, masks: torch.Tensor) -> PolicyOutput:
        """Prepared inputs (T, N, ...), state, masks (T, N) -> :class:`PolicyOutput`."""

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    def mask_stop(self, logits: torch.Tensor) -> torch.Tensor:
        """``logits`` with STOP pinned far below the others if this policy cannot STOP."""
        if self.can_stop:
            return logits
        return logits.index_fill(-1, torch.tensor([STOP_ACTION], device=logits.device), NO_STOP_LOGIT)

    def step(self, inputs: dict[str, torch.Tensor], state: State, masks: torch.Tensor) -> PolicyOutput:
        """One step: inputs (N, ...), masks (N,) -> the forward pass's output without the time axis."""
        output = self({key: value.unsqueeze(0) for key, value in inputs.items()}, state, masks.unsqueeze(0))
        return PolicyOutput(output.logits[0], output.values[0], output.state,
                            {key: value[0] for key, value in output.aux.items()})

    @torch.no_grad()
    def act(self, inputs: dict[str, torch.Tensor], state: State, masks: torch.Tensor,
            generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, State]:
        """Sample one action per env: prepared inputs (N, ...), masks (N,) -> actions (N,), their
        log-probabilities (N,), values (N,) and the new state."""
        output = self.step(inputs, state, masks)
        log_probs = torch.log_softmax(output.logits, dim=-1)
        actions = torch.multinomial(log_probs.exp(), 1, generator=generator).squeeze(1)
        return actions, log_probs.gather(1, actions.unsqueeze(1)).squeeze(1), output.values, output.state

    @torch.no_grad()
    def value(self, inputs: dict[str, torch.Tensor], state: State, masks: torch.Tensor) -> torch.Tensor:
        """The value (N,) of prepared inputs (N, ...) after ``state``, masks (N,)."""
        return self.step(inputs, state, masks).values

    # --- what a policy may add to training (module docstring) ---------------------------------
    def auxiliary_losses(self, output: PolicyOutput, batch) -> dict[str, torch.Tensor]:
        """Named, weighted loss terms added to PPO's on a minibatch (none by default)."""
        return {}

    def parameter_groups(self, lr: float) -> list[dict]:
        """Optimizer parameter groups of the trainable parameters (default: one group at ``lr``)."""
        return [{"params": [p for p in self.parameters() if p.requires_grad], "lr": lr}]

    def rollout_objectives(self) -> list[RolloutObjective]:
        """Objectives trained on each rollout before the PPO step (none by default)."""
        return []

    def parts(self) -> dict[str, nn.Module]:
        """Named sub-networks for ``--freeze`` / ``--reinit``: the children, and the encoder's as ``encoder.NAME``."""
        named = dict(self.named_children())
        encoder = named.get("encoder")
        if encoder is not None:
            named.update({f"encoder.{name}": child for name, child in encoder.named_children()})
        return named


class GRUStateEncoder(nn.Module):
    """A one-layer GRU over time-major features whose state is zeroed wherever an episode starts."""

    def __init__(self, input_size: int, hidden_size: int):
        super().__init__()
        self.gru = nn.GRU(input_size, hidden_size)
        for name, parameter in self.gru.named_parameters():
            if "weight" in name:
                nn.init.orthogonal_(parameter)
            else:
                nn.init.zeros_(parameter)

    def forward(self, features: torch.Tensor, hidden: torch.Tensor, masks: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """``features`` (T, N, F), ``hidden`` (N, H), ``masks`` (T, N) -> outputs (T, N, H), last state (N, H)."""
        steps = features.shape[0]
        # nn.GRU runs whole stretches between the steps where some episode restarts; only there
        # does the loop have to stop and zero the restarting slots' state.
        restarts = ((masks[1:] == 0).any(dim=1).nonzero().flatten() + 1).tolist()
        bounds = [0, *restarts, steps]
        state = hidden.unsqueeze(0)
        outputs = []
        for begin, end in zip(bounds[:-1], bounds[1:], strict=True):
            state = state * masks[begin].view(1, -1, 1)
            output, state = self.gru(features[begin:end], state)
            outputs.append(output)
        return torch.cat(outputs), state.squeeze(0)


def actor_critic_heads(width: int, num_actions: int) -> tuple[nn.Linear, nn.Linear]:
    """The linear actor and critic heads: an initial policy independent of the input, STOP at
    :data:`INITIAL_STOP_LOGIT`."""
    actor, critic = nn.Linear(width, num_actions), nn.Linear(width, 1)
    nn.init.orthogonal_(actor.weight, gain=0.01)
    nn.init.orthogonal_(critic.weight)
    nn.init.zeros_(actor.bias)
    with torch.no_grad():
        actor.bias[STOP_ACTION] = INITIAL_STOP_LOGIT
    nn.init.zeros_(critic.bias)
    return actor, critic


class RecurrentActorCritic(ActorCritic):
    """Observation encoder -> GRU state encoder -> categorical policy over the 4 actions and a value.
    Its state is ``{"hidden": (N, H)}``."""

    def __init__(self, encoder: nn.Module, hidden_size: int, num_actions: int = NUM_ACTIONS, can_stop: bool = True,
                 extra_inputs: int = 0):
        """``extra_inputs``: features a subclass concatenates to the encoder's before the GRU."""
        super().__init__()
        self.encoder = encoder
        self.can_stop = can_stop
        self.hidden_size = hidden_size
        self.state_encoder = GRUStateEncoder(encoder.output_size + extra_inputs, hidden_size)
        self.actor, self.critic = actor_critic_heads(hidden_size, num_actions)

    def initial_state(self, num_envs: int) -> State:
        """The GRU state of ``num_envs`` fresh episodes: ``hidden`` (N, H) zeros."""
        return {"hidden": torch.zeros(num_envs, self.hidden_size, device=self.critic.weight.device)}

    def forward(self, inputs: dict[str, torch.Tensor], state: State, masks: torch.Tensor) -> PolicyOutput:
        """Prepared inputs (T, N, ...), state ``hidden`` (N, H), masks (T, N) -> logits, values, next state."""
        steps, num_envs = masks.shape
        features = self.encoder({key: value.flatten(0, 1) for key, value in inputs.items()})
        outputs, hidden = self.state_encoder(features.view(steps, num_envs, -1), state["hidden"], masks)
        return PolicyOutput(self.mask_stop(self.actor(outputs)), self.critic(outputs).squeeze(-1),
                            {"hidden": hidden}, {})
