"""AV-WaN (Chen et al., ICLR 2021, "Learning to Set Waypoints for Audio-Visual Navigation"): the policy picks a
waypoint on an egocentric 9x9 action map from its own geometric and acoustic maps; a planner walks there.

*Maps* (:mod:`savibench.mapping`, :mod:`savibench.train.waypoints`): an occupancy map at 0.1 m from depth
(obstacle between 0.5 and 2.0 m high, explored below 2.0 m) and an acoustic map at 1 m holding the intensity
heard at each node stood on (first value written, then 0.5 new + 0.5 old; 0 when silent), read from the
spectrogram (:func:`savibench.mapping.received_intensity`: the env observes no waveform). Both are given to the
policy as crops turned to the agent's heading.

*Actions*: 81 waypoints 1 m apart around the agent, masked where the planner cannot reach them on the map
(which covers AV-WaN's obstacle mask; unexplored counts as free); the centre is STOP. A waypoint runs up to 10
env steps (:class:`~savibench.train.waypoints.WaypointWalker`). The policy is asked only when an option ends,
so it hears the audio only then: :meth:`AvwanAgent.episode_stats` counts each episode's sounding steps and those
the policy decided on, kept in every results record, and :func:`savibench.evaluate.temporal_gap` is the share of
sounding steps it did not hear (``savibench eval`` prints it).

*Network*: a geometric-map CNN (obstacle and explored channels), an acoustic-map CNN on log intensities and the
audio CNN on the spectrogram (:class:`savibench.train.encoders.AudioEncoder`), concatenated (with the target's
one-hot category on the distractor task) -> GRU -> actor over the 81 waypoints (masked logits) and critic.

Sizes per training preset (``--preset``):
    paper   geometric crop 400 x 400 at 0.1 m (40 m; SS's), CNN kernels 8-4-3 strides 5-4-2; acoustic crop 20 x 20
            at 1 m, kernels 5-3-3 strides 2-1-1; conv channels 32-64-32, 512-wide embeddings, GRU 512
    cpu     geometric crop 20 m pooled to 100 x 100 at 0.2 m, strides 4-2-1; the same acoustic crop; conv
            channels 8-16-16, 128-wide embeddings, GRU 128
Training (:meth:`AvwanAgent.train_preset`): PPO on waypoint decisions with AV-WaN's settings (clip 0.1, 4 epochs
x 1 minibatch, entropy 0.02, max grad norm 0.5, linear lr decay, normalised advantages, 150 decisions per
rollout; rewards summed over each waypoint's env steps, budgets in env steps), 5 envs for ``paper`` as SS, 8
for ``cpu``; the preset's learning rate (cpu: 1e-3, the cpu preset's 4x). Evaluation *samples* the waypoints
with a seeded generator per episode, as the other learned agents (AV-WaN's own code evaluates greedily).

    savibench train --agent avwan --task unheard --preset cpu --out runs/avwan
    savibench eval --agent avwan --checkpoint runs/avwan/best.pt --task unheard
    savibench bench train --agent avwan
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from torch import nn

from savibench.errors import SavibenchError
from savibench.mapping import OBSTACLE, UNEXPLORED
from savibench.sim.semantics import CATEGORIES
from savibench.train.agent import LearnedAgent, shipped_weights
from savibench.train.encoders import AudioEncoder, NetworkSizes, _conv_stack, network_sizes
from savibench.train.policy import NO_STOP_LOGIT, PolicyOutput, RecurrentActorCritic, join_states, policy_inputs
from savibench.train.trainer import TrainPreset
from savibench.train.waypoints import (
    ACOUSTIC_MAP,
    FEATURE_KEYS,
    GEOMETRIC_MAP,
    NUM_WAYPOINTS,
    STOP_WAYPOINT,
    WAYPOINT_GRID,
    WAYPOINT_MASK,
    MapSizes,
    WaypointController,
    WaypointWalker,
    map_sizes,
)

MAP_KERNELS = {"geometric": (8, 4, 3), "acoustic": (5, 3, 3)}
GEOMETRIC_STRIDES = {400: (5, 4, 2), 100: (4, 2, 1)}  # by input side: SS's for 400, SS's 200-cell ones for 100
ACOUSTIC_STRIDES = (2, 1, 1)
INTENSITY_FLOOR = 1e-9  # mean-square intensity that maps to level 0; the homes' sounding steps read 1e-8..1e-4
MASKED_LOGIT = NO_STOP_LOGIT  # finite, so that entropies stay finite; its probability is exp(-1e4) = 0
AVWAN_PPO = {"clip": 0.1, "epochs": 4, "num_minibatches": 1, "entropy_coef": 0.02, "max_grad_norm": 0.5,
             "linear_lr_decay": True, "rollout_steps": 150}
AVWAN_ENVS = {"paper": 5, "cpu": 8}


def acoustic_levels(intensity: torch.Tensor) -> torch.Tensor:
    """Acoustic-map intensities (mean square) -> levels about 0..1.2: 0 where nothing was heard."""
    return torch.log1p(intensity.float() / INTENSITY_FLOOR) / 10.0


class WaypointEncoder(nn.Module):
    """Geometric-map, acoustic-map and audio embeddings, concatenated; plus the target's one-hot category on the
    distractor task ("concatenated with their state features", as the paper does for every model)."""

    def __init__(self, sizes: NetworkSizes, maps: MapSizes, with_category: bool = False):
        super().__init__()
        side = maps.geometric_input
        if side not in GEOMETRIC_STRIDES:
            raise SavibenchError(f"no geometric-map CNN for a {side}-cell input; sides: {sorted(GEOMETRIC_STRIDES)}.")
        self.geometric = _conv_stack(2, sizes.visual_channels, MAP_KERNELS["geometric"], GEOMETRIC_STRIDES[side],
                                     (side, side), sizes.embedding)
        self.acoustic = _conv_stack(1, sizes.audio_channels, MAP_KERNELS["acoustic"], ACOUSTIC_STRIDES,
                                    (maps.acoustic_cells, maps.acoustic_cells), sizes.embedding)
        self.audio = AudioEncoder(sizes)
        self.with_category = with_category
        self.output_size = 3 * sizes.embedding + (len(CATEGORIES) if with_category else 0)

    def prepare(self, observations: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The crops, ``spectrogram``, the mask and (if built with it) ``category`` -> the network's inputs; the
        geometric crop stays int8 cell states (a 10 KB step in the cpu preset's rollouts)."""
        prepared = {GEOMETRIC_MAP: observations[GEOMETRIC_MAP], "acoustic_levels": acoustic_levels(
            observations[ACOUSTIC_MAP]), "audio_levels": self.audio.prepare(observations["spectrogram"]),
                    WAYPOINT_MASK: observations[WAYPOINT_MASK].bool()}
        if self.with_category:
            prepared["category"] = observations["category"]
        return prepared

    def forward(self, inputs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Prepared inputs (B, ...) -> (B, output_size)."""
        states = inputs[GEOMETRIC_MAP]
        geometric = torch.stack([states == OBSTACLE, states != UNEXPLORED], dim=1).float()
        parts = [self.geometric(geometric), self.acoustic(inputs["acoustic_levels"].unsqueeze(1)),
                 self.audio(inputs["audio_levels"])]
        if self.with_category:
            parts.append(inputs["category"].float())
        return torch.cat(parts, dim=-1)


class WaypointActorCritic(RecurrentActorCritic):
    """Encoder -> GRU -> actor over the 81 waypoints (masked where not allowed) and critic. Its buffer
    ``map_geometry`` (geometric cells, pool, acoustic cells, waypoint grid) travels with its checkpoints; one of
    other maps is refused on loading."""

    def __init__(self, encoder: WaypointEncoder, hidden_size: int, maps: MapSizes, preset: str):
        super().__init__(encoder, hidden_size, NUM_WAYPOINTS)
        nn.init.zeros_(self.actor.bias)  # STOP is one waypoint of 81: no initial STOP bias is needed
        self.preset = preset
        self.register_buffer("map_geometry", torch.tensor([maps.geometric_cells, maps.geometric_pool,
                                                           maps.acoustic_cells, WAYPOINT_GRID]))

    @property
    def maps(self) -> MapSizes:
        """The map crops this policy reads."""
        return MapSizes(*(int(value) for value in self.map_geometry[:3]))

    def mask_stop(self, logits: torch.Tensor) -> torch.Tensor:
        """``logits`` with the STOP waypoint pinned far below the others if this policy cannot STOP."""
        return logits if self.can_stop else logits.index_fill(-1, torch.tensor([STOP_WAYPOINT],
                                                                               device=logits.device), MASKED_LOGIT)

    def forward(self, inputs: dict[str, torch.Tensor], state, masks: torch.Tensor) -> PolicyOutput:
        """As :class:`RecurrentActorCritic`, with the logits of waypoints the mask forbids at :data:`MASKED_LOGIT`."""
        output = super().forward(inputs, state, masks)
        logits = output.logits.masked_fill(~inputs[WAYPOINT_MASK], MASKED_LOGIT)
        return output._replace(logits=logits)

    def load_state_dict(self, state_dict, strict: bool = True, assign: bool = False):
        """Load weights, refusing in one line those of a policy with other map crops (another preset or version)."""
        theirs = state_dict.get("map_geometry")
        if theirs is not None and not torch.equal(theirs.to(self.map_geometry.dtype), self.map_geometry):
            raise SavibenchError(f"the checkpoint's avwan maps ({_describe(theirs)}) are not those of preset "
                                 f"{self.preset!r} ({_describe(self.map_geometry)}); pass a checkpoint trained with "
                                 "this preset and version.")
        return super().load_state_dict(state_dict, strict=strict, assign=assign)


def _describe(map_geometry: torch.Tensor) -> str:
    cells, pool, acoustic, grid = (int(value) for value in map_geometry)
    return f"geometric crop {cells} cells pooled {pool}x, acoustic {acoustic} cells, {grid}x{grid} waypoints"


class AvwanAgent(LearnedAgent):
    """AV-WaN: waypoints on a 9x9 action map over the agent's own maps, walked by a planner."""

    name = "avwan"
    version = "1.0"
    observation_keys: tuple[str, ...] = ("depth", "pose", "spectrogram")
    optional_observation_keys: tuple[str, ...] = ("category",)
    option_feature_keys = FEATURE_KEYS
    default_checkpoint = shipped_weights("savibench_agents", "avwan-unheard-cpu.pt")
    task_checkpoints = {"distractor": shipped_weights("savibench_agents", "avwan-distractor-cpu.pt")}

    @classmethod
    def build_policy(cls, preset: str, observation_keys: tuple[str, ...] | None = None) -> WaypointActorCritic:
        """A fresh AV-WaN policy with ``preset``'s widths and map crops (reading ``category`` if among the keys)."""
        sizes, maps = network_sizes(preset), map_sizes(preset)
        encoder = WaypointEncoder(sizes, maps, "category" in (observation_keys or ()))
        return WaypointActorCritic(encoder, sizes.hidden, maps, preset)

    @classmethod
    def option_controller(cls, num_envs: int, preset: str) -> WaypointController:
        """The waypoint walkers of ``num_envs`` training envs, with ``preset``'s map crops."""
        return WaypointController(num_envs, map_sizes(preset))

    @classmethod
    def train_preset(cls, preset: str, defaults: TrainPreset) -> TrainPreset:
        """The training preset with AV-WaN's PPO settings and env count (module docstring); its budget and lr."""
        ppo = dataclasses.replace(defaults.ppo, **AVWAN_PPO)
        return dataclasses.replace(defaults, num_envs=AVWAN_ENVS.get(preset, defaults.num_envs), ppo=ppo)

    def __init__(self, checkpoint: str | None = None, policy: WaypointActorCritic | None = None,
                 training_steps: int | None = None):
        super().__init__(checkpoint, policy, training_steps)
        self.walkers: dict[int, WaypointWalker] = {}

    def begin_episode(self, env_index: int, seed: int) -> None:
        """A new episode in slot ``env_index``: blank maps, no waypoint, a fresh GRU state and sampler."""
        super().begin_episode(env_index, seed)
        self.walkers[env_index] = WaypointWalker(self.policy.maps)

    def episode_stats(self, env_index: int) -> dict[str, int]:
        """The episode in slot ``env_index`` so far: its sounding env steps and how many of them began a waypoint
        (the policy's only look at the audio); :func:`savibench.evaluate.temporal_gap` sums them."""
        walker = self.walkers[env_index]
        return {"sounding_steps": walker.sounding_steps, "sounding_decisions": walker.sounding_decisions}

    @torch.inference_mode()
    def act(self, env_indices: list[int], observations: dict[str, np.ndarray], privileged: list[dict]) -> np.ndarray:
        """One env action per listed slot: the running waypoint's next step, or a new waypoint's first one."""
        poses = np.asarray(observations["pose"], dtype=np.float64)
        walkers = [self.walkers[slot] for slot in env_indices]
        actions = np.zeros(len(env_indices), dtype=np.int64)
        deciding = []
        for k, walker in enumerate(walkers):
            walker.observe(observations["depth"][k], poses[k], observations["spectrogram"][k])
            action = walker.next_action(poses[k])
            if action is None:
                deciding.append(k)
            else:
                actions[k] = action
        if deciding:
            chosen = self._decide([env_indices[k] for k in deciding],
                                  {key: observations[key][deciding] for key in self.observation_keys})
            for k, waypoint in zip(deciding, chosen, strict=True):
                walkers[k].begin(waypoint, poses[k])
                actions[k] = walkers[k].next_action(poses[k])  # STOP or a first step: a new option always acts
        return actions

    def _decide(self, slots: list[int], observations: dict[str, np.ndarray]) -> list[int]:
        """Sample a waypoint for each slot from one batched policy step on its maps and observations."""
        crops = [self.walkers[slot].features(observations["pose"][k]) for k, slot in enumerate(slots)]
        observations = {**observations, **{key: np.stack([c[key] for c in crops]) for key in FEATURE_KEYS}}
        keys = (*self.observation_keys, *FEATURE_KEYS)
        device = self.policy.device
        inputs = self.policy.prepare({key: value.to(device) for key, value in
                                      policy_inputs(observations, {}, keys, ()).items()})
        output = self.policy.step(inputs, join_states([self._state[slot] for slot in slots]),
                                  torch.ones(len(slots), device=device))
        probabilities = torch.softmax(output.logits, dim=-1).cpu()
        chosen = []
        for k, slot in enumerate(slots):
            chosen.append(int(torch.multinomial(probabilities[k], 1, generator=self._generators[slot]).item()))
            self._state[slot] = {key: value[k : k + 1] for key, value in output.state.items()}
        return chosen
