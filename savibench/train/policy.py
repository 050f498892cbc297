"""The recurrent actor-critic every learning agent shares: encoder -> GRU -> policy and value heads.

An agent supplies the observation encoder: a module with an ``output_size`` that maps a dict of
input tensors, each (B, ...), to features (B, output_size). An encoder may also have a ``prepare``
that maps observation tensors to its inputs (a float view, log levels); :meth:`RecurrentActorCritic.prepare`
applies it, and ``forward``, ``act`` and ``value`` take prepared inputs. This module adds the GRU state encoder
and the two linear heads. Sequences are time-major: inputs (T, N, ...), ``masks`` (T, N) holding 0
where a new episode starts at that step (its GRU state is zeroed there, 1 elsewhere), and the GRU
state (N, H) between calls.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

NUM_ACTIONS = 4  # STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT
STOP_ACTION = 0
# A fresh policy is near-uniform over the three movements and STOPs with probability ~2.7%
# (logit -2.5 against three zeros): its episodes then last ~37 steps rather than the ~4 of a
# uniform policy. Measured on chen / unheard / cpu: with a zero STOP logit, random continuation
# has a negative value (walks drift away from the goal and pay -0.01 a step), STOP's advantage is
# positive everywhere, and the policy settled on episodes of ~2 steps before it could learn
# anything else; from -2.5 it first drifts towards STOP, then its episodes lengthen and its
# reward turns positive (savibench's choice; the official code starts from zero).
INITIAL_STOP_LOGIT = -2.5
NO_STOP_LOGIT = -1e4  # the STOP logit of a policy that cannot STOP: probability exp(-1e4) = 0


def policy_inputs(observations: dict[str, np.ndarray], privileged: dict[str, np.ndarray],
                  observation_keys: Sequence[str], privileged_keys: Sequence[str]) -> dict[str, torch.Tensor]:
    """The declared observations and privileged facts of a batch (each (B, ...)) as tensors."""
    inputs = {key: torch.as_tensor(observations[key]) for key in observation_keys}
    for key in privileged_keys:
        value = np.asarray(privileged[key])
        # A vector fact (e.g. goal_vector) is an object array of per-env arrays in gymnasium's info layout.
        inputs[key] = torch.as_tensor(np.stack(value) if value.dtype == object else value)
    return inputs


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


class RecurrentActorCritic(nn.Module):
    """Observation encoder -> GRU state encoder -> categorical policy over the 4 actions and a value."""

    def __init__(self, encoder: nn.Module, hidden_size: int, num_actions: int = NUM_ACTIONS, can_stop: bool = True):
        super().__init__()
        self.encoder = encoder
        # An agent evaluated with perfect stopping gains nothing from its own STOP (the evaluator stops
        # it on a goal view point; its own STOP anywhere else is a failure), so its policy can leave
        # STOP out: the logit is pinned far below the others (not -inf, so that entropies stay finite).
        self.can_stop = can_stop
        self.hidden_size = hidden_size
        self.state_encoder = GRUStateEncoder(encoder.output_size, hidden_size)
        self.actor = nn.Linear(hidden_size, num_actions)
        self.critic = nn.Linear(hidden_size, 1)
        nn.init.orthogonal_(self.actor.weight, gain=0.01)  # an initial policy independent of the input
        nn.init.orthogonal_(self.critic.weight)
        nn.init.zeros_(self.actor.bias)
        with torch.no_grad():
            self.actor.bias[STOP_ACTION] = INITIAL_STOP_LOGIT
        nn.init.zeros_(self.critic.bias)

    @torch.no_grad()
    def prepare(self, observations: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The encoder's inputs for observation tensors (any leading dims): its ``prepare``, if it has one.
        No gradient flows through it: prepared inputs are stored, so an encoder's ``prepare`` must not
        hold learnt parameters."""
        prepare = getattr(self.encoder, "prepare", None)
        return observations if prepare is None else prepare(observations)

    def initial_state(self, num_envs: int) -> torch.Tensor:
        """The GRU state of ``num_envs`` fresh episodes, (N, H) zeros on the policy's device."""
        return torch.zeros(num_envs, self.hidden_size, device=self.critic.weight.device)

    def forward(self, inputs: dict[str, torch.Tensor], hidden: torch.Tensor, masks: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Prepared inputs (T, N, ...), state (N, H), masks (T, N) -> logits (T, N, A), values (T, N), state (N, H)."""
        steps, num_envs = masks.shape
        features = self.encoder({key: value.flatten(0, 1) for key, value in inputs.items()})
        outputs, hidden = self.state_encoder(features.view(steps, num_envs, -1), hidden, masks)
        logits = self.actor(outputs)
        if not self.can_stop:
            logits = logits.index_fill(-1, torch.tensor([STOP_ACTION], device=logits.device), NO_STOP_LOGIT)
        return logits, self.critic(outputs).squeeze(-1), hidden

    @torch.no_grad()
    def act(self, inputs: dict[str, torch.Tensor], hidden: torch.Tensor, masks: torch.Tensor,
            generator: torch.Generator | None = None
            ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Sample one action per env: prepared inputs (N, ...), state (N, H), masks (N,) ->
        actions (N,), their log-probabilities (N,), values (N,) and the new state (N, H)."""
        logits, values, hidden = self({key: value.unsqueeze(0) for key, value in inputs.items()}, hidden,
                                      masks.unsqueeze(0))
        log_probs = torch.log_softmax(logits[0], dim=-1)
        actions = torch.multinomial(log_probs.exp(), 1, generator=generator).squeeze(1)
        return actions, log_probs.gather(1, actions.unsqueeze(1)).squeeze(1), values[0], hidden

    @torch.no_grad()
    def value(self, inputs: dict[str, torch.Tensor], hidden: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
        """The value (N,) of prepared inputs (N, ...) after state (N, H), masks (N,)."""
        _, values, _ = self({key: value.unsqueeze(0) for key, value in inputs.items()}, hidden, masks.unsqueeze(0))
        return values[0]
