"""The fused-map experiments over a set of flights: τ and λ chosen on held-out flights.

A :class:`~riskaware_nav.evaluation.flight_recipes.FlightRecipe` makes a small synthetic
flight (:mod:`riskaware_nav.synthesis.flight`) of a seed and a trajectory kind; the bundled
``bags/flight_synth`` is one more scored flight.
Each flight is segmented and projected once (:func:`~riskaware_nav.evaluation.flight.
observe_flight`), then fused and planned under every :data:`VARIANTS` entry:

1. on the held-out flights: a variant that tries ``view_geometry`` off and on keeps the one of
   higher mean fused accuracy (over the flights and every τ; ties: off); then every τ of
   :data:`VIEW_WEIGHTS` (``log_probability``) and λ of :data:`RISK_WEIGHTS`: each variant keeps
   the (τ, λ) whose paths cost least over the ground-truth optimum, on average over the
   held-out flights (ties: the smaller λ, then τ);
2. on the scored flights, each variant at its choice: per flight the fused accuracy (beside
   the per-frame accuracy, each view of a cell counted, and each covered cell once), the
   paths' actual cost over the optimum, the share of underestimated paths and the paired
   difference to ``latest``; pooled, the mean over flights with a 95 % CI of a two-level
   bootstrap (flights, then paths within a flight).

``frames_truth`` fuses the frames' own ground-truth labels (``latest``): what projection and
resampling alone cost the paths.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from riskaware_nav.evaluation.flight import (
    FlightViews,
    fuse_views,
    labelled_accuracy,
    observe_flight,
    planning_maps,
)
from riskaware_nav.evaluation.flight_calibration import calibrated_planning, fit_calibration
from riskaware_nav.evaluation.flight_paths import (
    References,
    path_surprises,
    references,
    score_paths,
)
from riskaware_nav.evaluation.flight_recipes import HELD_OUT, SCORED, FlightRecipe
from riskaware_nav.evaluation.flight_strata import Stratum, by_views, cell_frame_accuracy
from riskaware_nav.evaluation.metrics import paired_difference
from riskaware_nav.evaluation.settings import EvaluationError, Setting

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from numpy.typing import NDArray

    from riskaware_nav.evaluation.summaries import PathRecord
    from riskaware_nav.maps.fusion import FusedMap
    from riskaware_nav.perception.sampler import Segmenter

__all__ = [
    'HELD_OUT',
    'RISK_WEIGHTS',
    'SCORED',
    'VARIANTS',
    'VIEW_WEIGHTS',
    'Choice',
    'FlightRecipe',
    'FlightRow',
    'FlightSetResult',
    'Pooled',
    'Variant',
    'hierarchical_ci',
    'run_flight_set',
]


VIEW_WEIGHTS = (0.25, 0.5, 1.0)
"""τ tried on the held-out flights (``log_probability``)."""
RISK_WEIGHTS = (0.0, 0.5, 1.0, 2.0, 4.0, 8.0)
"""λ tried on the held-out flights."""


class Variant(NamedTuple):
    """A fused map to plan on: a rule, what its paths are planned on, the view_geometry tried.

    ``view_geometry``: the settings of :class:`~riskaware_nav.maps.fusion.FusedMap`'s
    ``view_geometry`` tried on the held-out flights (``log_probability``): the one of higher
    mean held-out fused accuracy is kept.
    """

    name: str
    rule: str
    measure: str
    view_geometry: tuple[bool, ...] = (False,)


VARIANTS = (
    Variant('latest', 'latest', 'class_cost'),
    Variant('bayesian', 'bayesian', 'class_cost'),
    Variant('log_probability', 'log_probability', 'class_cost'),
    Variant('log_probability E_post[L]', 'log_probability', 'expected_cost'),
    Variant('log_probability calibrated', 'log_probability', 'calibrated'),
    Variant('log_probability view_geometry', 'log_probability', 'class_cost', (False, True)),
    Variant(
        'log_probability E_post[L] view_geometry',
        'log_probability',
        'expected_cost',
        (False, True),
    ),
)
"""C = L + λ·V̂ (L of the fused class) for each rule; then C = E_post[L] + λ·V̂; then
C = E[L] + λ·std[L] under P(world class | fused class, V̂ bin) fitted on the held-out flights
(:func:`fit_calibration`); then the first two with ``view_geometry`` off or on, as the
held-out flights' fused accuracy says."""
FRAMES_TRUTH = Variant('frames_truth', 'latest', 'class_cost')
"""The frames' own ground-truth labels fused, planned at λ = 0: projection's loss alone."""


class FlightRow(NamedTuple):
    """One variant on one scored flight.

    ``to_optimal``: the mean over paths of actual cost ÷ the ground-truth optimal path's
    (whole world); ``to_covered``: ÷ the optimal path inside the covered cells;
    ``path_bias``: Σ(E − A)/ΣA along the paths; ``map_bias``: the same over every covered
    cell (the map's own bias, before the planner chooses cells); ``delta``: the mean paired
    actual-cost difference to ``latest``.
    """

    flight: str
    variant: str
    frame_accuracy: float
    projected_frame_accuracy: float
    cell_frame_accuracy: float
    """The projected per-frame accuracy with each covered cell once (its views' mean): the
    per-frame baseline over the cells the fused accuracy counts, weighted as it weighs them."""
    accuracy: float
    coverage: float
    pairs: int
    requested_pairs: int
    failed: int
    actual: float
    expected: float
    to_optimal: float
    to_covered: float
    underestimated: float
    path_bias: float
    map_bias: float
    delta: float
    delta_low: float
    delta_high: float
    surprises: str
    """Where the paths' actual cost exceeds the expected: the two largest shares of the net
    Σ(A − E) over path cells, by world class → fused class (e.g. ``Car→Road 65 %``; above
    100 % where other path cells are overestimated; empty where the paths overestimate)."""
    by_views: list[Stratum]
    """Per-frame and fused accuracy by the views of a cell (:func:`by_views`)."""


class Pooled(NamedTuple):
    """A variant over the scored flights: means over flights, 95 % CIs (two-level bootstrap)."""

    variant: str
    accuracy_gain: tuple[float, float, float]
    """Fused accuracy − latest's, per flight: mean, low, high (a bootstrap over flights)."""
    frame_gain: tuple[float, float, float]
    """Fused accuracy − the projected per-frame accuracy, the same way."""
    cell_frame_gain: tuple[float, float, float]
    """Fused accuracy − the per-frame accuracy with each covered cell once, the same way."""
    to_optimal: tuple[float, float, float]
    underestimated: tuple[float, float, float]
    delta: tuple[float, float, float]


class Choice(NamedTuple):
    """A variant's choice on the held-out flights.

    τ, λ, the mean actual ÷ optimum they reached there, and view_geometry.
    """

    view_weight: float
    risk_weight: float
    score: float
    view_geometry: bool


class FlightSetResult(NamedTuple):
    """The held-out choices, per-flight rows, pooled rows and the warnings (fewer pairs)."""

    setting: Setting
    choices: dict[str, Choice]
    search: list[tuple[str, float, float, float]]
    """Every held-out try: variant, τ, λ, mean actual ÷ optimum (at its chosen view_geometry)."""
    geometry_search: list[tuple[str, bool, float]]
    """Every view_geometry tried on the held-out flights: variant, setting, mean fused accuracy."""
    rows: list[FlightRow]
    pooled: list[Pooled]
    warnings: list[str]
    pairs: int
    seed: int


def hierarchical_ci(
    groups: Sequence[Sequence[float]],
    statistic: Callable[[list[np.ndarray]], float] | None = None,
    *,
    resamples: int = 2000,
    seed: int = 0,
) -> tuple[float, float, float]:
    """A statistic of grouped values and its 95 % two-level bootstrap interval.

    Each resample draws the groups (flights) with replacement, then each drawn group's values
    (paths) with replacement. The default statistic is the mean over groups of each group's
    mean (each flight counts once, whatever its number of paths).
    """
    arrays = [np.asarray(g, np.float64) for g in groups if len(g)]
    if not arrays:
        return math.nan, math.nan, math.nan
    stat = statistic or (lambda gs: float(np.mean([g.mean() for g in gs])))
    rng = np.random.default_rng([seed, 47])
    draws = []
    for _ in range(resamples):
        chosen = rng.integers(0, len(arrays), len(arrays))
        draws.append(
            stat([arrays[i][rng.integers(0, arrays[i].size, arrays[i].size)] for i in chosen])
        )
    low, high = np.quantile(draws, [0.025, 0.975])
    return stat(arrays), float(low), float(high)


class _Fused(NamedTuple):
    """A flight's views fused under one rule, τ and view_geometry, and its pairs' optimal paths."""

    observed: FlightViews
    fused: FusedMap
    reference: References

    def accuracy(self) -> float:
        """The fused labels' accuracy against the world, over the covered labelled cells."""
        ok, n = labelled_accuracy(self.fused.labels, self.observed.flight.world_labels)
        return ok / max(n, 1)


def _fuse(
    observed: FlightViews, rule: str, tau: float, geometry: bool, pairs: int, seed: int
) -> _Fused:
    fused, _ = fuse_views(observed, rule, tau, view_geometry=geometry)
    return _Fused(observed, fused, references(observed, pairs=pairs, seed=seed))


def _plans(
    variant: Variant, item: _Fused, risk_weight: float, table: NDArray[np.float64] | None
) -> tuple[list[PathRecord], NDArray[np.float32]]:
    """The variant's paths on one fused flight at λ, and the mean cost map they expect."""
    if variant.measure == 'calibrated':
        assert table is not None
        planning = calibrated_planning(item.fused, table, risk_weight)
    else:
        planning = planning_maps(item.fused, risk_weight, variant.measure)
    setting = item.observed.setting._replace(risk_weight=risk_weight)
    records = score_paths(item.observed, item.reference, setting, planning, keep_paths=True)
    return records, planning[1]


def _to_optimal(records: Sequence[PathRecord], optimal: Sequence[PathRecord]) -> list[float]:
    """Per pair found by both: actual cost ÷ the optimal path's."""
    best = _ok(optimal)
    return [a / best[p][1] for p, (_, a) in _ok(records).items() if p in best and best[p][1] > 0]


def _choose(
    held_out: Sequence[FlightViews], variants: Sequence[Variant], pairs: int, seed: int
) -> tuple[
    dict[str, Choice],
    list[tuple[str, float, float, float]],
    list[tuple[str, bool, float]],
    dict[tuple[float, bool], NDArray[np.float64]],
]:
    """Per variant its view_geometry (held-out fused accuracy), then (τ, λ) (actual ÷ optimum).

    Also returns the calibration tables fitted on the held-out flights, per τ and view_geometry.
    """
    choices, search, geometry_search, tables = {}, [], [], {}
    fused: dict[tuple[str, float, bool], list[_Fused]] = {}

    def fused_at(rule: str, tau: float, geometry: bool) -> list[_Fused]:
        if (rule, tau, geometry) not in fused:
            fused[rule, tau, geometry] = [
                _fuse(o, rule, tau, geometry, pairs, seed) for o in held_out
            ]
        return fused[rule, tau, geometry]

    for variant in variants:
        taus = VIEW_WEIGHTS if variant.rule == 'log_probability' else (1.0,)
        geometry = variant.view_geometry[0]
        if len(variant.view_geometry) > 1:
            accuracies = []
            for setting in variant.view_geometry:
                items = [i for tau in taus for i in fused_at(variant.rule, tau, setting)]
                accuracy = float(np.mean([i.accuracy() for i in items]))
                geometry_search.append((variant.name, setting, accuracy))
                accuracies.append((-accuracy, setting))
            geometry = min(accuracies)[1]  # ties: off
        tries = []
        for tau in taus:
            items = fused_at(variant.rule, tau, geometry)
            if variant.measure == 'calibrated' and (tau, geometry) not in tables:
                tables[tau, geometry] = fit_calibration(
                    [(i.fused, i.observed.flight.world_labels) for i in items],
                    len(items[0].fused.class_costs),
                )
            for risk_weight in RISK_WEIGHTS:
                ratios = []
                for item in items:
                    table = tables.get((tau, geometry))
                    records, _ = _plans(variant, item, risk_weight, table)
                    found = _to_optimal(records, item.reference.optimal)
                    ratios.append(float(np.mean(found)) if found else math.nan)
                score = float(np.mean(ratios))
                search.append((variant.name, tau, risk_weight, score))
                tries.append((score if math.isfinite(score) else math.inf, risk_weight, tau))
        score, risk_weight, tau = min(tries)
        choices[variant.name] = Choice(tau, risk_weight, score, geometry)
    return choices, search, geometry_search, tables


def _ok(records: Sequence[PathRecord]) -> dict[int, tuple[float, float]]:
    """Pair → (expected, actual) of the paths found."""
    return {
        r.result.pair: (r.result.expected_cost, r.result.actual_cost)
        for r in records
        if r.result.error is None
    }


def _row(
    name: str,
    variant: Variant,
    item: _Fused,
    planned: tuple[list[PathRecord], NDArray[np.float32]],
    baseline: Sequence[PathRecord],
    requested: int,
    seed: int,
) -> tuple[FlightRow, list[float], list[float], list[float]]:
    """A flight's row, and its per-path actual ÷ optimum, underestimation and Δ vs latest."""
    observed, fused, reference = item
    records, mean_map = planned
    mine, base = _ok(records), _ok(baseline)
    pairs = sorted(mine)
    expected = np.array([mine[p][0] for p in pairs])
    actual = np.array([mine[p][1] for p in pairs])
    ratios = _to_optimal(records, reference.optimal)
    to_covered = _to_optimal(records, reference.covered)
    both = [p for p in pairs if p in base]
    deltas = [mine[p][1] - base[p][1] for p in both]
    delta = (
        paired_difference([mine[p][1] for p in both], [base[p][1] for p in both], seed=seed)
        if variant.name != 'latest' and len(both) > 1
        else None
    )
    known = fused.known()
    world = observed.world_cost[known].astype(np.float64)
    nan = math.nan
    row = FlightRow(
        name,
        variant.name,
        observed.frame_accuracy,
        observed.projected_frame_accuracy,
        cell_frame_accuracy(observed),
        item.accuracy(),
        fused.coverage(),
        len(reference.pairs),
        requested,
        len(records) - len(mine),
        float(actual.mean()) if pairs else nan,
        float(expected.mean()) if pairs else nan,
        float(np.mean(ratios)) if ratios else nan,
        float(np.mean(to_covered)) if to_covered else nan,
        float((expected < actual).mean()) if pairs else nan,
        float((expected - actual).sum() / actual.sum()) if pairs else nan,
        float((mean_map[known].astype(np.float64) - world).sum() / world.sum()),
        delta.mean if delta else nan,
        delta.low if delta else nan,
        delta.high if delta else nan,
        path_surprises(
            records,
            fused.labels,
            mean_map,
            observed.flight.world_labels,
            observed.world_cost,
        ),
        by_views(observed, fused.labels),
    )
    return row, ratios, [float(e < a) for e, a in zip(expected, actual, strict=True)], deltas


def run_flight_set(
    segmenter: Segmenter | None,
    setting: Setting,
    folder: Path,
    *,
    held_out: Sequence[FlightRecipe] = HELD_OUT,
    scored: Sequence[FlightRecipe] = SCORED,
    variants: Sequence[Variant] = VARIANTS,
    pairs: int = 20,
    seed: int = 0,
    progress: Callable[[str], None] = lambda _: None,
) -> FlightSetResult:
    """Choose τ and λ on ``held_out``, score every variant on ``scored`` (bags in ``folder``).

    ``variants``: :data:`VARIANTS` or some of them, ``latest`` (the baseline) among them.
    """
    if not (scored and held_out):
        msg = f'{len(held_out)} held-out and {len(scored)} scored flights: one of each is needed'
        raise EvaluationError(msg)
    if 'latest' not in [v.name for v in variants]:
        msg = f'the variants {", ".join(v.name for v in variants)} lack the baseline, latest'
        raise EvaluationError(msg)
    observed_held = []
    for recipe in held_out:
        progress(f'held-out flight {recipe.name}')
        observed_held.append(observe_flight(recipe.make(folder), segmenter, setting))
    progress('choosing τ and λ on the held-out flights')
    choices, search, geometry_search, tables = _choose(observed_held, variants, pairs, seed)
    # What view_geometry alone changes: a variant that tried it, at its τ and λ, flipped.
    flipped = {
        f'{v.name}, flipped': (v, c._replace(view_geometry=not c.view_geometry))
        for v, c in ((v, choices[v.name]) for v in variants)
        if len(v.view_geometry) > 1
    }
    scoring = [*variants, *(v._replace(name=name) for name, (v, _) in flipped.items())]
    settings = {**choices, **{name: choice for name, (_, choice) in flipped.items()}}
    rows, warnings = [], []
    per_path: dict[str, tuple[list[list[float]], ...]] = {
        v.name: ([], [], [], []) for v in scoring
    }
    truth = Setting('ground_truth', 0.0, 0, 0)
    for recipe in scored:
        progress(f'scored flight {recipe.name}')
        bag = recipe.make(folder)
        observed = observe_flight(bag, segmenter, setting)
        fused: dict[tuple[str, float, bool], _Fused] = {}
        baseline: list[PathRecord] = []
        for variant in (*scoring, FRAMES_TRUTH):
            if variant is FRAMES_TRUTH:
                truth_views = observe_flight(bag, None, truth)
                item, tau, risk_weight, geometry = (
                    _fuse(truth_views, 'latest', 1.0, False, pairs, seed),
                    1.0,
                    0.0,
                    False,
                )
            else:
                tau, risk_weight, _, geometry = settings[variant.name]
                key = (variant.rule, tau, geometry)
                if key not in fused:
                    fused[key] = _fuse(observed, variant.rule, *key[1:], pairs, seed)
                item = fused[key]
            planned = _plans(variant, item, risk_weight, tables.get((tau, geometry)))
            if variant.name == 'latest':
                baseline = planned[0]
            row, ratios, under, deltas = _row(
                recipe.name, variant, item, planned, baseline, pairs, seed
            )
            rows.append(row)
            if variant.name == 'latest' and row.pairs < pairs:
                warnings.append(
                    f'{recipe.name}: only {row.pairs} of {pairs} pairs '
                    f'{item.reference.distance:.0f} cells apart on its covered ground'
                )
            if variant.name in per_path:
                for group, values in zip(
                    per_path[variant.name],
                    (
                        ratios,
                        under,
                        deltas,
                        [row.accuracy, row.projected_frame_accuracy, row.cell_frame_accuracy],
                    ),
                    strict=True,
                ):
                    group.append(values)
    latest_accuracy = per_path['latest'][3]
    pooled = [
        Pooled(
            name,
            hierarchical_ci(
                [[a[0] - b[0]] for a, b in zip(accuracy, latest_accuracy, strict=True)], seed=seed
            ),
            hierarchical_ci([[a[0] - a[1]] for a in accuracy], seed=seed),
            hierarchical_ci([[a[0] - a[2]] for a in accuracy], seed=seed),
            hierarchical_ci(ratio_groups, seed=seed),
            hierarchical_ci(under_groups, seed=seed),
            hierarchical_ci(delta_groups, seed=seed),
        )
        for name, (ratio_groups, under_groups, delta_groups, accuracy) in per_path.items()
    ]
    return FlightSetResult(
        setting, choices, search, geometry_search, rows, pooled, warnings, pairs, seed
    )
