"""The goal descriptor networks f_D of SAVi (and Gan et al.'s location predictor): a spectrogram in, the
goal's offset or category out.

* :class:`LocationPredictor` f_D^L: spectrogram -> (forward, rightward) goal offset in metres in the
  agent's frame (the env's privileged ``goal_vector[:2]``); trained with MSE in metres. For the
  distractor task it can also read the target's one-hot category as 21 constant planes stacked on the
  2 spectrogram channels, as SoundSpaces' SAVi does (computed without building the planes: see
  :meth:`SpectrogramResNet._stem`).
* :class:`CategoryPredictor` f_D^C: spectrogram -> 21 logits over
  :data:`~savibench.sim.semantics.CATEGORIES`; trained with cross-entropy.

Both are the official code's custom ResNet-18 shape (SS ``smt_resnet.py``), trained from scratch: a
7x7 stride-1 stem, no max-pool, four stages of two BasicBlocks with strides 1/2/2/2, GroupNorm, and no
global pooling (the final feature map is flattened into one fully connected layer, which keeps where in
time and frequency a cue lies). ``paper`` has the official widths 16/32/64/128; ``cpu`` halves them
(8/16/32/64, about a quarter of the compute) so that training on two cores takes minutes. SS classifies
with an ImageNet-initialised torchvision ResNet-18; here the category predictor shares the custom shape.

The input is the observed spectrogram mapped to log levels by
:func:`savibench.train.encoders.audio_levels`, as the RL agents' audio encoder reads it: the observation
is log1p of small magnitudes and nearly linear at a home's levels, so the interaural level differences a
location must be read from are tiny differences of tiny numbers; in log levels they are additive offsets
of order one at every distance.
"""

from __future__ import annotations

import torch
from torch import nn

from savibench.errors import unknown
from savibench.sim.semantics import CATEGORIES
from savibench.train.encoders import SPECTROGRAM_SHAPE, audio_levels

DESCRIPTOR_WIDTHS = {"paper": (16, 32, 64, 128), "cpu": (8, 16, 32, 64)}
STAGE_STRIDES = (1, 2, 2, 2)
BLOCKS_PER_STAGE = 2
MAX_GROUPS = 16  # GroupNorm groups (SS uses 16; narrower layers get one group per channel)
# Rows a ResNet pass takes at once. Larger batches are split: with 128 images of 64x64 a layer's activations stay
# in this CPU's caches, and the forward plus backward of 1,024 RGB views costs 1.9 ms a view against 5.3 ms in one
# pass (2.0 against 5.1 for depth, 1.5 against 3.1 for a spectrogram; 2 threads, AMD EPYC). Each row's result does
# not depend on the others, so only the speed changes.
ROWS_PER_PASS = 128


def descriptor_widths(preset: str) -> tuple[int, ...]:
    """The four stage widths of training preset ``preset`` (``cpu`` or ``paper``)."""
    if preset not in DESCRIPTOR_WIDTHS:
        raise unknown("training preset", preset, DESCRIPTOR_WIDTHS)
    return DESCRIPTOR_WIDTHS[preset]


def _norm(channels: int) -> nn.GroupNorm:
    return nn.GroupNorm(min(MAX_GROUPS, channels), channels)


class BasicBlock(nn.Module):
    """Two 3x3 convolutions with GroupNorm and a residual connection (projected when the shape changes)."""

    def __init__(self, in_channels: int, channels: int, stride: int):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(in_channels, channels, 3, stride, 1, bias=False), _norm(channels), nn.ReLU(),
            nn.Conv2d(channels, channels, 3, 1, 1, bias=False), _norm(channels))
        self.shortcut = nn.Identity()
        if stride != 1 or in_channels != channels:
            self.shortcut = nn.Sequential(nn.Conv2d(in_channels, channels, 1, stride, bias=False), _norm(channels))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C_in, H, W) -> (B, C, H / stride, W / stride)."""
        return torch.relu(self.body(x) + self.shortcut(x))


class SpectrogramResNet(nn.Module):
    """The custom ResNet-18 on a (B, H, W, C) channels-last input -> (B, outputs), without global pooling."""

    def __init__(self, in_channels: int, outputs: int, widths: tuple[int, ...],
                 input_size: tuple[int, int] = SPECTROGRAM_SHAPE[:2]):
        super().__init__()
        layers: list[nn.Module] = [nn.Conv2d(in_channels, widths[0], 7, 1, 3, bias=False), _norm(widths[0]),
                                   nn.ReLU()]
        width_in = widths[0]
        for width, stride in zip(widths, STAGE_STRIDES, strict=True):
            for block in range(BLOCKS_PER_STAGE):
                layers.append(BasicBlock(width_in, width, stride if block == 0 else 1))
                width_in = width
        self.features = nn.Sequential(*layers, nn.Flatten())
        with torch.no_grad():
            flat = self.features(torch.zeros(1, in_channels, *input_size)).shape[1]
        self.head = nn.Linear(flat, outputs)
        for module in self.modules():
            if isinstance(module, nn.Conv2d):
                nn.init.kaiming_normal_(module.weight, mode="fan_out", nonlinearity="relu")

    def forward(self, x: torch.Tensor, planes: torch.Tensor | None = None) -> torch.Tensor:
        """Channels-last input (B, H, W, C) -> (B, outputs). ``planes`` (B, K) are K more input channels, each
        constant over the image (the distractor task's one-hot category): the result is the network's on the
        C + K channels, computed without building them (:meth:`_stem`)."""
        if len(x) > ROWS_PER_PASS:
            rows = x.split(ROWS_PER_PASS)
            plane_rows = planes.split(ROWS_PER_PASS) if planes is not None else (None,) * len(rows)
            return torch.cat([self(part, part_planes) for part, part_planes in zip(rows, plane_rows, strict=True)])
        # A fresh NCHW copy with standard strides: the permuted (channels-last strided) view, and even a
        # `.contiguous()` one of a 1-channel image (whose strides torch leaves odd, as size-1 dims do not count),
        # made torch 2.13's CPU convolution backward corrupt memory (a segfault or "double free").
        image = x.permute(0, 3, 1, 2).clone(memory_format=torch.contiguous_format)
        if planes is None:
            return self.head(self.features(image))
        return self.head(self.features[1:](self._stem(image, planes)))

    def _stem(self, image: torch.Tensor, planes: torch.Tensor) -> torch.Tensor:
        """The stem convolution of ``image`` (B, C, H, W) stacked with constant planes of values ``planes``
        (B, K). A convolution is linear in its input, so plane k adds ``planes[:, k]`` times the (zero-padded)
        convolution of an all-ones image with its kernel: K maps computed once per batch instead of K channels
        convolved per row. With the 21 category planes on a 2-channel spectrogram this is 12x fewer stem
        multiply-adds per row; the result equals the stacked input's up to float rounding."""
        stem = self.features[0]
        channels, count = image.shape[1], planes.shape[1]
        out = nn.functional.conv2d(image, stem.weight[:, :channels], stem.bias, stem.stride, stem.padding)
        kernels = stem.weight[:, channels:].transpose(0, 1).reshape(count * stem.out_channels, 1,
                                                                   *stem.kernel_size)
        ones = image.new_ones(1, 1, *image.shape[2:])
        maps = nn.functional.conv2d(ones, kernels, None, stem.stride, stem.padding).view(count, *out.shape[1:])
        return out + torch.einsum("bk,kchw->bchw", planes.to(out.dtype), maps)


class LocationPredictor(nn.Module):
    """f_D^L: spectrogram (B, 65, 26, 2) [+ one-hot target category (B, 21)] -> goal offset (B, 2) in metres,
    (forward, rightward) in the agent's frame."""

    def __init__(self, preset: str = "cpu", category_input: bool = False):
        super().__init__()
        self.category_input = category_input
        channels = SPECTROGRAM_SHAPE[2] + (len(CATEGORIES) if category_input else 0)
        self.net = SpectrogramResNet(channels, 2, descriptor_widths(preset))

    def forward(self, spectrogram: torch.Tensor, category: torch.Tensor | None = None) -> torch.Tensor:
        """The observed spectrogram (and, with ``category_input``, the one-hot target category) -> (B, 2)."""
        return self.from_levels(audio_levels(spectrogram), category)

    def from_levels(self, levels: torch.Tensor, category: torch.Tensor | None = None) -> torch.Tensor:
        """As :meth:`forward`, from the spectrogram's :func:`~savibench.train.encoders.audio_levels`."""
        return self.net(levels, category.float() if self.category_input else None)


class CategoryPredictor(nn.Module):
    """f_D^C: spectrogram (B, 65, 26, 2) -> logits (B, 21) over the goal categories."""

    def __init__(self, preset: str = "cpu"):
        super().__init__()
        self.net = SpectrogramResNet(SPECTROGRAM_SHAPE[2], len(CATEGORIES), descriptor_widths(preset))

    def forward(self, spectrogram: torch.Tensor) -> torch.Tensor:
        """The observed spectrogram -> category logits (B, 21)."""
        return self.from_levels(audio_levels(spectrogram))

    def from_levels(self, levels: torch.Tensor) -> torch.Tensor:
        """As :meth:`forward`, from the spectrogram's :func:`~savibench.train.encoders.audio_levels`."""
        return self.net(levels)
