from __future__ import annotations

import re

import numpy as np
import pytest
import torch

from riskaware_nav.maps.costmap import cvar_cost, expected_cost
from riskaware_nav.perception.checkpoint import (
    DROPOUT_CHECKPOINT,
    CheckpointError,
    LoadedModel,
    ModelMeta,
    bootstrap_checkpoint,
    default_weights_dir,
    preprocess,
    save_checkpoint,
    shipped_bootstrap_checkpoints,
)
from riskaware_nav.perception.model import bayesian_segnet, mask_generator, segnet
from riskaware_nav.perception.sampler import METHODS, SamplerError, Segmentation, Segmenter
from riskaware_nav.perception.uncertainty import confidence_estimate
from riskaware_nav.semantics.classes import DEFAULT_CLASS_COSTS

TINY = 1 / 16
INPUT = (64, 96)


pytestmark = pytest.mark.usefixtures('one_torch_thread')


def _trained_like(model: torch.nn.Module, seed: int) -> torch.nn.Module:
    """Give BatchNorm non-trivial running statistics, as training would."""
    torch.manual_seed(seed)
    model.train()
    with torch.no_grad():
        model(torch.randn(2, 3, *INPUT))
    return model.eval()


def _loaded(arch: str, seed: int) -> LoadedModel:
    build = bayesian_segnet if arch == 'bayesian_segnet' else segnet
    torch.manual_seed(seed)
    model = _trained_like(build(width=TINY), seed)
    return LoadedModel(model, ModelMeta(arch=arch, width=TINY, input_size=INPUT))


@pytest.fixture(scope='module')
def dropout_model() -> LoadedModel:
    return _loaded('bayesian_segnet', 0)


@pytest.fixture(scope='module')
def bootstrap_models() -> list[LoadedModel]:
    return [_loaded('segnet', k + 1) for k in range(3)]


@pytest.fixture(scope='module')
def segmenter(dropout_model, bootstrap_models) -> Segmenter:
    return Segmenter(dropout_model, bootstrap_models, device='cpu', max_batch=2)


@pytest.fixture(scope='module')
def image() -> np.ndarray:
    return np.random.default_rng(0).integers(0, 256, size=(*INPUT, 3), dtype=np.uint8)


def _softmax_passes(model, x, num_samples, seed):
    generator = mask_generator('cpu', seed)  # as the segmenter's, for the same masks
    with torch.no_grad():
        return model(x.expand(num_samples, -1, -1, -1), generator=generator).softmax(1)


@pytest.mark.parametrize('method', METHODS)
def test_every_method_returns_image_shaped_maps(segmenter, image, method):
    result = segmenter.segment(image, method=method, num_samples=3, num_bootstraps=2)
    assert isinstance(result, Segmentation)
    assert result.method == method
    assert result.labels.shape == result.class_cost.shape == result.uncertainty.shape == INPUT
    assert result.labels.dtype == np.uint8
    assert result.class_cost.dtype == result.uncertainty.dtype == np.float32
    np.testing.assert_array_equal(result.class_cost, DEFAULT_CLASS_COSTS[result.labels])
    assert result.num_samples == {'deterministic': 1, 'dropout': 3, 'bootstrap': 2}.get(method, 5)
    assert result.inference_ms > 0


def test_deterministic_is_the_weight_averaged_model_with_zero_uncertainty(
    segmenter, dropout_model, image
):
    result = segmenter.segment(image, method='deterministic')
    with torch.no_grad():
        logits = dropout_model.model(preprocess(image, dropout_model.meta))
    expected = logits[0].argmax(0).numpy()
    assert (result.labels == expected).mean() > 0.99
    assert np.all(result.uncertainty == 0)


def test_class_probabilities_only_when_asked_for_at_the_output_size(segmenter, image):
    assert segmenter.segment(image, method='dropout', num_samples=2).class_probabilities is None
    result = segmenter.segment(
        image, method='dropout', num_samples=2, output_size=(30, 40), class_probabilities=True
    )
    probabilities = result.class_probabilities
    assert probabilities is not None and probabilities.shape == (30, 40, 12)
    np.testing.assert_allclose(probabilities.sum(axis=2), 1.0, atol=1e-4)
    at_input = segmenter.segment(
        image, method='dropout', num_samples=2, output_size=INPUT, class_probabilities=True
    )
    assert at_input.class_probabilities is not None  # not resized: the labels are its argmax
    assert np.array_equal(at_input.class_probabilities.argmax(axis=2), at_input.labels)


def test_dropout_with_shared_prefix_equals_unshared_passes_with_the_same_masks(
    dropout_model, bootstrap_models, image
):
    # Masks are drawn in memory order, so the same masks need the same (NCHW) layout.
    segmenter = Segmenter(
        dropout_model, bootstrap_models, device='cpu', max_batch=8, seed=3, channels_last=False
    )
    result = segmenter.segment(image, method='dropout', num_samples=8)
    x = preprocess(image, dropout_model.meta)
    expected = confidence_estimate(
        _softmax_passes(dropout_model.model, x, 8, 3), DEFAULT_CLASS_COSTS
    )
    assert (result.labels == expected.labels).mean() > 0.99
    np.testing.assert_allclose(result.uncertainty, expected.uncertainty, rtol=1e-3, atol=1e-3)
    assert result.uncertainty.mean() > 0


def test_shared_prefix_matches_independent_passes_in_distribution(dropout_model, image):
    segmenter = Segmenter(dropout_model, [], device='cpu', max_batch=1, seed=11)
    result = segmenter.segment(image, method='dropout', num_samples=64)
    x = preprocess(image, dropout_model.meta)
    independent = confidence_estimate(
        _softmax_passes(dropout_model.model, x, 64, 12), DEFAULT_CLASS_COSTS
    )
    assert result.uncertainty.mean() == pytest.approx(independent.uncertainty.mean(), rel=0.05)
    correlation = np.corrcoef(result.uncertainty.ravel(), independent.uncertainty.ravel())[0, 1]
    assert correlation > 0.9


def test_same_seed_gives_identical_results_and_another_seed_differs(segmenter, image):
    first = segmenter.segment(image, method='dropout', num_samples=3)
    again = segmenter.segment(image, method='dropout', num_samples=3)
    other = segmenter.segment(image, method='dropout', num_samples=3, seed=1)
    np.testing.assert_array_equal(first.uncertainty, again.uncertainty)
    np.testing.assert_array_equal(first.labels, again.labels)
    assert not np.array_equal(first.uncertainty, other.uncertainty)


def test_bootstrap_uses_the_first_k_members(segmenter, bootstrap_models, image):
    result = segmenter.segment(image, method='bootstrap', num_bootstraps=2)
    x = preprocess(image, bootstrap_models[0].meta)
    with torch.no_grad():
        probs = torch.cat([m.model(x).softmax(1) for m in bootstrap_models[:2]])
    expected = confidence_estimate(probs, DEFAULT_CLASS_COSTS)
    np.testing.assert_allclose(result.uncertainty, expected.uncertainty, rtol=1e-3, atol=1e-3)


def test_combined_takes_the_larger_uncertainty_per_pixel(segmenter, image):
    dropout = segmenter.segment(image, method='dropout', num_samples=3)
    bootstrap = segmenter.segment(image, method='bootstrap', num_bootstraps=3)
    combined = segmenter.segment(image, method='combined', num_samples=3, num_bootstraps=3)
    np.testing.assert_array_equal(
        combined.uncertainty, np.maximum(dropout.uncertainty, bootstrap.uncertainty)
    )
    assert combined.num_samples == 6


@pytest.mark.parametrize('measure', ['entropy', 'mutual_information', 'cost_variance'])
def test_other_measures_are_selectable(segmenter, image, measure):
    paper = segmenter.segment(image, method='dropout', num_samples=3)
    other = segmenter.segment(image, method='dropout', num_samples=3, measure=measure)
    assert np.all(other.uncertainty >= 0)
    assert not np.allclose(other.uncertainty, paper.uncertainty)


@pytest.mark.parametrize('method', METHODS)
def test_risk_measures_plan_on_the_expected_cost_and_its_cvar(
    segmenter, dropout_model, bootstrap_models, image, method
):
    # At the model's input size (no resizing): L = E_p[cost] of the mean softmax, V̂ = 0 or
    # CVaR_α - E_p[cost]; the labels stay the argmax.
    kwargs = {'method': method, 'num_samples': 2, 'num_bootstraps': 2}
    paper = segmenter.segment(image, **kwargs)
    expected = segmenter.segment(image, **kwargs, measure='expected_cost')
    tail = segmenter.segment(image, **kwargs, measure='cvar', cvar_alpha=0.25)
    np.testing.assert_array_equal(expected.labels, paper.labels)
    np.testing.assert_array_equal(tail.class_cost, expected.class_cost)
    assert not expected.uncertainty.any()
    assert (tail.uncertainty >= 0).all() and tail.uncertainty.any()
    if method in ('deterministic', 'bootstrap'):
        loaded = [dropout_model] if method == 'deterministic' else bootstrap_models[:2]
        models = [m.model.eval() for m in loaded]
        with torch.no_grad():
            x = preprocess(image, segmenter.meta)
            probs = torch.stack([m(x)[0].softmax(0) for m in models]).mean(0).numpy()
        np.testing.assert_allclose(
            expected.class_cost, expected_cost(probs, DEFAULT_CLASS_COSTS), rtol=1e-4
        )
        np.testing.assert_allclose(
            tail.class_cost + tail.uncertainty,
            cvar_cost(probs, DEFAULT_CLASS_COSTS, 0.25),
            rtol=1e-4,
        )
    with pytest.raises(SamplerError, match=r'cvar_alpha must be in \(0, 1\]'):
        segmenter.segment(image, **kwargs, measure='cvar', cvar_alpha=0.0)


def test_output_size_resizes_labels_nearest_and_recomputes_the_cost(segmenter, image):
    full = segmenter.segment(image, method='dropout', num_samples=2)
    half = segmenter.segment(image, method='dropout', num_samples=2, output_size=(32, 48))
    assert half.labels.shape == half.uncertainty.shape == (32, 48)
    assert set(np.unique(half.labels)) <= set(np.unique(full.labels))
    np.testing.assert_array_equal(half.class_cost, DEFAULT_CLASS_COSTS[half.labels])
    small_image = image[::2, ::2]
    assert segmenter.segment(small_image, method='deterministic').labels.shape == (32, 48)


def test_class_costs_can_be_overridden(segmenter, image):
    costs = np.arange(12, dtype=np.float32)
    result = segmenter.segment(image, method='dropout', num_samples=2, class_costs=costs)
    np.testing.assert_array_equal(result.class_cost, costs[result.labels])


def test_max_batch_bounds_the_chunks_but_not_the_result_distribution(dropout_model, image):
    one = Segmenter(dropout_model, [], device='cpu', max_batch=1)
    four = Segmenter(dropout_model, [], device='cpu', max_batch=4)
    a = one.segment(image, method='dropout', num_samples=48)
    b = four.segment(image, method='dropout', num_samples=48)
    assert a.uncertainty.mean() == pytest.approx(b.uncertainty.mean(), rel=0.05)


@pytest.mark.parametrize(
    ('kwargs', 'match'),
    [
        ({'method': 'ensemble'}, 'unknown method'),
        ({'method': 'dropout', 'num_samples': 0}, 'num_samples'),
        ({'method': 'bootstrap', 'num_bootstraps': 4}, r'num_bootstraps must be in 1\.\.3'),
        ({'method': 'dropout', 'class_costs': [1.0, 2.0]}, 'need 12 class costs'),
        ({'method': 'dropout', 'measure': 'variance'}, 'unknown measure'),
    ],
)
def test_bad_requests_raise(segmenter, image, kwargs, match):
    with pytest.raises(ValueError, match=match):
        segmenter.segment(image, **kwargs)


@pytest.mark.parametrize('shape', [(64, 96), (64,), (64, 96, 4)])
def test_bad_images_raise(segmenter, shape):
    with pytest.raises(ValueError, match='uint8 RGB'):
        segmenter.segment(np.zeros(shape, dtype=np.uint8), method='deterministic')


def test_bad_output_size_raises(segmenter, image):
    with pytest.raises(SamplerError, match='output_size'):
        segmenter.segment(image, method='deterministic', output_size=(0, 5))


def test_methods_need_their_models(bootstrap_models, dropout_model, image):
    only_bootstraps = Segmenter(None, bootstrap_models, device='cpu')
    with pytest.raises(SamplerError, match="'dropout' needs a dropout model"):
        only_bootstraps.segment(image, method='dropout')
    assert only_bootstraps.segment(image, method='deterministic').labels.shape == INPUT
    with pytest.raises(SamplerError, match='needs a dropout model or bootstrap models'):
        Segmenter(None, [])
    with pytest.raises(SamplerError, match='no dropout layers'):
        Segmenter(bootstrap_models[0], [])


def test_models_must_agree_on_classes_and_preprocessing(dropout_model):
    other = LoadedModel(
        segnet(width=TINY).eval(), ModelMeta(arch='segnet', width=TINY, input_size=(32, 32))
    )
    with pytest.raises(SamplerError, match='disagree on input_size'):
        Segmenter(dropout_model, [other])


def test_from_checkpoints_loads_the_files(tmp_path, dropout_model, bootstrap_models, image):
    save_checkpoint(tmp_path / 'drop.pt', dropout_model.model, dropout_model.meta)
    save_checkpoint(tmp_path / 'boot.pt', bootstrap_models[0].model, bootstrap_models[0].meta)
    loaded = Segmenter.from_checkpoints(tmp_path / 'drop.pt', [tmp_path / 'boot.pt'], device='cpu')
    reference = Segmenter(dropout_model, bootstrap_models[:1], device='cpu')
    for method in METHODS:
        a = loaded.segment(image, method=method, num_samples=2, num_bootstraps=1)
        b = reference.segment(image, method=method, num_samples=2, num_bootstraps=1)
        np.testing.assert_array_equal(a.uncertainty, b.uncertainty)


def test_default_weights_load_or_name_the_first_missing_file(image):
    names = [DROPOUT_CHECKPOINT] + [bootstrap_checkpoint(k) for k in range(5)]
    missing = [name for name in names if not (default_weights_dir() / name).exists()]
    if missing:
        with pytest.raises(CheckpointError, match=f'{re.escape(missing[0])}: file not found'):
            Segmenter.default(device='cpu', num_bootstraps=5)
    else:
        assert Segmenter.default(device='cpu', num_bootstraps=5).num_bootstrap_models == 5
        segmenter = Segmenter.default(device='cpu')  # every shipped member
        assert segmenter.num_bootstrap_models == len(shipped_bootstrap_checkpoints()) >= 5
        assert segmenter.segment(image, method='combined').labels.shape == INPUT


def test_bfloat16_autocast_on_cpu_stays_close_to_float32(dropout_model, image):
    low = Segmenter(dropout_model, [], device='cpu', precision='bfloat16')
    full = Segmenter(dropout_model, [], device='cpu')
    a = low.segment(image, method='dropout', num_samples=4)
    b = full.segment(image, method='dropout', num_samples=4)
    assert a.uncertainty.dtype == np.float32
    assert (a.labels == b.labels).mean() > 0.5
    assert a.uncertainty.mean() == pytest.approx(b.uncertainty.mean(), rel=0.2)


@pytest.mark.skipif(not torch.cuda.is_available(), reason='needs CUDA')
@pytest.mark.parametrize('precision', ['float32', 'float16', 'bfloat16'])
def test_cuda_matches_cpu(dropout_model, bootstrap_models, image, precision):
    gpu = Segmenter(dropout_model, bootstrap_models, device='cuda', precision=precision)
    cpu = Segmenter(dropout_model, bootstrap_models, device='cpu')
    a = gpu.segment(image, method='bootstrap', num_bootstraps=3)
    b = cpu.segment(image, method='bootstrap', num_bootstraps=3)
    assert (a.labels == b.labels).mean() > 0.95
    np.testing.assert_allclose(a.uncertainty.mean(), b.uncertainty.mean(), rtol=0.05)
    again = gpu.segment(image, method='dropout', num_samples=20)
    first = gpu.segment(image, method='dropout', num_samples=20)
    np.testing.assert_array_equal(again.uncertainty, first.uncertainty)


@pytest.mark.parametrize(
    ('device', 'reason'),
    [('foo', "'foo' is not a torch device"), ('cuda:64', "'cuda:64' is not available")],
)
def test_an_unknown_or_absent_device_is_a_clear_error(
    dropout_model: LoadedModel, bootstrap_models: list[LoadedModel], device: str, reason: str
) -> None:
    with pytest.raises(SamplerError, match=reason):
        Segmenter(dropout_model, bootstrap_models, device=device)
