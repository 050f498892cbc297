"""Observation encoders: an RGB-D CNN and a three-convolution audio CNN, in ``paper`` and ``cpu`` sizes.

Both have the shape of the AV-Nav baselines' encoders: three convolutions with ReLU, flattened, one
fully connected layer with ReLU. The vision CNN uses kernels 8, 4, 3 with strides 4, 2, 1 on the
64x64 RGB-D view; the audio CNN uses kernels 5, 3, 3 with strides 2, 2, 1, which fit the small
65x26 binaural spectrogram. ``paper`` has the official widths (32-64-32 channels, 512-wide
embeddings, a 512-unit GRU). ``cpu`` keeps every layer, kernel and stride and narrows the widths so
that training runs at interactive speed on two cores; results trained with it must say so.

Observations are habitat's channels-last arrays as torch tensors: ``rgb`` (B, H, W, 3) uint8, ``depth``
(B, H, W, 1) float32 in [0, 1], ``spectrogram`` (B, 65, 26, 2) float32. Each encoder's ``prepare``
turns them into what its network reads (the float RGB-D view, the audio levels), once per observation:
the trainer stores prepared inputs, so the PPO epochs that read each step again do not redo it. The
float view takes 64 KB a step against 28 KB for the uint8 RGB and the depth: 164 MB of rollout storage
for the cpu preset's 32 envs x 65 steps.

The audio CNN first maps the observed spectrogram to log levels (:func:`audio_levels`), a savibench
choice the official encoder does not make. The observation is log1p of block-mean magnitudes, and
at the levels a home produces it is almost linear: over the unheard train episodes its median bin
is 0.002 and a frame's mean spans 0.0005-0.14, so an untrained CNN sees inputs near zero whose
direction cues (level differences between the ears) are tiny differences of tiny numbers. In log
levels the same cues are additive offsets of order one, at every distance.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from savibench.errors import unknown

VISUAL_KERNELS, VISUAL_STRIDES = (8, 4, 3), (4, 2, 1)
AUDIO_KERNELS, AUDIO_STRIDES = (5, 3, 3), (2, 2, 1)
VIEW_SHAPE = (64, 64)
AUDIO_LEVEL_FLOOR = 1e-3  # magnitude added before the log: about 60 dB below a source at 1 m
SPECTROGRAM_SHAPE = (65, 26, 2)


@dataclass(frozen=True)
class NetworkSizes:
    """Widths of a training preset's networks."""

    visual_channels: tuple[int, int, int]  # output channels of the three RGB-D convolutions
    audio_channels: tuple[int, int, int]  # output channels of the three audio convolutions
    embedding: int  # width of each encoder's output
    hidden: int  # GRU units of the state encoder


# cpu widths are sized for two cores: chen's learner (rollout forward plus PPO update) then costs
# 13.7 MFLOP per env step and keeps up with about 1,100 env steps/s; 16-32-16 widths cost twice that.
NETWORK_SIZES = {
    "paper": NetworkSizes(visual_channels=(32, 64, 32), audio_channels=(32, 64, 32), embedding=512, hidden=512),
    "cpu": NetworkSizes(visual_channels=(8, 16, 16), audio_channels=(8, 16, 16), embedding=128, hidden=128),
}


def network_sizes(preset: str) -> NetworkSizes:
    """The network widths of training preset ``preset`` (``cpu`` or ``paper``)."""
    if preset not in NETWORK_SIZES:
        raise unknown("training preset", preset, NETWORK_SIZES)
    return NETWORK_SIZES[preset]


def _conv_stack(in_channels: int, channels: tuple[int, ...], kernels: tuple[int, ...], strides: tuple[int, ...],
                input_size: tuple[int, int], embedding: int) -> nn.Sequential:
    """Convolutions with ReLU, flattened, then a fully connected layer with ReLU."""
    layers: list[nn.Module] = []
    for width_in, width_out, kernel, stride in zip((in_channels, *channels[:-1]), channels, kernels, strides,
                                                   strict=True):
        layers += [nn.Conv2d(width_in, width_out, kernel, stride), nn.ReLU()]
    convolutions = nn.Sequential(*layers, nn.Flatten())
    with torch.no_grad():
        flat = convolutions(torch.zeros(1, in_channels, *input_size)).shape[1]
    for layer in convolutions:
        if isinstance(layer, nn.Conv2d):
            nn.init.kaiming_normal_(layer.weight, nonlinearity="relu")
            nn.init.zeros_(layer.bias)
    return nn.Sequential(convolutions, nn.Linear(flat, embedding), nn.ReLU())


class VisualEncoder(nn.Module):
    """RGB-D view (64x64) -> embedding, through three convolutions and a fully connected layer."""

    def __init__(self, sizes: NetworkSizes):
        super().__init__()
        self.output_size = sizes.embedding
        self.net = _conv_stack(4, sizes.visual_channels, VISUAL_KERNELS, VISUAL_STRIDES, VIEW_SHAPE, sizes.embedding)

    @staticmethod
    def prepare(rgb: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        """``rgb`` (..., H, W, 3) uint8 and ``depth`` (..., H, W, 1) -> the RGB-D view (..., H, W, 4) in [0, 1]."""
        return torch.cat([rgb.float() / 255.0, depth.float()], dim=-1)

    def forward(self, view: torch.Tensor) -> torch.Tensor:
        """The prepared RGB-D view (B, H, W, 4) -> (B, embedding)."""
        return self.net(view.permute(0, 3, 1, 2))


def audio_levels(spectrogram: torch.Tensor) -> torch.Tensor:
    """Observed log1p spectrogram -> log magnitude above :data:`AUDIO_LEVEL_FLOOR`, shifted and scaled to
    about [-1.5, 2.5] (silence is the floor, -1.45)."""
    magnitude = torch.expm1(spectrogram.float()).clamp_min(0.0)
    return (torch.log(magnitude + AUDIO_LEVEL_FLOOR) + 4.0) / 2.0


class AudioEncoder(nn.Module):
    """Binaural spectrogram (65x26x2), as log levels -> embedding, through three convolutions and a fully
    connected layer."""

    def __init__(self, sizes: NetworkSizes):
        super().__init__()
        self.output_size = sizes.embedding
        self.net = _conv_stack(SPECTROGRAM_SHAPE[2], sizes.audio_channels, AUDIO_KERNELS, AUDIO_STRIDES,
                               SPECTROGRAM_SHAPE[:2], sizes.embedding)

    prepare = staticmethod(audio_levels)

    def forward(self, levels: torch.Tensor) -> torch.Tensor:
        """Audio levels (B, 65, 26, 2), prepared from the spectrogram by :func:`audio_levels` -> (B, embedding)."""
        return self.net(levels.permute(0, 3, 1, 2))
