"""Summaries of a setting's paths: means, 95% bootstrap intervals, paired comparisons."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from riskaware_nav.evaluation.metrics import (
    bootstrap_ci,
    cluster_bootstrap_ci,
    paired_difference,
    trimmed_mean,
)

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping, Sequence

    from numpy.typing import NDArray

    from riskaware_nav.evaluation.pairs import PathResult
    from riskaware_nav.evaluation.settings import EvaluationConfig, Setting

__all__ = [
    'Comparison',
    'Interval',
    'MethodSummary',
    'PathRecord',
    'compare',
    'summarize',
    'summarize_all',
]


class PathRecord(NamedTuple):
    """A :class:`PathResult` with the frame and setting it belongs to."""

    setting: Setting
    frame_index: int
    stamp_ns: int
    result: PathResult


class Interval(NamedTuple):
    """A point estimate and its 95% confidence interval."""

    mean: float
    low: float
    high: float


class Comparison(NamedTuple):
    """A setting against the deterministic baseline on the pairs both planned.

    ``surprise`` and ``actual_cost``: mean paired differences (this − deterministic) with 95%
    intervals; ``win_rate``: the fraction of pairs where this path is cheaper in reality (ties
    count half).
    """

    surprise: Interval
    actual_cost: Interval
    win_rate: float
    pairs: int


class MethodSummary(NamedTuple):
    """Aggregate of one setting over all pairs of all evaluated frames.

    Means are over the successful paths; the surprise is a mean of per-path ratios. Intervals
    are 95% bootstraps (over frames by default). ``actual_to_optimal``: mean actual cost over
    the mean actual cost of the ground-truth optimal paths of the same pairs. ``signed_error``:
    mean E − A; ``overestimated``/``underestimated``: fractions of paths with E > A / E < A.
    ``inference_ms``: the median over frames of the segmentation time.
    """

    setting: Setting
    frames: int
    paths: int
    failed_paths: int
    mean_expected_cost: float
    mean_actual_cost: float
    actual_cost_ci95: tuple[float, float]
    actual_to_optimal: float
    signed_error: float
    overestimated: float
    underestimated: float
    mean_surprise: float
    ci95: tuple[float, float]
    median_surprise: float
    trimmed_surprise: float
    """The surprise's mean without the 10 % lowest and highest paths (heavy tails)."""
    inference_ms: float
    vs_deterministic: Comparison | None

    @property
    def method(self) -> str:
        """The setting's method."""
        return self.setting.method

    @property
    def risk_weight(self) -> float:
        """The setting's λ."""
        return self.setting.risk_weight

    @property
    def num_samples(self) -> int:
        """The setting's T."""
        return self.setting.num_samples

    @property
    def num_bootstraps(self) -> int:
        """The setting's K."""
        return self.setting.num_bootstraps

    @property
    def samples(self) -> int:
        """Stochastic outputs combined."""
        return self.setting.samples


def _ci(
    values: NDArray[np.float64], frames: NDArray[np.int64], unit: str, seed: int
) -> tuple[float, float]:
    if unit == 'frame':
        return cluster_bootstrap_ci(values, frames, seed=seed)
    return bootstrap_ci(values, seed=seed)


def summarize(
    setting: Setting,
    records: Sequence[PathRecord],
    inference_ms: Sequence[float],
    baseline: Sequence[PathRecord] | None = None,
    optimal: Sequence[PathRecord] | None = None,
    *,
    seed: int = 0,
    ci_unit: str = 'frame',
) -> MethodSummary:
    """Aggregate the records of ``setting``, paired with ``baseline`` and ``optimal`` records.

    ``baseline``: the deterministic setting's records; ``optimal``: the ground truth's.
    """
    ok = [r for r in records if r.result.error is None]
    nan = math.nan
    surprises = np.array([r.result.surprise for r in ok], dtype=np.float64)
    expected = np.array([r.result.expected_cost for r in ok], dtype=np.float64)
    actual = np.array([r.result.actual_cost for r in ok], dtype=np.float64)
    frames = np.array([r.frame_index for r in ok], dtype=np.int64)
    ci95 = actual_ci = (nan, nan)
    if ok:
        ci95 = _ci(surprises, frames, ci_unit, seed)
        actual_ci = _ci(actual, frames, ci_unit, seed)
    return MethodSummary(
        setting=setting,
        frames=len({r.frame_index for r in records}),
        paths=len(records),
        failed_paths=len(records) - len(ok),
        mean_expected_cost=float(expected.mean()) if ok else nan,
        mean_actual_cost=float(actual.mean()) if ok else nan,
        actual_cost_ci95=actual_ci,
        actual_to_optimal=_to_optimal(ok, optimal),
        signed_error=float((expected - actual).mean()) if ok else nan,
        overestimated=float((expected > actual).mean()) if ok else nan,
        underestimated=float((expected < actual).mean()) if ok else nan,
        mean_surprise=float(surprises.mean()) if ok else nan,
        ci95=ci95,
        median_surprise=float(np.median(surprises)) if ok else nan,
        trimmed_surprise=trimmed_mean(surprises) if ok else nan,
        inference_ms=float(np.median(inference_ms)) if len(inference_ms) else nan,
        vs_deterministic=None
        if baseline is None
        else _compare(ok, baseline, seed=seed, ci_unit=ci_unit),
    )


def _by_pair(records: Iterable[PathRecord]) -> dict[tuple[int, int], PathResult]:
    return {(r.frame_index, r.result.pair): r.result for r in records if r.result.error is None}


def _to_optimal(ok: Sequence[PathRecord], optimal: Sequence[PathRecord] | None) -> float:
    if optimal is None:
        return math.nan
    best = _by_pair(optimal)
    paired = [
        (r.result.actual_cost, best[key].actual_cost)
        for r in ok
        if (key := (r.frame_index, r.result.pair)) in best
    ]
    if not paired:
        return math.nan
    ours, theirs = np.array(paired, dtype=np.float64).T
    return float(ours.mean() / theirs.mean())


def _compare(
    ok: Sequence[PathRecord], baseline: Sequence[PathRecord], *, seed: int, ci_unit: str
) -> Comparison | None:
    base = _by_pair(baseline)
    paired = [
        (r.frame_index, r.result, base[key])
        for r in ok
        if (key := (r.frame_index, r.result.pair)) in base
    ]
    if not paired:
        return None
    frames = np.array([f for f, _, _ in paired], dtype=np.int64)
    clusters = frames if ci_unit == 'frame' else None
    intervals = []
    for name in ('surprise', 'actual_cost'):
        ours = np.array([getattr(r, name) for _, r, _ in paired], dtype=np.float64)
        theirs = np.array([getattr(b, name) for _, _, b in paired], dtype=np.float64)
        d = paired_difference(ours, theirs, clusters=clusters, seed=seed)
        intervals.append(Interval(float(d.mean), float(d.low), float(d.high)))
    wins = [
        1.0 if r.actual_cost < b.actual_cost else 0.5 if r.actual_cost == b.actual_cost else 0.0
        for _, r, b in paired
    ]
    return Comparison(intervals[0], intervals[1], float(np.mean(wins)), len(paired))


def compare(
    records: Sequence[PathRecord],
    other: Sequence[PathRecord],
    *,
    seed: int = 0,
    ci_unit: str = 'frame',
) -> Comparison | None:
    """``records`` against ``other`` on the (frame, pair) both planned: paired differences.

    None where no pair is in both.
    """
    ok = [r for r in records if r.result.error is None]
    return _compare(ok, other, seed=seed, ci_unit=ci_unit)


def summarize_all(
    config: EvaluationConfig,
    records: Sequence[PathRecord],
    inference_ms: Mapping[Setting, Sequence[float]],
) -> list[MethodSummary]:
    """Summarise each setting's records, paired with the deterministic and ground-truth ones."""
    by_setting: dict[Setting, list[PathRecord]] = {s: [] for s in config.settings}
    for record in records:
        by_setting[record.setting].append(record)
    baseline = next((s for s in config.settings if s.method == 'deterministic'), None)
    optimal = next((s for s in config.settings if s.method == 'ground_truth'), None)
    return [
        summarize(
            s,
            by_setting[s],
            inference_ms.get(s, ()),
            None if baseline in (None, s) else by_setting[baseline],
            None if optimal is None else by_setting[optimal],
            seed=config.seed,
            ci_unit=config.ci_unit,
        )
        for s in config.settings
    ]
