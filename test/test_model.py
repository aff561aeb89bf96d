from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from riskaware_nav.perception.model import (
    ARCHITECTURES,
    DROPOUT_LAYERS,
    MCDropout,
    ModelError,
    bayesian_segnet,
    build_model,
    fold_batchnorm,
    mask_generator,
    segnet,
)

TINY = 1 / 16


pytestmark = pytest.mark.usefixtures('one_torch_thread', 'torch_seed')


def _count(model: nn.Module, kind: type[nn.Module]) -> int:
    return sum(isinstance(m, kind) for m in model.modules())


@pytest.mark.parametrize('arch', sorted(ARCHITECTURES))
@pytest.mark.parametrize('size', [(64, 96), (45, 67)])
def test_forward_gives_logits_at_input_size_and_backpropagates(arch, size):
    model = build_model(arch, num_classes=5, width=TINY)
    x = torch.randn(2, 3, *size)
    logits = model(x)
    assert logits.shape == (2, 5, *size)
    logits.logsumexp(1).mean().backward()
    assert all(p.grad is not None for p in model.parameters())


def test_segnet_has_the_vgg16_topology():
    model = segnet(width=1.0)
    convs = [m for m in model.modules() if isinstance(m, nn.Conv2d)]
    assert len(convs) == 26  # 13 encoder + 12 decoder conv+BN layers + the classifier
    assert _count(model, nn.BatchNorm2d) == 25
    assert [c.out_channels for c in convs[:13]] == [64] * 2 + [128] * 2 + [256] * 3 + [512] * 6
    assert convs[-1].out_channels == 12
    # 14.7 M encoder weights (VGG16's conv layers) + a slightly smaller mirrored decoder.
    assert sum(p.numel() for p in model.encoder.parameters()) == pytest.approx(14.7e6, rel=0.01)


def test_width_multiplier_scales_channels():
    convs = [m for m in segnet(width=0.25).modules() if isinstance(m, nn.Conv2d)]
    assert convs[0].out_channels == 16
    assert convs[12].out_channels == 128


def test_bayesian_segnet_has_exactly_six_dropout_layers_at_kendalls_positions():
    model = bayesian_segnet(width=TINY)
    assert tuple(model.dropout) == DROPOUT_LAYERS
    assert _count(model, nn.Dropout) == 6
    assert all(isinstance(m, MCDropout) and m.p == 0.5 for m in model.dropout.values())
    assert _count(segnet(width=TINY), nn.Dropout) == 0


def test_dropout_layers_are_the_only_stochastic_layers():
    model = bayesian_segnet(width=TINY).eval()
    x = torch.randn(1, 3, 64, 96)
    torch.testing.assert_close(model(x), model(x))
    first = model(x, generator=torch.Generator().manual_seed(1))
    second = model(x, generator=torch.Generator().manual_seed(2))
    assert not torch.allclose(first, second)
    assert not any(m.training for m in model.modules())


def test_monte_carlo_passes_leave_batchnorm_statistics_alone():
    model = bayesian_segnet(width=TINY).eval()
    before = {k: v.clone() for k, v in model.state_dict().items()}
    model(torch.randn(2, 3, 64, 96), generator=torch.Generator().manual_seed(0))
    after = model.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)


def test_seeded_generator_reproduces_the_dropout_masks():
    model = bayesian_segnet(width=TINY).eval()
    x = torch.randn(1, 3, 64, 96)
    first = model(x, generator=torch.Generator().manual_seed(7))
    again = model(x, generator=torch.Generator().manual_seed(7))
    torch.testing.assert_close(first, again, rtol=0, atol=0)


def test_cpu_masks_come_from_numpy_seeded_and_distinct_across_an_expanded_batch():
    assert isinstance(mask_generator('cpu', 0), np.random.Generator)
    model = bayesian_segnet(width=TINY).eval()
    x = torch.randn(1, 3, 64, 96)
    first = model(x, generator=mask_generator('cpu', 7))
    torch.testing.assert_close(first, model(x, generator=mask_generator('cpu', 7)), rtol=0, atol=0)
    assert not torch.allclose(first, model(x, generator=mask_generator('cpu', 8)))
    state = model.prefix(x)
    shared = model.suffix(state.expand(2), generator=mask_generator('cpu', 3))
    unshared = model(x.expand(2, -1, -1, -1), generator=mask_generator('cpu', 3))
    torch.testing.assert_close(shared, unshared)
    assert not torch.allclose(shared[0], shared[1])  # the expanded copies get their own masks


@pytest.mark.parametrize('p', [0.5, 0.3])
@pytest.mark.parametrize('layout', [torch.contiguous_format, torch.channels_last])
def test_numpy_masks_drop_the_right_fraction_and_rescale(p, layout):
    x = torch.ones(4, 16, 100, 120).contiguous(memory_format=layout)
    dropped = MCDropout(p)(x, mask_generator('cpu', 0))
    assert dropped.is_contiguous(memory_format=layout)
    kept = dropped != 0
    assert kept.float().mean().item() == pytest.approx(1 - p, abs=0.003)  # 768 000 draws
    torch.testing.assert_close(dropped[kept], torch.full_like(dropped[kept], 1 / (1 - p)))
    assert kept[:, 0].float().mean().item() == pytest.approx(1 - p, abs=0.01)  # every channel
    assert kept[:, -1].float().mean().item() == pytest.approx(1 - p, abs=0.01)


def test_training_mode_uses_dropout_without_a_generator():
    model = bayesian_segnet(width=TINY).train()
    x = torch.randn(2, 3, 64, 96)
    assert not torch.allclose(model(x), model(x))


def test_prefix_then_suffix_equals_forward():
    model = bayesian_segnet(width=TINY).eval()
    x = torch.randn(1, 3, 45, 67)
    torch.testing.assert_close(model.suffix(model.prefix(x)), model(x))
    shared = model.suffix(model.prefix(x).expand(3))
    torch.testing.assert_close(shared, model(x).expand(3, -1, -1, -1))


def test_shared_prefix_with_generator_matches_the_unshared_passes_mask_for_mask():
    model = bayesian_segnet(width=TINY).eval()
    x = torch.randn(1, 3, 64, 96)
    shared = model.suffix(model.prefix(x).expand(2), generator=torch.Generator().manual_seed(3))
    unshared = model(x.expand(2, -1, -1, -1), generator=torch.Generator().manual_seed(3))
    torch.testing.assert_close(shared, unshared)


def test_the_middle_holds_every_dropout_layer_and_the_tail_runs_per_sample():
    model = bayesian_segnet(width=TINY).eval()
    state = model.prefix(torch.randn(1, 3, 64, 96))
    middle = model.middle(state.expand(3), generator=torch.Generator().manual_seed(4))
    batched = model.tail(middle, state.expand(3))
    one_by_one = torch.cat([model.tail(m, state) for m in middle.split(1)])
    torch.testing.assert_close(batched, one_by_one)
    again = model.suffix(state.expand(3), generator=torch.Generator().manual_seed(4))
    torch.testing.assert_close(again, batched, rtol=0, atol=0)


def test_fold_batchnorm_keeps_the_function_and_drops_the_batchnorm():
    model = bayesian_segnet(width=TINY).train()
    model(torch.randn(4, 3, 64, 96))  # give BatchNorm non-trivial running statistics
    model.eval()
    folded = fold_batchnorm(model)
    x = torch.randn(1, 3, 64, 96)
    torch.testing.assert_close(folded(x), model(x), rtol=1e-4, atol=1e-4)
    assert _count(folded, nn.BatchNorm2d) == 0
    assert _count(model, nn.BatchNorm2d) == 25
    generator = torch.Generator().manual_seed(5)
    sampled = folded(x, generator=generator)
    expected = model(x, generator=torch.Generator().manual_seed(5))
    torch.testing.assert_close(sampled, expected, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize(
    ('kwargs', 'match'),
    [
        ({'arch': 'unet'}, 'unknown architecture'),
        ({'arch': 'segnet', 'num_classes': 0}, 'num_classes'),
        ({'arch': 'segnet', 'width': 0}, 'width'),
        ({'arch': 'bayesian_segnet', 'dropout': 0.0}, 'dropout'),
        ({'arch': 'bayesian_segnet', 'dropout': 1.0}, 'dropout'),
    ],
)
def test_bad_configurations_raise_model_error(kwargs, match):
    with pytest.raises(ModelError, match=match):
        build_model(**kwargs)


def test_builders_are_keyword_only():
    with pytest.raises(TypeError):
        segnet(12)  # type: ignore[misc]


@pytest.mark.parametrize('shape', [(3, 64, 96), (1, 1, 64, 96), (1, 3, 16, 96)])
def test_bad_input_shapes_raise_model_error(shape):
    with pytest.raises(ModelError, match=r'expected|at least'):
        segnet(width=TINY)(torch.randn(*shape))
