"""The paper's surprise factor, and bootstrap confidence intervals for comparing methods."""

from __future__ import annotations

import math
import numbers
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = [
    'MetricError',
    'PairedDifference',
    'Surprise',
    'bootstrap_ci',
    'paired_difference',
    'surprise_factor',
]

_BATCH_VALUES = 1 << 20  # resampled values drawn at once


class MetricError(ValueError):
    """Bad input to a metric: a malformed path or cost map, an unusable sample."""


class Surprise(NamedTuple):
    """Expected and actual cost of a path, and the surprise factor between them."""

    expected: float
    actual: float
    surprise: float


class PairedDifference(NamedTuple):
    """Mean of the paired differences a − b, with its bootstrap confidence interval."""

    mean: float
    low: float
    high: float


def _path_sum(cells: NDArray[np.int64], cost_map: NDArray[np.floating], name: str) -> float:
    """Sum a cost map over path cells, in float64."""
    total = float(cost_map[cells[:, 0], cells[:, 1]].sum(dtype=np.float64))
    if not math.isfinite(total):
        msg = f'{name} cost of the path is {total}; the path crosses non-finite costs'
        raise MetricError(msg)
    return total


def surprise_factor(
    path: ArrayLike, expected_cost_map: ArrayLike, actual_cost_map: ArrayLike
) -> Surprise:
    r"""Surprise factor of a path: how far the planner's expected cost is from reality.

    .. math:: S = \frac{|E - A|}{A}, \quad E = \sum_{p \in \text{path}} \hat L(p), \quad
              A = \sum_{p \in \text{path}} L(p)

    with :math:`\hat L` the cost of the predicted class (``expected_cost_map``) and :math:`L`
    the cost of the ground-truth class (``actual_cost_map``) of each cell, whatever map the
    path was planned on. ``path`` holds (row, col) cells, e.g. ``PlanResult.path``.
    """
    cells = np.asarray(path)
    if cells.ndim != 2 or cells.shape[1] != 2 or cells.dtype.kind not in 'iu':
        msg = f'path must be an N×2 integer array of (row, col), got {cells.dtype} {cells.shape}'
        raise MetricError(msg)
    if len(cells) == 0:
        msg = 'path is empty'
        raise MetricError(msg)
    expected_map = np.asarray(expected_cost_map)
    actual_map = np.asarray(actual_cost_map)
    if expected_map.ndim != 2 or expected_map.shape != actual_map.shape:
        msg = (
            'expected and actual cost maps must be 2-D of one shape, got '
            f'{expected_map.shape} and {actual_map.shape}'
        )
        raise MetricError(msg)
    outside = (cells < 0).any(axis=1) | (cells >= expected_map.shape).any(axis=1)
    if outside.any():
        msg = (
            f'path cell {tuple(cells[outside][0].tolist())} is outside the '
            f'{expected_map.shape[0]}×{expected_map.shape[1]} cost maps'
        )
        raise MetricError(msg)
    expected = _path_sum(cells, expected_map, 'expected')
    actual = _path_sum(cells, actual_map, 'actual')
    if actual <= 0:
        msg = f'actual cost of the path is {actual}; the surprise factor needs it > 0'
        raise MetricError(msg)
    return Surprise(expected, actual, abs(expected - actual) / actual)


def _as_sample(values: ArrayLike, name: str) -> NDArray[np.float64]:
    """A non-empty 1-D float64 sample of finite values."""
    sample = np.asarray(values, dtype=np.float64)
    if sample.ndim != 1 or sample.size == 0:
        msg = f'{name} must be a non-empty 1-D sequence, got shape {sample.shape}'
        raise MetricError(msg)
    if not np.isfinite(sample).all():
        msg = f'{name} contains non-finite values'
        raise MetricError(msg)
    return sample


def _check_bootstrap_options(confidence: float, resamples: int) -> None:
    """Reject a confidence outside (0, 1) and a non-positive number of resamples."""
    if not (isinstance(confidence, numbers.Real) and 0 < confidence < 1):
        msg = f'confidence must lie strictly between 0 and 1, got {confidence!r}'
        raise MetricError(msg)
    if not (isinstance(resamples, numbers.Integral) and resamples >= 1):
        msg = f'resamples must be a positive integer, got {resamples!r}'
        raise MetricError(msg)


def _bootstrap_means(
    sample: NDArray[np.float64], resamples: int, seed: int
) -> NDArray[np.float64]:
    """Means of ``resamples`` resamples (with replacement) of the sample."""
    rng = np.random.default_rng(seed)
    batch = max(1, _BATCH_VALUES // sample.size)
    means = [
        sample[rng.integers(0, sample.size, (min(batch, resamples - done), sample.size))].mean(
            axis=1
        )
        for done in range(0, resamples, batch)
    ]
    return np.concatenate(means)


def bootstrap_ci(
    values: ArrayLike, *, confidence: float = 0.95, resamples: int = 10000, seed: int = 0
) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of the mean of ``values``."""
    sample = _as_sample(values, 'values')
    _check_bootstrap_options(confidence, resamples)
    tail = (1 - confidence) / 2
    low, high = np.quantile(_bootstrap_means(sample, resamples, seed), [tail, 1 - tail])
    return float(low), float(high)


def paired_difference(
    a: ArrayLike,
    b: ArrayLike,
    *,
    confidence: float = 0.95,
    resamples: int = 10000,
    seed: int = 0,
) -> PairedDifference:
    """Mean of a − b over paired observations (e.g. one method vs another on the same pairs).

    The interval is the percentile bootstrap of the mean difference: it excludes 0 when the
    difference is significant at the given confidence.
    """
    first = _as_sample(a, 'a')
    second = _as_sample(b, 'b')
    if first.shape != second.shape:
        msg = f'a and b must pair up, got {first.size} and {second.size} values'
        raise MetricError(msg)
    difference = first - second
    low, high = bootstrap_ci(difference, confidence=confidence, resamples=resamples, seed=seed)
    return PairedDifference(float(difference.mean()), low, high)
