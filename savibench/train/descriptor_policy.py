"""SAVi's goal descriptor inside a policy: f_D's predictions, the aggregation f_λ in torch, the on-policy location
objective, the ablations, and the two policies that read the descriptor (the scene-memory transformer's query,
or a GRU's input).

Each step, while the target sounds (its spectrogram is not all zero, as SoundSpaces' belief update reads it),
the location predictor f_D^L gives the goal's offset L̂_t (metres, forward and rightward in the agent's frame)
and the category predictor f_D^C its logits Ĉ_t. Both are computed in :meth:`GoalDescriptor.prepare`, without
gradient, once per observation (the trainer stores prepared inputs), so the PPO update reads exactly what the
policy acted on and no RL gradient reaches f_D. :func:`aggregate_goals` is f_λ of
:class:`savibench.goal_estimate.GoalEstimate`, batched and carried in the policy state (``goal_point`` in the
episode-start frame, ``goal_logits``, ``goal_heard``, ``goal_started``; cleared where a mask is 0), so the
update rebuilds every step's descriptor D_t = [C_t | L_t] from the stored predictions.

The category predictor is pretrained offline (``savibench data train --module category``) and frozen; the
location predictor trains on each update's rollout before the PPO step (:meth:`GoalDescriptor.rollout_objectives`:
5 epochs of one minibatch, MSE in metres against the training-only label ``goal_vector[:2]`` on the rollout's
sounding steps, silent ones carrying no cue, Adam at 1e-3), as the paper's on-policy descriptor training.

On the distractor task (the ``category`` observation, the target's one-hot) the one-hot replaces C_t and is an
input of the location predictor (21 constant planes beside the spectrogram).

Ablations (:data:`ABLATIONS`), each changing only what its name says.
"""

from __future__ import annotations

import torch
from torch import nn

from savibench.errors import SavibenchError, unknown
from savibench.goal_estimate import UNHEARD_LOCATION, WEIGHT
from savibench.sim.semantics import CATEGORIES
from savibench.train.descriptor import LocationPredictor
from savibench.train.encoders import audio_levels
from savibench.train.policy import PolicyOutput, RecurrentActorCritic, RolloutObjective, State
from savibench.train.scene_memory import MemorySizes, SceneMemoryPolicy

NUM_CATEGORIES = len(CATEGORIES)
DESCRIPTOR_SIZE = NUM_CATEGORIES + 2  # D_t = [C_t (21) | L_t (2)]
PREDICTED_OFFSET, PREDICTED_LOGITS, SOUNDING = "predicted_goal_offset", "predicted_goal_logits", "sounding"
INJECTED_CATEGORY = "injected_category"
LOCATION_LABEL = "goal_vector"  # privileged [forward, rightward, distance] of the goal; its first two are L's target
# The logit of the category injected by the random-category ablation (against zeros): about the top logit of the
# shipped category predictor on a val sound (median 9.4 over 500 val pairs when chosen), so the injected prior
# weighs about as much as one heard prediction.
RANDOM_CATEGORY_LOGIT = 10.0

ABLATIONS = {
    "c-only": "the query holds C_t only (L_t zeros)",
    "l-only": "the query holds L_t only (C_t zeros)",
    "no-aggregation": "no f_λ: D_t is this step's prediction while the target sounds, the no-sound values "
                      "(C uniform, L (10, 10)) while silent",
    "gru": "Chen et al.'s GRU instead of the transformer, the descriptor concatenated to its input",
    "oracle-descriptor": "privileged: D_t is the true category (one-hot) and the true offset, every step",
    "random-category": "a random category (a fixed function of the episode's first sound) is C's prior at the "
                       "episode's start, averaged in like a heard prediction",
    "off-policy": "the location predictor is Gan et al.'s, trained offline (the shipped one) and frozen",
}


def check_ablation(name: str | None) -> str | None:
    """``name`` if it is an ablation (or None for the full model); a one-line error listing them otherwise."""
    if name is not None and name not in ABLATIONS:
        raise unknown("ablation", name, ABLATIONS)
    return name


# --- f_λ in torch -------------------------------------------------------------------------------------------
def empty_goal_state(num_envs: int, device: torch.device | None = None) -> State:
    """The descriptor state of ``num_envs`` fresh episodes: nothing heard, C uniform."""
    return {"goal_point": torch.zeros(num_envs, 2, device=device),
            "goal_logits": torch.full((num_envs, NUM_CATEGORIES), 1 / NUM_CATEGORIES, device=device),
            "goal_heard": torch.zeros(num_envs, dtype=torch.bool, device=device),
            "goal_started": torch.zeros(num_envs, dtype=torch.bool, device=device)}


def _rotate(offsets: torch.Tensor, headings: torch.Tensor, inverse: bool = False) -> torch.Tensor:
    """R(h)·v (agent frame -> start frame), or R(h)ᵀ·v; R(h) = [[cos, sin], [-sin, cos]] as goal_estimate's."""
    cos, sin = torch.cos(headings), torch.sin(headings)
    sin = -sin if inverse else sin
    return torch.stack([cos * offsets[..., 0] + sin * offsets[..., 1], -sin * offsets[..., 0] + cos * offsets[..., 1]],
                       dim=-1)


def aggregate_goals(state: State, poses: torch.Tensor, sounding: torch.Tensor, offsets: torch.Tensor,
                    logits: torch.Tensor, masks: torch.Tensor, weight: float = WEIGHT,
                    priors: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, State]:
    """f_λ over a time-major sequence: poses (T, N, 4), sounding (T, N), predicted offsets (T, N, 2) and logits
    (T, N, C) (read on sounding steps only), masks (T, N) -> L_t (T, N, 2) in each step's agent frame, C_t
    (T, N, C) and the state after the last step. ``priors`` (T, N, C), if given, replace C's uniform start at
    each episode's first step and count as heard (the random-category ablation)."""
    point, categories = state["goal_point"], state["goal_logits"]
    heard, started = state["goal_heard"], state["goal_started"]
    unheard = torch.tensor(UNHEARD_LOCATION, dtype=point.dtype, device=point.device)
    uniform = torch.full_like(categories, 1 / categories.shape[-1])
    locations, aggregated = [], []
    for t in range(masks.shape[0]):
        fresh = (masks[t] == 0) | ~started
        point = torch.where(fresh[:, None], torch.zeros_like(point), point)
        categories = torch.where(fresh[:, None], uniform if priors is None else priors[t], categories)
        heard = heard & ~fresh
        now = sounding[t]
        keep = torch.where(heard, 1.0 - weight, 0.0)[:, None]  # the first sound is taken as it is...
        keep_category = keep if priors is None else torch.full_like(keep, 1.0 - weight)  # ...unless a prior counts
        measured = poses[t, :, :2] + _rotate(offsets[t], poses[t, :, 2])
        point = torch.where(now[:, None], keep * point + (1.0 - keep) * measured, point)
        categories = torch.where(now[:, None], keep_category * categories + (1.0 - keep_category) * logits[t],
                                 categories)
        heard, started = heard | now, torch.ones_like(started)
        located = _rotate(point - poses[t, :, :2], poses[t, :, 2], inverse=True)
        locations.append(torch.where(heard[:, None], located, unheard))
        aggregated.append(categories)
    return (torch.stack(locations), torch.stack(aggregated),
            {"goal_point": point, "goal_logits": categories, "goal_heard": heard, "goal_started": started})


# --- the descriptor block ---------------------------------------------------------------------------------
def load_descriptor_module(path: str, preset: str, objectives: tuple[str, ...], role: str) -> nn.Module:
    """A frozen module of a supervised checkpoint trained with ``objectives`` at ``preset``; one-line errors for
    another module or preset (a missing file is refused by the loader)."""
    from savibench.train.supervised import load_supervised_checkpoint, load_trained_module

    payload = load_supervised_checkpoint(path)
    if payload["objective"] not in objectives:
        raise SavibenchError(f"{role} checkpoint {str(path)!r} trains module {payload['objective']!r}, not "
                             f"{' or '.join(objectives)}; pass a `savibench data train --module {objectives[0]}` run.")
    if payload["preset"] != preset:
        raise SavibenchError(f"{role} checkpoint {str(path)!r} has preset {payload['preset']!r} widths, this policy "
                             f"{preset!r}; pass one trained with --preset {preset}.")
    module = load_trained_module(path).float()
    module.requires_grad_(False)
    return module


def sounding_steps(spectrogram: torch.Tensor) -> torch.Tensor:
    """(..., 65, 26, 2) -> (...,) whether the step sounds: its spectrogram is not all zero."""
    return spectrogram.flatten(-3).abs().amax(-1) > 0


def _first_sound_category(spectrogram: torch.Tensor) -> torch.Tensor:
    """(..., 65, 26, 2) -> (...,) a category index that is a fixed pseudo-random function of the spectrogram's bits
    (exact integer arithmetic: a replay and the PPO update draw the same one)."""
    bits = spectrogram.float().contiguous().view(torch.int32).flatten(-3).long()
    return (bits * torch.arange(1, bits.shape[-1] + 1, device=bits.device)).sum(-1).remainder(NUM_CATEGORIES)


class GoalDescriptor(nn.Module):
    """f_D (category and location predictors) with f_λ: prepared inputs and state -> D_t (T, N, 23).

    ``category_checkpoint`` is the pretrained category predictor (frozen); ``category_input`` is the distractor
    variant (the observed one-hot replaces C_t and feeds the location predictor); ``location_checkpoint`` an
    offline location predictor, frozen (the off-policy ablation); ``ablation`` one of :data:`ABLATIONS`."""

    def __init__(self, preset: str, category_checkpoint: str | None, category_input: bool = False,
                 ablation: str | None = None, location_checkpoint: str | None = None):
        super().__init__()
        self.ablation = check_ablation(ablation)
        self.category_input = category_input
        self.oracle = ablation == "oracle-descriptor"
        self.weight = 1.0 if ablation == "no-aggregation" else WEIGHT
        # Loaded even where C_t comes from elsewhere (distractor, oracle), so every variant draws the same fresh
        # weights for the rest of the policy from the same seed.
        if category_checkpoint is None:
            raise SavibenchError("SAVi needs a pretrained category predictor; train one with `savibench data train "
                                 "--module category` and pass its best.pt.")
        self.category = load_descriptor_module(category_checkpoint, preset, ("category",), "category predictor")
        self.predicts_category = not (category_input or self.oracle)
        if ablation == "off-policy":
            if location_checkpoint is None:
                raise SavibenchError("the off-policy ablation needs Gan et al.'s offline location predictor; train one "
                                     "with `savibench data train --module location`.")
            kinds = ("location-with-category",) if category_input else ("location",)
            self.location = load_descriptor_module(location_checkpoint, preset, kinds, "location predictor")
        else:
            self.location = LocationPredictor(preset, category_input)

    @property
    def trains_location(self) -> bool:
        """Whether the location predictor trains on-policy (not for the oracle and off-policy ablations)."""
        return not self.oracle and self.ablation != "off-policy"

    def initial_state(self, num_envs: int, device: torch.device) -> State:
        """The f_λ state of fresh episodes (:func:`empty_goal_state`)."""
        return empty_goal_state(num_envs, device)

    @torch.no_grad()
    def prepare(self, observations: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Per-step inputs of the descriptor (any leading dims): the predictions on sounding steps (zeros on silent
        ones, which f_λ does not read), whether the step sounds, the spectrogram's levels (the location objective's
        input) and, per ablation, the privileged facts or the injected category."""
        spectrogram = observations["spectrogram"]
        lead = spectrogram.shape[:-3]
        levels = audio_levels(spectrogram)
        sounding = sounding_steps(spectrogram)
        prepared = {SOUNDING: sounding, "audio_levels": levels}
        if self.oracle:
            return {**prepared, LOCATION_LABEL: observations[LOCATION_LABEL].float(),
                    "category": observations["category"]}
        flat_levels, heard = levels.flatten(0, len(lead) - 1), sounding.flatten().nonzero().squeeze(1)
        category = observations["category"].float().flatten(0, len(lead) - 1) if self.category_input else None
        offsets = flat_levels.new_zeros(flat_levels.shape[0], 2)
        logits = flat_levels.new_zeros(flat_levels.shape[0], NUM_CATEGORIES)
        if len(heard):
            offsets[heard] = self.location.from_levels(flat_levels[heard],
                                                       None if category is None else category[heard])
            if self.predicts_category:
                logits[heard] = self.category.from_levels(flat_levels[heard])
        prepared.update({PREDICTED_OFFSET: offsets.view(*lead, 2), PREDICTED_LOGITS: logits.view(*lead, -1)})
        if category is not None:
            prepared["category"] = category.view(*lead, -1)
        if self.ablation == "random-category":
            prepared[INJECTED_CATEGORY] = _first_sound_category(spectrogram)
        return prepared

    def forward(self, inputs: dict[str, torch.Tensor], state: State, masks: torch.Tensor
                ) -> tuple[torch.Tensor, State]:
        """Prepared inputs (T, N, ...), state, masks (T, N) -> D_t = [C_t | L_t] (T, N, 23), the state after."""
        if self.oracle:
            category = inputs["category"]
            one_hot = nn.functional.one_hot(category.long(), NUM_CATEGORIES).float() if category.dim() == 2 \
                else category.float()
            return torch.cat([one_hot, inputs[LOCATION_LABEL][..., :2]], dim=-1), dict(state)
        priors = None
        if INJECTED_CATEGORY in inputs:
            priors = RANDOM_CATEGORY_LOGIT * nn.functional.one_hot(inputs[INJECTED_CATEGORY].long(),
                                                                   NUM_CATEGORIES).float()
        locations, categories, state = aggregate_goals(state, inputs["pose"], inputs[SOUNDING],
                                                       inputs[PREDICTED_OFFSET], inputs[PREDICTED_LOGITS], masks,
                                                       self.weight, priors)
        if self.ablation == "no-aggregation":  # nothing carried through silence either
            silent = ~inputs[SOUNDING][..., None]
            locations = torch.where(silent, torch.tensor(UNHEARD_LOCATION, device=locations.device), locations)
            categories = torch.where(silent, torch.full_like(categories, 1 / NUM_CATEGORIES), categories)
        if self.category_input:
            categories = inputs["category"].float()
        if self.ablation == "c-only":
            locations = torch.zeros_like(locations)
        if self.ablation == "l-only":
            categories = torch.zeros_like(categories)
        return torch.cat([categories, locations], dim=-1), state

    def location_loss(self, inputs: dict[str, torch.Tensor], labels: dict[str, torch.Tensor]) -> torch.Tensor:
        """MSE (m²) of the location predictor against the true offset on the sounding steps of a batch."""
        sounding = inputs[SOUNDING]
        target = labels[LOCATION_LABEL][sounding][:, :2].float()
        if not len(target):
            return sum(parameter.sum() * 0.0 for parameter in self.location.parameters())
        category = inputs["category"][sounding] if self.category_input else None
        return nn.functional.mse_loss(self.location.from_levels(inputs["audio_levels"][sounding], category), target)

    def rollout_objectives(self) -> list[RolloutObjective]:
        """The on-policy location objective (5 epochs, 1 minibatch, Adam 1e-3), unless the ablation has none."""
        if not self.trains_location:
            return []
        return [RolloutObjective("location_loss", list(self.location.parameters()),
                                 lambda policy, batch: policy.descriptor.location_loss(batch.inputs, batch.labels),
                                 lr=1e-3, epochs=5, num_minibatches=1)]


DESCRIPTOR_INPUTS = ("audio_levels", "category", LOCATION_LABEL, PREDICTED_OFFSET, PREDICTED_LOGITS, SOUNDING,
                     INJECTED_CATEGORY)


class _ReadsDescriptor:
    """What both descriptor policies share: the descriptor's inputs in ``prepare``, its objectives, and PPO's
    parameters without it (f_D gets no RL gradient)."""

    descriptor: GoalDescriptor

    def rollout_objectives(self) -> list[RolloutObjective]:
        return self.descriptor.rollout_objectives()

    def parameter_groups(self, lr: float) -> list[dict]:
        own = {id(parameter) for parameter in self.descriptor.parameters()}
        return [{"params": [p for p in self.parameters() if p.requires_grad and id(p) not in own], "lr": lr}]


class GoalDescriptorPolicy(_ReadsDescriptor, SceneMemoryPolicy):
    """SAVi: the scene-memory transformer whose decoder query is the goal descriptor D_t, zero-padded to d (no
    projection, as SoundSpaces). State: the memory's and f_λ's."""

    kept_when_frozen = ("pose", *DESCRIPTOR_INPUTS)

    def __init__(self, sizes: MemorySizes, memory_size: int, descriptor: GoalDescriptor, can_stop: bool = True):
        super().__init__(sizes, memory_size, can_stop, with_category=descriptor.category_input)
        if sizes.model < DESCRIPTOR_SIZE:
            raise ValueError(f"the model width {sizes.model} is below the descriptor's {DESCRIPTOR_SIZE}")
        self.descriptor = descriptor

    @torch.no_grad()
    def prepare(self, observations: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The memory's prepared inputs and the descriptor's."""
        return {**SceneMemoryPolicy.prepare(self, observations), **self.descriptor.prepare(observations)}

    def query_state(self, num_envs: int, device: torch.device) -> State:
        return self.descriptor.initial_state(num_envs, device)

    def query(self, inputs: dict[str, torch.Tensor], state: State, masks: torch.Tensor
              ) -> tuple[torch.Tensor, State, dict[str, torch.Tensor]]:
        """D_t zero-padded to the model width, f_λ's state after the sequence, and D_t as ``goal_descriptor``."""
        descriptor, goal_state = self.descriptor(inputs, {key: state[key] for key in empty_goal_state(0)}, masks)
        query = nn.functional.pad(descriptor, (0, self.sizes.model - DESCRIPTOR_SIZE))
        return query, goal_state, {"goal_descriptor": descriptor}


class GoalDescriptorRecurrentPolicy(_ReadsDescriptor, RecurrentActorCritic):
    """The GRU ablation: Chen et al.'s encoder and GRU, the descriptor D_t concatenated to the GRU's input."""

    def __init__(self, encoder: nn.Module, hidden_size: int, descriptor: GoalDescriptor, can_stop: bool = True):
        super().__init__(encoder, hidden_size, can_stop=can_stop, extra_inputs=DESCRIPTOR_SIZE)
        self.descriptor = descriptor

    @torch.no_grad()
    def prepare(self, observations: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The encoder's prepared inputs, the descriptor's and the pose (for f_λ)."""
        return {**self.encoder.prepare(observations), **self.descriptor.prepare(observations),
                "pose": observations["pose"].float()}

    def initial_state(self, num_envs: int) -> State:
        device = self.critic.weight.device
        return {**super().initial_state(num_envs), **self.descriptor.initial_state(num_envs, device)}

    def forward(self, inputs: dict[str, torch.Tensor], state: State, masks: torch.Tensor) -> PolicyOutput:
        steps, num_envs = masks.shape
        features = self.encoder({key: value.flatten(0, 1) for key, value in inputs.items()})
        descriptor, goal_state = self.descriptor(inputs, {key: state[key] for key in empty_goal_state(0)}, masks)
        features = torch.cat([features.view(steps, num_envs, -1), descriptor], dim=-1)
        outputs, hidden = self.state_encoder(features, state["hidden"], masks)
        return PolicyOutput(self.mask_stop(self.actor(outputs)), self.critic(outputs).squeeze(-1),
                            {"hidden": hidden, **goal_state}, {"goal_descriptor": descriptor})
