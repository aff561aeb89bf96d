from __future__ import annotations

import numpy as np
import pytest
import torch

from riskaware_nav.perception.uncertainty import (
    MEASURES,
    ConfidenceEstimate,
    RunningConfidence,
    UncertaintyError,
    combine_conservative,
    confidence_estimate,
    probabilities,
)
from riskaware_nav.semantics.classes import DEFAULT_CLASS_COSTS


def _softmax(rng: np.random.Generator, t: int, c: int = 12, h: int = 5, w: int = 7) -> np.ndarray:
    logits = rng.normal(scale=2.0, size=(t, c, h, w))
    e = np.exp(logits - logits.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)


def _reference(probs: np.ndarray, costs: np.ndarray) -> dict[str, np.ndarray]:
    """Algorithm 1 spelled out pixel by pixel with Python loops."""
    t_count, c_count, height, width = probs.shape
    labels = np.zeros((height, width), dtype=int)
    cost = np.zeros((height, width))
    v_hat = np.zeros((height, width))
    entropy = np.zeros((height, width))
    mutual = np.zeros((height, width))
    max_prob = np.zeros((height, width))
    cost_variance = np.zeros((height, width))
    for i in range(height):
        for j in range(width):
            o = probs[:, :, i, j]
            o_mean = [sum(o[t, c] for t in range(t_count)) / t_count for c in range(c_count)]
            labels[i, j] = max(range(c_count), key=lambda c, m=o_mean: m[c])
            cost[i, j] = costs[labels[i, j]]
            variances = []
            for c in range(c_count):
                values = [costs[c] * o[t, c] for t in range(t_count)]
                mean = sum(values) / t_count
                variances.append(sum((v - mean) ** 2 for v in values) / t_count)
            v_hat[i, j] = sum(v**0.5 for v in variances) / c_count
            cost_variance[i, j] = sum(variances) / c_count
            entropy[i, j] = -sum(m * np.log(m) for m in o_mean if m > 0)
            pass_entropy = [-sum(p * np.log(p) for p in o[t] if p > 0) for t in range(t_count)]
            mutual[i, j] = entropy[i, j] - sum(pass_entropy) / t_count
            max_prob[i, j] = cost[i, j] * (1 - max(o_mean))
    return {
        'labels': labels,
        'class_cost': cost,
        'cost_std': v_hat,
        'cost_variance': cost_variance,
        'entropy': entropy,
        'mutual_information': mutual,
        'max_prob': max_prob,
        'expected_cost': np.zeros((height, width)),  # maps of the Segmenter (test_sampler.py)
        'cvar': np.zeros((height, width)),
    }


@pytest.mark.parametrize('t', [1, 2, 5])
def test_confidence_estimate_matches_a_loop_implementation_of_algorithm_1(t):
    probs = _softmax(np.random.default_rng(t), t)
    ref = _reference(probs, DEFAULT_CLASS_COSTS.astype(float))
    estimate = confidence_estimate(probs, DEFAULT_CLASS_COSTS)
    assert isinstance(estimate, ConfidenceEstimate)
    assert estimate.labels.dtype == np.uint8
    assert estimate.class_cost.dtype == estimate.uncertainty.dtype == np.float32
    assert estimate.labels.shape == estimate.uncertainty.shape == (5, 7)
    np.testing.assert_array_equal(estimate.labels, ref['labels'])
    np.testing.assert_allclose(estimate.class_cost, ref['class_cost'])
    np.testing.assert_allclose(estimate.uncertainty, ref['cost_std'], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(estimate.mean_probs, probs.mean(axis=0), rtol=1e-6)


def test_a_single_output_has_zero_uncertainty():
    probs = _softmax(np.random.default_rng(0), 1)
    estimate = confidence_estimate(probs, DEFAULT_CLASS_COSTS)
    assert np.all(estimate.uncertainty == 0)
    np.testing.assert_array_equal(estimate.labels, probs[0].argmax(axis=0))


def test_identical_outputs_have_zero_and_disagreeing_outputs_positive_uncertainty():
    probs = _softmax(np.random.default_rng(1), 1)
    assert np.all(
        confidence_estimate(np.repeat(probs, 4, 0), DEFAULT_CLASS_COSTS).uncertainty == 0
    )
    disagree = np.zeros((2, 12, 1, 1))
    disagree[0, 10] = disagree[1, 1] = 1.0  # road vs person
    estimate = confidence_estimate(disagree, DEFAULT_CLASS_COSTS)
    assert estimate.uncertainty[0, 0] == pytest.approx((0.5 * 1 + 0.5 * 140) / 12)


def test_torch_and_numpy_inputs_agree():
    probs = _softmax(np.random.default_rng(2), 4).astype(np.float32)
    from_numpy = confidence_estimate(probs, DEFAULT_CLASS_COSTS)
    from_torch = confidence_estimate(torch.from_numpy(probs), torch.tensor(DEFAULT_CLASS_COSTS))
    for a, b in zip(from_numpy, from_torch, strict=True):
        assert isinstance(b, np.ndarray)
        np.testing.assert_allclose(a, b, rtol=1e-6)


def test_half_precision_inputs_are_computed_in_float32():
    probs = _softmax(np.random.default_rng(3), 3).astype(np.float32)
    half = confidence_estimate(torch.from_numpy(probs).half(), DEFAULT_CLASS_COSTS)
    full = confidence_estimate(probs, DEFAULT_CLASS_COSTS)
    np.testing.assert_allclose(half.uncertainty, full.uncertainty, rtol=1e-2, atol=1e-2)


@pytest.mark.skipif(not torch.cuda.is_available(), reason='needs CUDA')
def test_cuda_inputs_are_computed_on_the_device_and_returned_as_numpy():
    probs = _softmax(np.random.default_rng(4), 3).astype(np.float32)
    on_gpu = confidence_estimate(torch.from_numpy(probs).cuda(), DEFAULT_CLASS_COSTS)
    on_cpu = confidence_estimate(probs, DEFAULT_CLASS_COSTS)
    np.testing.assert_allclose(on_gpu.uncertainty, on_cpu.uncertainty, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize(
    ('probs', 'costs', 'match'),
    [
        (np.zeros((12, 4, 4)), DEFAULT_CLASS_COSTS, 'T×C×H×W'),
        (np.zeros((0, 12, 4, 4)), DEFAULT_CLASS_COSTS, 'T = 0'),
        (np.full((1, 12, 2, 2), np.nan), DEFAULT_CLASS_COSTS, 'NaN'),
        (np.full((1, 12, 2, 2), np.inf), DEFAULT_CLASS_COSTS, 'NaN or infinite'),
        (np.zeros((1, 11, 2, 2)), DEFAULT_CLASS_COSTS, '11 classes but 12 class costs'),
        (np.zeros((1, 2, 2, 2)), [1.0, -1.0], 'non-negative'),
        (np.zeros((1, 2, 2, 2)), [1.0, np.nan], 'finite'),
        (np.zeros((1, 2, 2, 2), dtype=int), [1.0, 2.0], 'floating point'),
        (np.zeros((1, 2, 2, 2)), [[1.0, 2.0]], '1-D'),
    ],
)
def test_bad_inputs_raise_with_the_reason(probs, costs, match):
    with pytest.raises(UncertaintyError, match=match):
        confidence_estimate(probs, costs)
    assert issubclass(UncertaintyError, ValueError)


@pytest.mark.parametrize('measure', MEASURES)
@pytest.mark.parametrize('chunks', [[1], [3], [1, 1, 1, 1, 1], [2, 3]])
def test_running_confidence_gives_the_same_numbers_in_any_chunking(measure, chunks):
    probs = _softmax(np.random.default_rng(5), sum(chunks))
    ref = _reference(probs, DEFAULT_CLASS_COSTS.astype(float))
    running = RunningConfidence(DEFAULT_CLASS_COSTS, measure=measure)
    start = 0
    for size in chunks:
        running.update(torch.from_numpy(probs[start : start + size]).float())
        start += size
    assert running.count == sum(chunks)
    estimate = running.result()
    np.testing.assert_array_equal(estimate.labels, ref['labels'])
    np.testing.assert_allclose(estimate.class_cost, ref['class_cost'])
    np.testing.assert_allclose(estimate.uncertainty, ref[measure], rtol=1e-4, atol=1e-4)


def test_running_confidence_is_stable_for_many_nearly_equal_outputs():
    base = _softmax(np.random.default_rng(6), 1).astype(np.float32)
    noise = np.random.default_rng(7).normal(scale=1e-4, size=(200, *base.shape[1:]))
    probs = (base + noise).astype(np.float32)
    running = RunningConfidence(DEFAULT_CLASS_COSTS)
    for chunk in np.split(probs, 20):
        running.update(torch.from_numpy(chunk))
    expected = (DEFAULT_CLASS_COSTS[:, None, None] * probs.astype(np.float64).std(axis=0)).mean(0)
    np.testing.assert_allclose(running.result().uncertainty, expected, rtol=1e-3)


def test_running_confidence_rejects_bad_use():
    with pytest.raises(UncertaintyError, match='unknown measure'):
        RunningConfidence(DEFAULT_CLASS_COSTS, measure='variance')
    running = RunningConfidence(DEFAULT_CLASS_COSTS)
    with pytest.raises(UncertaintyError, match='no softmax outputs'):
        running.result()
    with pytest.raises(UncertaintyError, match='11 classes'):
        running.update(torch.zeros(1, 11, 2, 2))
    running.update(torch.full((1, 12, 2, 2), float('nan')))
    with pytest.raises(UncertaintyError, match=r'shape \(12, 3, 2\) after \(12, 2, 2\)'):
        running.update(torch.zeros(1, 12, 3, 2))
    with pytest.raises(UncertaintyError, match='NaN'):
        running.result()


def test_conservative_combination_takes_the_per_pixel_maximum():
    rng = np.random.default_rng(8)
    dropout = confidence_estimate(_softmax(rng, 3), DEFAULT_CLASS_COSTS)
    bootstrap = confidence_estimate(_softmax(rng, 4), DEFAULT_CLASS_COSTS)
    combined = combine_conservative([dropout, bootstrap], DEFAULT_CLASS_COSTS)
    np.testing.assert_array_equal(
        combined.uncertainty, np.maximum(dropout.uncertainty, bootstrap.uncertainty)
    )
    mean = (dropout.mean_probs + bootstrap.mean_probs) / 2
    np.testing.assert_array_equal(combined.labels, mean.argmax(axis=0))
    np.testing.assert_array_equal(combined.class_cost, DEFAULT_CLASS_COSTS[combined.labels])
    with pytest.raises(UncertaintyError, match='nothing'):
        combine_conservative([], DEFAULT_CLASS_COSTS)


@pytest.mark.parametrize('channels_last', [False, True])
def test_ties_go_to_the_first_class_in_either_memory_layout(channels_last):
    probs = torch.full((2, 12, 3, 4), 1 / 12)
    probs[:, 5, 0, 0] = probs[:, 7, 0, 0] = 0.3
    if channels_last:
        probs = probs.contiguous(memory_format=torch.channels_last)
    running = RunningConfidence(DEFAULT_CLASS_COSTS)
    running.update(probs)
    labels = running.result().labels
    assert labels[0, 0] == 5
    assert np.all(labels.ravel()[1:] == 0)


@pytest.mark.parametrize(('scale', 'offset'), [(1.0, 0.0), (300.0, 0.0), (1.0, -200.0)])
def test_channels_last_softmax_equals_torch_softmax_even_for_extreme_logits(scale, offset):
    logits = (torch.randn(2, 12, 5, 7) * scale + offset).contiguous(
        memory_format=torch.channels_last
    )
    torch.testing.assert_close(probabilities(logits), logits.softmax(dim=1))
    out = torch.empty_like(logits)
    assert probabilities(logits, out=out) is out
    torch.testing.assert_close(out, logits.softmax(dim=1))
    with pytest.raises(UncertaintyError, match='share memory'):
        probabilities(logits, out=logits)


def test_an_estimate_is_not_changed_by_later_updates():
    running = RunningConfidence(DEFAULT_CLASS_COSTS)
    logits = torch.randn(4, 12, 4, 5)
    running.update_logits(logits[:2])
    first = running.result()
    kept = first.mean_probs.copy()
    assert not first.mean_probs.flags.writeable
    running.update_logits(logits[2:])
    np.testing.assert_array_equal(first.mean_probs, kept)
    expected = confidence_estimate(logits.softmax(dim=1), DEFAULT_CLASS_COSTS)
    np.testing.assert_allclose(running.result().mean_probs, expected.mean_probs, rtol=1e-6)


@pytest.mark.parametrize('measure', MEASURES)
@pytest.mark.parametrize('channels_last', [False, True])
@pytest.mark.parametrize('scale', [3.0, 300.0])  # 300: exp overflows, torch's softmax is used
def test_update_from_logits_equals_update_from_their_softmax(measure, channels_last, scale):
    logits = torch.randn(5, 12, 6, 8) * scale
    if scale > 100:
        logits[3] /= 100  # an output without overflow between ones with
    if channels_last:
        logits = logits.contiguous(memory_format=torch.channels_last)
    kept = logits.clone()
    from_probs = RunningConfidence(DEFAULT_CLASS_COSTS, measure=measure)
    from_logits = RunningConfidence(DEFAULT_CLASS_COSTS, measure=measure)
    for chunk in (logits[:2], logits[2:3], logits[3:]):
        from_probs.update(chunk.softmax(dim=1))
        from_logits.update_logits(chunk)
    torch.testing.assert_close(logits, kept, rtol=0, atol=0)  # the logits are left alone
    expected, got = from_probs.result(), from_logits.result()
    np.testing.assert_array_equal(got.labels, expected.labels)
    np.testing.assert_allclose(got.uncertainty, expected.uncertainty, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(got.mean_probs, expected.mean_probs, rtol=1e-5, atol=1e-7)
    with pytest.raises(UncertaintyError, match='11 classes'):
        from_logits.update_logits(torch.zeros(1, 11, 6, 8))
