"""The goal descriptor networks: shapes, the official ResNet shape, the category planes, the widths."""

from __future__ import annotations

import pytest
import torch

from savibench.errors import SavibenchError
from savibench.train.descriptor import (
    ROWS_PER_PASS,
    BasicBlock,
    CategoryPredictor,
    LocationPredictor,
    SpectrogramResNet,
)


def spectrograms(count: int) -> torch.Tensor:
    return torch.rand(count, 65, 26, 2, generator=torch.Generator().manual_seed(0)) * 0.05


def test_predictors_map_a_batch_of_spectrograms_to_offsets_and_logits():
    assert LocationPredictor("cpu")(spectrograms(3)).shape == (3, 2)
    assert CategoryPredictor("cpu")(spectrograms(3)).shape == (3, 21)


def test_the_network_has_the_official_custom_resnet18_shape():
    net = SpectrogramResNet(2, 2, (16, 32, 64, 128))
    stem = net.features[0]
    assert stem.kernel_size == (7, 7) and stem.stride == (1, 1) and stem.out_channels == 16
    blocks = [m for m in net.features if isinstance(m, BasicBlock)]
    assert len(blocks) == 8  # [2, 2, 2, 2]
    assert [b.body[0].stride[0] for b in blocks] == [1, 1, 2, 1, 2, 1, 2, 1]
    assert not any(isinstance(m, nn_pool) for m in net.modules() for nn_pool in (torch.nn.MaxPool2d,
                                                                                  torch.nn.AdaptiveAvgPool2d))
    # no global pooling: the 128 x 9 x 4 map of a 65 x 26 spectrogram is flattened into the head
    assert net.head.in_features == 128 * 9 * 4


def test_a_batch_larger_than_one_pass_gives_each_row_what_it_gives_alone_with_gradient():
    torch.manual_seed(0)
    net = SpectrogramResNet(2, 2, (8, 16, 32, 64))
    batch = spectrograms(ROWS_PER_PASS + 3).requires_grad_(True)
    out = net(batch)
    alone = torch.cat([net(batch[i:i + 1]) for i in (0, ROWS_PER_PASS - 1, ROWS_PER_PASS, ROWS_PER_PASS + 2)])
    torch.testing.assert_close(out[[0, ROWS_PER_PASS - 1, ROWS_PER_PASS, ROWS_PER_PASS + 2]], alone,
                               rtol=1e-5, atol=1e-5)
    out[-1].sum().backward()  # the last pass's row: its gradient reaches its own input and no other row's
    assert batch.grad[-1].abs().sum() > 0 and batch.grad[:-1].abs().sum() == 0
    assert all(p.grad is not None for p in net.parameters())


def test_the_cpu_width_is_leaner_than_the_paper_width():
    def parameters(preset: str) -> int:
        return sum(p.numel() for p in LocationPredictor(preset).parameters())
    assert parameters("cpu") < parameters("paper") / 3


def test_the_distractor_variant_reads_the_target_category():
    torch.manual_seed(0)
    predictor = LocationPredictor("cpu", category_input=True)
    x, onehot = spectrograms(2), torch.eye(21)[[3, 3]]
    first = predictor(x, onehot)
    assert not torch.allclose(first, predictor(x, torch.eye(21)[[5, 5]]))
    assert torch.allclose(first, predictor(x, onehot))


def test_an_unknown_training_preset_is_a_one_line_error():
    with pytest.raises(SavibenchError, match="unknown training preset 'gpu'"):
        CategoryPredictor("gpu")


def test_constant_category_planes_give_the_network_on_the_stacked_channels_with_its_gradient():
    """The distractor predictor's 21 category planes are folded into the stem (SpectrogramResNet._stem); it must
    be the same network as stacking them onto the spectrogram, output and weight gradients alike (in float64,
    where the two orders of summation agree to rounding; float32 gradients of either differ from float64 by ~1e-3)."""
    torch.manual_seed(0)
    predictor = LocationPredictor("cpu", category_input=True).double()
    levels = torch.randn(ROWS_PER_PASS + 3, 65, 26, 2, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    onehot = torch.eye(21, dtype=torch.float64)[torch.arange(ROWS_PER_PASS + 3) % 21]

    def stacked() -> torch.Tensor:
        planes = onehot[:, None, None, :].expand(*levels.shape[:3], 21)
        image = torch.cat([levels, planes], dim=-1).permute(0, 3, 1, 2).contiguous()
        return predictor.net.head(predictor.net.features(image))

    def gradients(forward) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        predictor.zero_grad()
        out = forward()
        out.square().sum().backward()
        return out.detach(), {name: p.grad.clone() for name, p in predictor.named_parameters()}

    expected, expected_grads = gradients(stacked)
    got, got_grads = gradients(lambda: predictor.from_levels(levels, onehot))
    torch.testing.assert_close(got, expected, rtol=1e-9, atol=1e-9)
    for name, gradient in expected_grads.items():  # the category planes' stem kernels learn through the maps
        torch.testing.assert_close(got_grads[name], gradient, rtol=1e-7, atol=1e-9 * gradient.abs().max().item())
