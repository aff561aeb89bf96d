"""The surprise factor on hand-computed paths, bootstrap intervals, AUROC and ECE (checked
against brute-force and scipy implementations)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from riskaware_nav.evaluation.metrics import (
    Calibration,
    MetricError,
    PairedDifference,
    Surprise,
    auroc,
    bootstrap_ci,
    cluster_bootstrap_ci,
    paired_difference,
    surprise_factor,
    surprise_value,
    trimmed_mean,
)
from riskaware_nav.planning.planner import plan

EXPECTED = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
ACTUAL = np.array([[1.0, 10.0, 3.0], [4.0, 5.0, 1.0]])


def test_surprise_factor_of_a_hand_computed_path() -> None:
    path = np.array([[0, 0], [0, 1], [1, 2]])
    # expected 1 + 2 + 6 = 9, actual 1 + 10 + 1 = 12, surprise |9 - 12| / 12
    assert surprise_factor(path, EXPECTED, ACTUAL) == Surprise(9.0, 12.0, 0.25)


def test_surprise_is_zero_when_prediction_matches_ground_truth() -> None:
    path = [[1, 0], [1, 1]]
    assert surprise_factor(path, EXPECTED, EXPECTED) == Surprise(9.0, 9.0, 0.0)


def test_overestimate_and_underestimate_are_symmetric_in_the_difference() -> None:
    path = [[0, 1]]
    over = surprise_factor(path, [[0, 6.0]], [[0, 4.0]])
    under = surprise_factor(path, [[0, 2.0]], [[0, 4.0]])
    assert over.surprise == under.surprise == 0.5


def test_surprise_factor_of_a_planned_path_on_a_float32_map() -> None:
    expected = np.ones((3, 3), dtype=np.float32)
    actual = np.full((3, 3), 2.0, dtype=np.float32)
    result = plan(expected, (0, 0), (2, 2))
    surprise = surprise_factor(result.path, expected, actual)
    assert surprise == Surprise(3.0, 6.0, 0.5)
    assert all(type(value) is float for value in surprise)


@pytest.mark.parametrize(
    ('path', 'match'),
    [
        (np.zeros((0, 2), dtype=np.int64), 'path is empty'),
        ([0, 1], 'N×2 integer array'),
        ([[0.0, 1.0]], 'N×2 integer array'),
        ([[0, 1, 2]], 'N×2 integer array'),
        ([[0, 0], [2, 0]], r'path cell \(2, 0\) is outside the 2×3 cost maps'),
        ([[0, -1]], r'path cell \(0, -1\) is outside'),
    ],
)
def test_bad_paths_are_rejected(path: object, match: str) -> None:
    with pytest.raises(MetricError, match=match):
        surprise_factor(path, EXPECTED, ACTUAL)  # type: ignore[arg-type]


def test_maps_of_different_shapes_are_rejected() -> None:
    with pytest.raises(MetricError, match='one shape'):
        surprise_factor([[0, 0]], EXPECTED, ACTUAL[:, :2])


@pytest.mark.parametrize(
    ('actual', 'match'),
    [(0.0, r'actual cost of the path is 0\.0'), (-3.0, 'needs it > 0'), (math.inf, 'non-finite')],
)
def test_unusable_actual_costs_are_rejected(actual: float, match: str) -> None:
    with pytest.raises(MetricError, match=match):
        surprise_factor([[0, 0]], [[1.0]], [[actual]])


def test_metric_errors_are_value_errors() -> None:
    assert issubclass(MetricError, ValueError)


def test_bootstrap_ci_brackets_the_mean_and_narrows_with_more_data() -> None:
    rng = np.random.default_rng(3)
    small = rng.normal(10.0, 2.0, 20)
    large = rng.normal(10.0, 2.0, 2000)
    low, high = bootstrap_ci(small)
    assert low < small.mean() < high
    large_low, large_high = bootstrap_ci(large)
    assert large_low < 10.0 < large_high
    assert large_high - large_low < (high - low) / 5
    # the normal-theory 95 % half-width of the large sample's mean is 1.96 σ / √n ≈ 0.088
    assert (large_high - large_low) / 2 == pytest.approx(1.96 * 2.0 / math.sqrt(2000), rel=0.15)


def test_bootstrap_ci_is_reproducible_and_wider_at_higher_confidence() -> None:
    values = [1.0, 4.0, 2.0, 8.0, 5.0, 7.0]
    assert bootstrap_ci(values, seed=5) == bootstrap_ci(values, seed=5)
    low90, high90 = bootstrap_ci(values, confidence=0.9)
    low99, high99 = bootstrap_ci(values, confidence=0.99)
    assert low99 < low90 < high90 < high99


def test_bootstrap_ci_of_a_constant_is_that_constant() -> None:
    assert bootstrap_ci([2.5, 2.5, 2.5], resamples=50) == (2.5, 2.5)


@pytest.mark.parametrize(
    ('values', 'options', 'match'),
    [
        ([], {}, 'non-empty 1-D'),
        ([[1.0, 2.0]], {}, 'non-empty 1-D'),
        ([1.0, math.nan], {}, 'non-finite'),
        ([1.0], {'confidence': 1.0}, 'confidence must lie strictly between 0 and 1'),
        ([1.0], {'confidence': 0.0}, 'confidence must'),
        ([1.0], {'resamples': 0}, 'resamples must be a positive integer'),
        ([1.0], {'resamples': 2.5}, 'resamples must be'),
    ],
)
def test_bad_bootstrap_input_is_rejected(
    values: list[object], options: dict[str, object], match: str
) -> None:
    with pytest.raises(MetricError, match=match):
        bootstrap_ci(values, **options)  # type: ignore[arg-type]


def test_paired_difference_detects_a_consistent_shift() -> None:
    rng = np.random.default_rng(11)
    b = rng.uniform(0.2, 0.8, 50)
    a = b + 0.1 + rng.normal(0.0, 0.02, 50)
    result = paired_difference(a, b)
    assert isinstance(result, PairedDifference)
    assert result.mean == pytest.approx(float(np.mean(a - b)))
    assert 0 < result.low < result.mean < result.high


def test_paired_difference_interval_covers_zero_without_a_shift() -> None:
    rng = np.random.default_rng(12)
    a = rng.normal(0.0, 1.0, 40)
    b = a + rng.normal(0.0, 1.0, 40) * np.resize([1.0, -1.0], 40)
    result = paired_difference(a, b)
    assert result.low < 0 < result.high


def test_paired_difference_needs_pairs() -> None:
    with pytest.raises(MetricError, match='must pair up, got 3 and 2'):
        paired_difference([1.0, 2.0, 3.0], [1.0, 2.0])


# Surprise definitions, cluster bootstrap, AUROC and ECE


def test_surprise_definitions_give_the_hand_computed_values() -> None:
    assert surprise_value(30.0, 20.0) == pytest.approx(0.5)
    assert surprise_value(30.0, 20.0, 'expected') == pytest.approx(10 / 30)
    assert surprise_value(30.0, 20.0, 'log') == pytest.approx(math.log(1.5))
    assert surprise_value(20.0, 30.0, 'log') == pytest.approx(math.log(1.5))
    with pytest.raises(MetricError, match="unknown surprise definition 'ratio'"):
        surprise_value(1.0, 1.0, 'ratio')
    with pytest.raises(MetricError, match='needs positive costs'):
        surprise_value(0.0, 1.0, 'log')


def test_cluster_bootstrap_is_wider_than_the_path_bootstrap_for_correlated_paths() -> None:
    rng = np.random.default_rng(0)
    frame_effect = rng.normal(size=10)
    clusters = np.repeat(np.arange(10), 20)
    values = frame_effect[clusters] + 0.1 * rng.normal(size=clusters.size)
    low, high = cluster_bootstrap_ci(values, clusters)
    naive_low, naive_high = bootstrap_ci(values)
    assert low < values.mean() < high
    assert high - low > 3 * (naive_high - naive_low)


def test_cluster_bootstrap_of_singleton_clusters_is_the_plain_bootstrap_distribution() -> None:
    values = np.random.default_rng(1).normal(size=40)
    low, high = cluster_bootstrap_ci(values, np.arange(40), resamples=20000)
    ref_low, ref_high = bootstrap_ci(values, resamples=20000, seed=5)
    assert low == pytest.approx(ref_low, abs=0.03) and high == pytest.approx(ref_high, abs=0.03)


def _brute_force_auroc(scores: np.ndarray, positives: np.ndarray) -> float:
    """P(score of a positive > score of a negative) + ½ P(tie), over every pair."""
    pos, neg = scores[positives], scores[~positives]
    wins = sum(float(p > n) + 0.5 * float(p == n) for p in pos for n in neg)
    return wins / (len(pos) * len(neg))


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_auroc_equals_the_pairwise_count_and_scipys_mann_whitney_u(seed: int) -> None:
    from scipy.stats import mannwhitneyu

    rng = np.random.default_rng(seed)
    positives = rng.random(300) < 0.3
    scores = np.round(rng.normal(size=300) + positives, 1)  # rounded: many ties
    expected = _brute_force_auroc(scores, positives)
    assert auroc(scores, positives) == pytest.approx(expected, abs=1e-12)
    u = mannwhitneyu(scores[positives], scores[~positives]).statistic
    assert auroc(scores, positives) == pytest.approx(u / positives.sum() / (~positives).sum())
    assert auroc(-scores, positives) == pytest.approx(1 - expected)
    assert math.isnan(auroc(scores, np.zeros(300, bool)))


def _loop_ece(confidence: np.ndarray, correct: np.ndarray, bins: int) -> float:
    """Guo et al.'s ECE with a loop over bins (lower < confidence ≤ upper)."""
    total = 0.0
    edges = np.linspace(0, 1, bins + 1)
    for b, (lower, upper) in enumerate(itertools.pairwise(edges)):
        inside = (confidence > lower) & (confidence <= upper)
        if b == 0:
            inside |= confidence == 0
        if inside.any():
            gap = abs(correct[inside].mean() - confidence[inside].mean())
            total += inside.mean() * gap
    return total


def test_ece_equals_a_loop_over_bins_and_accumulates_frame_by_frame() -> None:
    rng = np.random.default_rng(3)
    confidence = np.concatenate([rng.random(2000), [0.0, 1.0, 1 / 15, 2 / 15]])
    correct = rng.random(confidence.size) < confidence**2
    calibration = Calibration(15)
    for part in np.array_split(np.arange(confidence.size), 3):
        calibration.add(confidence[part], correct[part])
    assert calibration.ece == pytest.approx(_loop_ece(confidence, correct, 15), abs=1e-12)
    assert calibration.counts.sum() == confidence.size
    perfect = Calibration(10)
    perfect.add(np.full(100, 0.75), np.arange(100) < 75)
    assert perfect.ece == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(MetricError, match=r'in \[0, 1\]'):
        perfect.add([1.5], [True])


def test_the_trimmed_mean_cuts_the_same_share_of_each_tail_as_scipy() -> None:
    from scipy.stats import trim_mean

    values = [*range(10), 1000.0]  # 11 values, 10 %: one cut from each end
    assert trimmed_mean(values) == pytest.approx(sum(range(1, 10)) / 9)
    rng = np.random.default_rng(4)
    heavy = rng.pareto(1.2, 997)
    for proportion in (0.0, 0.02, 0.1, 0.25):
        expected = trim_mean(heavy, proportion)
        assert trimmed_mean(heavy, proportion) == pytest.approx(expected, rel=1e-12)
    with pytest.raises(MetricError, match=r'proportion must be in \[0, 0\.5\)'):
        trimmed_mean(values, 0.5)
    with pytest.raises(MetricError, match='non-finite'):
        trimmed_mean([1.0, math.nan])
