"""The surprise factor on hand-computed paths, and bootstrap confidence intervals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from riskaware_nav.metrics import (
    MetricError,
    PairedDifference,
    Surprise,
    bootstrap_ci,
    paired_difference,
    surprise_factor,
)
from riskaware_nav.planner import plan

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
