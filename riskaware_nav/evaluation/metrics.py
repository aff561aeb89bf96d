"""The paper's surprise factor, bootstrap confidence intervals and perception-quality metrics.

Confidence intervals resample independent units: paths (:func:`bootstrap_ci`) or, by default in
the evaluation, frames with all their paths (:func:`cluster_bootstrap_ci`), since the paths of one
frame share one segmentation. :func:`auroc` and :class:`Calibration` (ECE) score pixel-level
uncertainty.
"""

from __future__ import annotations

import math
import numbers
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = [
    'SURPRISE_DEFINITIONS',
    'Calibration',
    'MetricError',
    'PairedDifference',
    'Surprise',
    'auroc',
    'bootstrap_ci',
    'cluster_bootstrap_ci',
    'paired_difference',
    'surprise_factor',
    'surprise_value',
    'trimmed_mean',
]

SURPRISE_DEFINITIONS = ('actual', 'expected', 'log')
"""Surprise of a path with expected cost E and actual cost A: ``actual`` |E − A| / A (the
paper's, the default), ``expected`` |E − A| / E, ``log`` |log(E / A)| (symmetric in E and A)."""

TRIM = 0.1
"""The share of paths :func:`trimmed_mean` cuts from each tail of the surprise."""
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


def surprise_value(expected: float, actual: float, definition: str = 'actual') -> float:
    """The surprise of expected cost E against actual cost A (see :data:`SURPRISE_DEFINITIONS`)."""
    if definition not in SURPRISE_DEFINITIONS:
        msg = f'unknown surprise definition {definition!r} (choose from {SURPRISE_DEFINITIONS})'
        raise MetricError(msg)
    if actual <= 0 or (definition != 'actual' and expected <= 0):
        msg = f'the surprise ({definition}) needs positive costs, got E={expected}, A={actual}'
        raise MetricError(msg)
    if definition == 'actual':
        return abs(expected - actual) / actual
    if definition == 'expected':
        return abs(expected - actual) / expected
    return abs(math.log(expected / actual))


def surprise_factor(
    path: ArrayLike,
    expected_cost_map: ArrayLike,
    actual_cost_map: ArrayLike,
    definition: str = 'actual',
) -> Surprise:
    r"""Surprise factor of a path: how far the planner's expected cost is from reality.

    .. math:: S = \frac{|E - A|}{A}, \quad E = \sum_{p \in \text{path}} \hat L(p), \quad
              A = \sum_{p \in \text{path}} L(p)

    with :math:`\hat L` the cost of the predicted class (``expected_cost_map``) and :math:`L`
    the cost of the ground-truth class (``actual_cost_map``) of each cell, whatever map the
    path was planned on. ``path`` holds (row, col) cells, e.g. ``PlanResult.path``.
    ``definition``: one of :data:`SURPRISE_DEFINITIONS` (default the paper's, above).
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
    return Surprise(expected, actual, surprise_value(expected, actual, definition))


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


def trimmed_mean(values: ArrayLike, proportion: float = TRIM) -> float:
    """The mean of ``values`` without the ``proportion`` lowest and highest of them.

    floor(proportion·n) values are cut from each end (scipy's ``trim_mean``); 0 is the mean.
    """
    if not 0 <= proportion < 0.5:
        msg = f'proportion must be in [0, 0.5), got {proportion}'
        raise MetricError(msg)
    sample = np.sort(_as_sample(values, 'values'))
    cut = int(proportion * sample.size)
    return float(sample[cut : sample.size - cut].mean())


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


def cluster_bootstrap_ci(
    values: ArrayLike,
    clusters: ArrayLike,
    *,
    confidence: float = 0.95,
    resamples: int = 10000,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``values``, resampling whole clusters.

    ``clusters[i]`` names the cluster (e.g. the frame) of ``values[i]``; each resample draws
    as many clusters as there are, with replacement, and takes the mean of all their values.
    """
    sample = _as_sample(values, 'values')
    groups = np.asarray(clusters)
    if groups.shape != sample.shape:
        msg = f'values and clusters must pair up, got {sample.size} and {groups.size}'
        raise MetricError(msg)
    _check_bootstrap_options(confidence, resamples)
    _, inverse = np.unique(groups, return_inverse=True)
    sums = np.bincount(inverse, weights=sample)
    counts = np.bincount(inverse).astype(np.float64)
    rng = np.random.default_rng(seed)
    n = sums.size
    batch = max(1, _BATCH_VALUES // n)
    means = []
    for done in range(0, resamples, batch):
        chosen = rng.integers(0, n, (min(batch, resamples - done), n))
        means.append(sums[chosen].sum(axis=1) / counts[chosen].sum(axis=1))
    tail = (1 - confidence) / 2
    low, high = np.quantile(np.concatenate(means), [tail, 1 - tail])
    return float(low), float(high)


def paired_difference(
    a: ArrayLike,
    b: ArrayLike,
    *,
    clusters: ArrayLike | None = None,
    confidence: float = 0.95,
    resamples: int = 10000,
    seed: int = 0,
) -> PairedDifference:
    """Mean of a − b over paired observations (e.g. one method vs another on the same pairs).

    The interval is the percentile bootstrap of the mean difference: it excludes 0 when the
    difference is significant at the given confidence. With ``clusters`` (one per pair, e.g.
    the frame) whole clusters are resampled (:func:`cluster_bootstrap_ci`).
    """
    first = _as_sample(a, 'a')
    second = _as_sample(b, 'b')
    if first.shape != second.shape:
        msg = f'a and b must pair up, got {first.size} and {second.size} values'
        raise MetricError(msg)
    difference = first - second
    if clusters is None:
        low, high = bootstrap_ci(difference, confidence=confidence, resamples=resamples, seed=seed)
    else:
        low, high = cluster_bootstrap_ci(
            difference, clusters, confidence=confidence, resamples=resamples, seed=seed
        )
    return PairedDifference(float(difference.mean()), low, high)


def auroc(scores: ArrayLike, positives: ArrayLike) -> float:
    """Area under the ROC curve of ``scores`` for detecting ``positives`` (ties count half).

    The probability that a random positive scores above a random negative (Mann–Whitney U
    over the positive and negative counts); NaN when either class is empty.
    """
    values = np.asarray(scores, dtype=np.float64).ravel()
    flags = np.asarray(positives, dtype=bool).ravel()
    if values.shape != flags.shape:
        msg = f'scores and positives must pair up, got {values.size} and {flags.size}'
        raise MetricError(msg)
    if not np.isfinite(values).all():
        msg = 'scores contain non-finite values'
        raise MetricError(msg)
    n_pos = int(flags.sum())
    n_neg = flags.size - n_pos
    if n_pos == 0 or n_neg == 0:
        return math.nan
    order = np.argsort(values, kind='stable')
    _, first, counts = np.unique(values[order], return_index=True, return_counts=True)
    ranks = np.repeat(first + (counts + 1) / 2, counts)  # 1-based, ties share their mean rank
    u = float(ranks[flags[order]].sum()) - n_pos * (n_pos + 1) / 2
    return u / (n_pos * n_neg)


class Calibration:
    """Reliability of top-class probabilities in equal-width bins; :attr:`ece` the ECE.

    Bin b holds the confidences in (b/B, (b+1)/B] (0 goes to the first bin). ECE = Σ_b
    (n_b / N)·|accuracy_b − mean confidence_b|. Pixels are added frame by frame (:meth:`add`).
    """

    def __init__(self, bins: int = 15) -> None:
        if bins < 1:
            msg = f'bins must be ≥ 1, got {bins}'
            raise MetricError(msg)
        self.bins = bins
        self.counts = np.zeros(bins, dtype=np.int64)
        self._confidence = np.zeros(bins, dtype=np.float64)
        self._correct = np.zeros(bins, dtype=np.float64)

    def add(self, confidence: ArrayLike, correct: ArrayLike) -> None:
        """Add pixels: their top-class probability in [0, 1] and whether the class was right."""
        conf = np.asarray(confidence, dtype=np.float64).ravel()
        right = np.asarray(correct, dtype=bool).ravel()
        if conf.shape != right.shape:
            msg = f'confidence and correct must pair up, got {conf.size} and {right.size}'
            raise MetricError(msg)
        if not ((conf >= 0) & (conf <= 1)).all():
            msg = 'confidences must lie in [0, 1]'
            raise MetricError(msg)
        index = np.clip(np.ceil(conf * self.bins).astype(np.int64) - 1, 0, self.bins - 1)
        self.counts += np.bincount(index, minlength=self.bins)
        self._confidence += np.bincount(index, weights=conf, minlength=self.bins)
        self._correct += np.bincount(index, weights=right, minlength=self.bins)

    @property
    def confidence(self) -> NDArray[np.float64]:
        """Mean confidence per bin (NaN for an empty bin)."""
        with np.errstate(invalid='ignore', divide='ignore'):
            return self._confidence / self.counts

    @property
    def accuracy(self) -> NDArray[np.float64]:
        """Fraction correct per bin (NaN for an empty bin)."""
        with np.errstate(invalid='ignore', divide='ignore'):
            return self._correct / self.counts

    @property
    def ece(self) -> float:
        """Expected calibration error (NaN before any pixel was added)."""
        total = int(self.counts.sum())
        if total == 0:
            return math.nan
        return float(np.abs(self._correct - self._confidence).sum() / total)
