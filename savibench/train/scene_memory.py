"""The scene-memory transformer SAVi and SMT+Audio share (the SAVi paper and SoundSpaces' ``ss_baselines/savi``).

Each step is encoded as a memory element ``e_t = [f_I(RGB) | f_I(depth) | previous-action embedding |
f_B(audio)]`` kept with its raw pose (forward, rightward, heading, step, from the ``pose`` observation). The
memory holds the last ``memory_size`` elements of the current episode (s_M = 150 in stage 2, 1 in stage 1),
with a mask hiding empty slots and earlier episodes (:mod:`savibench.train.memory`). Every step, every
element's pose is re-expressed relative to the current one as (x, y, cos Δh, sin Δh, exp(−Δt)) (the offset
in the current agent frame, the frame convention of :mod:`savibench.goal_estimate`), embedded by a linear
layer (5 -> 16) and fused with the element by Linear -> ReLU -> Linear to the model width d. One transformer
encoder layer runs over the memory and one decoder layer reads it with the *query*: the current step's fused
element for SMT+Audio, the goal descriptor for SAVi (given by the subclass). Actor and critic are linear heads
on the decoder's output. Dropout 0, ReLU, as the official configuration.

Widths per training preset (:data:`MEMORY_SIZES`): ``paper`` has the official ones (custom ResNet-18 16/32/64/
128 per image -> 64 each, audio CNN 32-64-64 -> 128, d 256, 8 heads, feed-forward 256); ``cpu`` keeps every
layer and narrows the widths (ResNet 4/8/16/16 -> 32 each, audio 8-16-16 -> 64, d 64, 8 heads, feed-forward
64) so that a step costs a few times chen's on two cores. Results trained with it must say so.

Parts (for ``--freeze`` / ``--reinit``): ``encoder.rgb``, ``encoder.depth``, ``encoder.action``,
``encoder.audio`` (stage 2 freezes these), ``pose_encoder``, ``fusion``, ``transformer`` (stage 2
re-initialises these), ``actor``, ``critic`` (kept from stage 1).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import torch
from torch import nn

from savibench.errors import unknown
from savibench.sim.semantics import CATEGORIES
from savibench.train.descriptor import SpectrogramResNet
from savibench.train.encoders import AudioEncoder, NetworkSizes, VisualEncoder, audio_levels
from savibench.train.memory import empty_memory, joined_memory, memory_windows
from savibench.train.policy import (
    NUM_ACTIONS,
    PREVIOUS_ACTION,
    ActorCritic,
    PolicyOutput,
    State,
    actor_critic_heads,
)

# torch's transformer encoder takes its nested-tensor fast path when acting with a padding mask and warns, once
# per process, that nested tensors are a prototype: noise on every eval. Only the message is silenced; the path
# (and so every action) stays as it was.
warnings.filterwarnings("ignore", message="The PyTorch API of nested tensors is in prototype stage",
                        category=UserWarning, module=r"torch\.nn\.modules\.transformer")

POSE_SIZE = 4  # forward, rightward, heading, step
RELATIVE_POSE_SIZE = 5  # x, y, cos, sin, exp(-t)
STAGE_MEMORY = {1: 1, 2: 150}  # s_M per training stage
LENGTH_GROUPS = 8  # groups of windows of similar length the memory is read in (SceneMemoryPolicy.read_memory)
MIN_GROUP_ROWS = 32  # fewer windows than this per group are not worth splitting further


@dataclass(frozen=True)
class MemorySizes:
    """Widths of a training preset's scene-memory networks."""

    visual_widths: tuple[int, int, int, int]  # custom ResNet-18 stage widths, per image
    visual_embedding: int  # each image's embedding (RGB and depth, concatenated)
    audio_channels: tuple[int, int, int]  # the audio CNN's three convolutions
    audio_embedding: int
    model: int  # d: the transformer's width
    heads: int
    feedforward: int
    action_embedding: int = 16
    pose_embedding: int = 16

    @property
    def element(self) -> int:
        """Width of a memory element without its pose."""
        return 2 * self.visual_embedding + self.action_embedding + self.audio_embedding


MEMORY_SIZES = {
    "paper": MemorySizes((16, 32, 64, 128), 64, (32, 64, 64), 128, model=256, heads=8, feedforward=256),
    "cpu": MemorySizes((4, 8, 16, 16), 32, (8, 16, 16), 64, model=64, heads=8, feedforward=64),
}


def memory_sizes(preset: str) -> MemorySizes:
    """The scene-memory widths of training preset ``preset``."""
    if preset not in MEMORY_SIZES:
        raise unknown("training preset", preset, MEMORY_SIZES)
    return MEMORY_SIZES[preset]


class StepEncoder(nn.Module):
    """One step's element without its pose: [f_I(RGB) | f_I(depth) | action embedding | f_B(audio)], plus the
    target's one-hot category (the distractor task's ``category`` observation) when built ``with_category``."""

    def __init__(self, sizes: MemorySizes, with_category: bool = False):
        super().__init__()
        view = (64, 64)
        self.rgb = nn.Sequential(SpectrogramResNet(3, sizes.visual_embedding, sizes.visual_widths, view), nn.ReLU())
        self.depth = nn.Sequential(SpectrogramResNet(1, sizes.visual_embedding, sizes.visual_widths, view), nn.ReLU())
        self.action = nn.Embedding(NUM_ACTIONS + 1, sizes.action_embedding)  # + "no previous action"
        audio = NetworkSizes(visual_channels=(1, 1, 1), audio_channels=sizes.audio_channels,
                             embedding=sizes.audio_embedding, hidden=1)
        self.audio = AudioEncoder(audio)
        self.with_category = with_category
        self.output_size = sizes.element + (len(CATEGORIES) if with_category else 0)

    def prepare(self, observations: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Observation tensors -> the RGB in [0, 1], depth, audio levels, pose, previous action (and category)."""
        view = VisualEncoder.prepare(observations["rgb"], observations["depth"])
        prepared = {"rgb": view[..., :3], "depth": view[..., 3:],
                    "audio_levels": audio_levels(observations["spectrogram"]), "pose": observations["pose"].float(),
                    PREVIOUS_ACTION: observations[PREVIOUS_ACTION]}
        if self.with_category:
            prepared["category"] = observations["category"].float()
        return prepared

    def forward(self, inputs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Prepared inputs (B, ...) -> elements (B, output_size)."""
        parts = [self.rgb(inputs["rgb"]), self.depth(inputs["depth"]), self.action(inputs[PREVIOUS_ACTION].long()),
                 self.audio(inputs["audio_levels"])]
        if self.with_category:
            parts.append(inputs["category"].float())
        return torch.cat(parts, dim=-1)


def relative_poses(memory_poses: torch.Tensor, current: torch.Tensor) -> torch.Tensor:
    """Poses (..., M, 4) of memory elements relative to the current pose (..., 4) -> (..., M, 5): the element's
    offset (x forward, y rightward) in the current agent frame, cos and sin of its heading relative to the
    current one, and exp(-steps since it was stored)."""
    delta = memory_poses[..., :2] - current[..., None, :2]
    heading = current[..., None, 2]
    cos, sin = torch.cos(heading), torch.sin(heading)
    x = cos * delta[..., 0] - sin * delta[..., 1]  # R(h)^T (G - p), R(h) = [[cos, sin], [-sin, cos]]
    y = sin * delta[..., 0] + cos * delta[..., 1]
    turn = memory_poses[..., 2] - heading
    age = (current[..., None, 3] - memory_poses[..., 3]).clamp_min(0)
    return torch.stack([x, y, torch.cos(turn), torch.sin(turn), torch.exp(-age)], dim=-1)


class SceneMemoryPolicy(ActorCritic):
    """The scene-memory transformer (module docstring); the decoder query is the current fused element.
    State: ``memory`` (N, M, element + 4) with the raw poses last, ``valid`` (N, M), and whatever a subclass's
    :meth:`query` carries (:meth:`query_state`).

    When every encoder part is frozen (stage 2), :meth:`prepare` runs the encoder once per observation and the
    stored input is the element itself (``element``): the PPO update then never re-encodes the images of the
    rollout, and the rollout holds 148 floats a step instead of the 64x64 RGB-D view. The result is the same as
    encoding in the forward pass, since frozen parts have no gradient."""

    reads_previous_action = True
    kept_when_frozen: tuple[str, ...] = ("pose",)  # prepared inputs kept beside ``element`` (subclasses add theirs)

    def __init__(self, sizes: MemorySizes, memory_size: int, can_stop: bool = True, with_category: bool = False):
        super().__init__()
        self.sizes, self.memory_size, self.can_stop = sizes, memory_size, can_stop
        self.encoder = StepEncoder(sizes, with_category)
        self.pose_encoder = nn.Linear(RELATIVE_POSE_SIZE, sizes.pose_embedding)
        self.fusion = nn.Sequential(nn.Linear(self.encoder.output_size + sizes.pose_embedding, sizes.model),
                                    nn.ReLU(), nn.Linear(sizes.model, sizes.model))
        self.transformer = nn.Transformer(sizes.model, sizes.heads, num_encoder_layers=1, num_decoder_layers=1,
                                          dim_feedforward=sizes.feedforward, dropout=0.0, batch_first=True)
        self.actor, self.critic = actor_critic_heads(sizes.model, NUM_ACTIONS)

    @property
    def encoder_frozen(self) -> bool:
        """Whether no encoder parameter trains (stage 2), so elements can be computed once, in :meth:`prepare`."""
        return not any(parameter.requires_grad for parameter in self.encoder.parameters())

    @torch.no_grad()
    def prepare(self, observations: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The encoder's prepared inputs; with the encoder frozen, the ``element`` instead of the images."""
        prepared = self.encoder.prepare(observations)
        if not self.encoder_frozen:
            return prepared
        lead = prepared["pose"].shape[:-1]
        flat = {key: value.flatten(0, len(lead) - 1) for key, value in prepared.items()}
        element = self.encoder(flat).view(*lead, -1)
        return {"element": element, **{key: prepared[key] for key in self.kept_when_frozen if key in prepared}}

    def initial_state(self, num_envs: int) -> State:
        device = self.critic.weight.device
        return {**empty_memory(num_envs, self.memory_size, self.encoder.output_size + POSE_SIZE, device),
                **self.query_state(num_envs, device)}

    def query_state(self, num_envs: int, device: torch.device) -> State:
        """The state the query carries besides the memory (none for SMT+Audio)."""
        return {}

    def elements(self, inputs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Prepared inputs (T, N, ...) -> memory elements (T, N, element + 4), raw pose last."""
        if "element" in inputs:
            return torch.cat([inputs["element"], inputs["pose"]], dim=-1)
        steps, num_envs = inputs["pose"].shape[:2]
        flat = {key: value.flatten(0, 1) for key, value in inputs.items()}
        return torch.cat([self.encoder(flat), flat["pose"]], dim=-1).view(steps, num_envs, -1)

    def _project(self, elements: torch.Tensor) -> torch.Tensor:
        """Elements (..., element + 4) -> (..., d + 4): the fusion's first layer applied to the element part
        (with its bias), the raw pose kept. Linear, so done once per element rather than once per window slot."""
        first, width = self.fusion[0], self.encoder.output_size
        return torch.cat([nn.functional.linear(elements[..., :width], first.weight[:, :width], first.bias),
                          elements[..., width:]], dim=-1)

    def fuse(self, windows: torch.Tensor, poses: torch.Tensor) -> torch.Tensor:
        """Projected memory windows (..., M, d + 4) seen from poses (..., 4) -> fused elements (..., M, d):
        Linear(element | Linear(relative pose)) -> ReLU -> Linear, the pose's two linear maps composed."""
        pose_weight = self.fusion[0].weight[:, self.encoder.output_size:]  # (d, pose embedding)
        relative = nn.functional.linear(relative_poses(windows[..., -POSE_SIZE:], poses),
                                        pose_weight @ self.pose_encoder.weight, pose_weight @ self.pose_encoder.bias)
        return self.fusion[2](torch.relu(windows[..., :-POSE_SIZE] + relative))

    def query(self, inputs: dict[str, torch.Tensor], state: State, masks: torch.Tensor
              ) -> tuple[torch.Tensor | None, State, dict[str, torch.Tensor]]:
        """The decoder query (T, N, d), the query's state after the sequence and auxiliary outputs. None (as
        here, SMT+Audio) queries with the current step's own fused element."""
        return None, {}, {}

    def forward(self, inputs: dict[str, torch.Tensor], state: State, masks: torch.Tensor) -> PolicyOutput:
        steps, num_envs = masks.shape
        elements = self.elements(inputs)
        memory = {"memory": state["memory"], "valid": state["valid"]}
        _, valid, next_memory = memory_windows(memory, elements, masks)
        joined = joined_memory(self._project(memory["memory"]), self._project(elements))
        query, query_state, aux = self.query(inputs, state, masks)
        decoded = self.read_memory(joined, valid.sum(-1), inputs["pose"], query)
        return PolicyOutput(self.mask_stop(self.actor(decoded)), self.critic(decoded).squeeze(-1),
                            {**next_memory, **query_state}, aux)

    def read_memory(self, joined: torch.Tensor, lengths: torch.Tensor, poses: torch.Tensor,
                    query: torch.Tensor | None) -> torch.Tensor:
        """The projected memory before a sequence followed by the sequence's own projected elements, ``joined``
        (N, M + T, d + 4); the number of valid slots of each step's window, ``lengths`` (T, N); poses (T, N, 4)
        and the query (T, N, d) or None -> the decoder's output (T, N, d). Step t's window is
        ``joined[n, t + 1 : t + 1 + M]`` (:func:`~savibench.train.memory.joined_memory`).

        The valid slots of a window are always its last ones (the current episode's latest steps), so the
        padding is cut away: windows are sorted by length into :data:`LENGTH_GROUPS` groups, each gathered from
        ``joined``, fused, encoded and decoded over its own longest window only. Padded keys are masked anyway,
        so the result is the same as over all M slots; early in training, when episodes are short, it costs a
        fraction. Gathering from ``joined`` rather than from the (T, N, M) windows keeps the backward pass's
        scatter at the size of ``joined``."""
        steps, num_envs = lengths.shape
        span = joined.shape[1]
        size = span - steps
        flat, lengths = joined.flatten(0, 1), lengths.flatten()
        order = torch.argsort(lengths)
        decoded = joined.new_empty(steps * num_envs, self.sizes.model)
        for rows in order.tensor_split(min(LENGTH_GROUPS, max(1, len(order) // MIN_GROUP_ROWS))):
            if not len(rows):
                continue
            kept = int(lengths[rows].max())
            t, n = rows // num_envs, rows % num_envs
            end = n * span + t + 1 + size  # one past the window's last slot, in ``flat``
            slots = end[:, None] - kept + torch.arange(kept, device=rows.device)
            fused = self.fuse(flat[slots], poses[t, n])  # (rows, kept, d)
            padding = torch.arange(kept, device=rows.device) < (kept - lengths[rows])[:, None]
            encoded = self.transformer.encoder(fused, src_key_padding_mask=padding)
            group_query = fused[:, -1:] if query is None else query[t, n].unsqueeze(1)
            decoded[rows] = self.transformer.decoder(group_query, encoded, memory_key_padding_mask=padding)[:, 0]
        return decoded.view(steps, num_envs, -1)
