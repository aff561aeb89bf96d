"""The fused-map experiments over a set of flights: τ and λ chosen on held-out flights.

A :class:`FlightRecipe` makes a small synthetic flight (:mod:`riskaware_nav.synthesis.flight`)
of a seed and a trajectory kind; the bundled ``bags/flight_synth`` is one more scored flight.
Each flight is segmented and projected once (:func:`~riskaware_nav.evaluation.flight.
observe_flight`), then fused and planned under every :data:`VARIANTS` entry:

1. on the held-out flights, every τ of :data:`VIEW_WEIGHTS` (``log_probability``) and λ of
   :data:`RISK_WEIGHTS`: each variant keeps the (τ, λ) whose paths cost least over the
   ground-truth optimum, on average over the held-out flights (ties: the smaller λ, then τ);
2. on the scored flights, each variant at its chosen (τ, λ): per flight the fused accuracy,
   the paths' actual cost over the optimum, the share of underestimated paths and the paired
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
from riskaware_nav.evaluation.flight_paths import References, references, score_paths
from riskaware_nav.evaluation.metrics import paired_difference
from riskaware_nav.evaluation.settings import EvaluationError, Setting
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES
from riskaware_nav.synthesis.flight import (
    freeform,
    lawnmower,
    make_world,
    pinhole,
    write_flight_bag,
)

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
    'FlightRecipe',
    'FlightRow',
    'FlightSetResult',
    'Pooled',
    'Variant',
    'hierarchical_ci',
    'run_flight_set',
]


class FlightRecipe(NamedTuple):
    """A small synthetic flight: a ``world`` m square world (0.2 m cells).

    At the default 80 m the bundled flight's geometry: 35 m altitude, 70° field of view,
    lawnmower legs 22 m apart with a frame every 14 m at 10° pitch, or 12 free-form frames, 18 m
    in from the edge; all scaled with ``world``. ``bag``: an existing flight bag instead.
    """

    name: str
    seed: int
    trajectory: str
    bag: str = ''
    world: float = 80.0
    size: tuple[int, int] = (180, 240)

    def make(self, folder: Path) -> Path:
        """The flight's bag in ``folder`` (made unless it exists), or :attr:`bag`."""
        if self.bag:
            return Path(self.bag)
        path = folder / self.name
        if (path / 'metadata.yaml').exists():
            return path
        world = make_world(self.seed, (self.world, self.world), 0.2)
        k = self.world / 80.0
        if self.trajectory == 'lawnmower':
            waypoints = lawnmower(
                world, altitude=35 * k, spacing=22 * k, step=14 * k, margin=18 * k, pitch=10
            )
        else:
            waypoints = freeform(world, altitude=35 * k, count=12, margin=18 * k, seed=self.seed)
        write_flight_bag(path, world, pinhole(*self.size, 70.0), waypoints, seed=self.seed)
        return path


HELD_OUT = (
    FlightRecipe('lawnmower_11', 11, 'lawnmower'),
    FlightRecipe('freeform_12', 12, 'freeform'),
)
"""The flights τ and λ are chosen on; never scored."""
SCORED = (
    FlightRecipe('bundled_2026', 2026, 'lawnmower', 'bags/flight_synth'),
    FlightRecipe('lawnmower_4242', 4242, 'lawnmower'),
    FlightRecipe('freeform_9001', 9001, 'freeform'),
    FlightRecipe('lawnmower_31', 31, 'lawnmower'),
    FlightRecipe('freeform_32', 32, 'freeform'),
    FlightRecipe('freeform_33', 33, 'freeform'),
)
"""The scored flights: the bundled one and five made by :meth:`FlightRecipe.make`."""
VIEW_WEIGHTS = (0.25, 0.5, 1.0)
"""τ tried on the held-out flights (``log_probability``)."""
RISK_WEIGHTS = (0.0, 0.5, 1.0, 2.0, 4.0, 8.0)
"""λ tried on the held-out flights."""


class Variant(NamedTuple):
    """A fused map to plan on: a rule and what its paths are planned on."""

    name: str
    rule: str
    measure: str


VARIANTS = (
    Variant('latest', 'latest', 'class_cost'),
    Variant('bayesian', 'bayesian', 'class_cost'),
    Variant('log_probability', 'log_probability', 'class_cost'),
    Variant('log_probability E_post[L]', 'log_probability', 'expected_cost'),
    Variant('log_probability calibrated', 'log_probability', 'calibrated'),
)
"""C = L + λ·V̂ (L of the fused class) for each rule; then C = E_post[L] + λ·V̂; then
C = E[L] + λ·std[L] under P(world class | fused class, V̂ bin) fitted on the held-out flights
(:func:`fit_calibration`)."""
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


def _surprises(
    records: Sequence[PathRecord],
    labels: NDArray[np.uint8],
    mean_map: NDArray[np.float32],
    world_labels: NDArray[np.uint8],
    world_cost: NDArray[np.float32],
) -> str:
    """The two (world class → fused class) pairs holding most of the paths' Σ(A − E)."""
    cells = [r.result.path for r in records if r.result.path is not None]
    if not cells:
        return ''
    rows, cols = np.concatenate(cells).T
    excess = (world_cost[rows, cols] - mean_map[rows, cols]).astype(np.float64)
    key = world_labels[rows, cols].astype(np.int64) * 256 + labels[rows, cols]
    kinds, where = np.unique(key, return_inverse=True)
    by_kind = np.bincount(where, weights=excess)
    total = excess.sum()
    if not total > 0:
        return ''
    names = (*AEROSCAPES_CLASSES, *('?',) * (256 - len(AEROSCAPES_CLASSES)))
    return ', '.join(
        f'{names[kinds[k] // 256]}→{names[kinds[k] % 256]} {100 * by_kind[k] / total:.0f} %'
        for k in np.argsort(by_kind)[::-1][:2]
    )


class Pooled(NamedTuple):
    """A variant over the scored flights: means over flights, 95 % CIs (two-level bootstrap)."""

    variant: str
    accuracy_gain: tuple[float, float, float]
    """Fused accuracy − latest's, per flight: mean, low, high (a bootstrap over flights)."""
    frame_gain: tuple[float, float, float]
    """Fused accuracy − the projected per-frame accuracy, the same way."""
    to_optimal: tuple[float, float, float]
    underestimated: tuple[float, float, float]
    delta: tuple[float, float, float]


class FlightSetResult(NamedTuple):
    """The held-out choices, per-flight rows, pooled rows and the warnings (fewer pairs)."""

    setting: Setting
    choices: dict[str, tuple[float, float, float]]
    """Per variant: τ, λ and the held-out mean actual ÷ optimum it reached."""
    search: list[tuple[str, float, float, float]]
    """Every held-out try: variant, τ, λ, mean actual ÷ optimum."""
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
    """A flight's views fused under one rule and τ, and its pairs' optimal paths."""

    observed: FlightViews
    fused: FusedMap
    reference: References


def _fuse(observed: FlightViews, rule: str, tau: float, pairs: int, seed: int) -> _Fused:
    fused, _ = fuse_views(observed, rule, tau)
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
    held_out: Sequence[FlightViews], pairs: int, seed: int
) -> tuple[
    dict[str, tuple[float, float, float]],
    list[tuple[str, float, float, float]],
    dict[float, NDArray[np.float64]],
]:
    """Per variant the (τ, λ) of least mean actual ÷ optimum over the held-out flights.

    Also returns the calibration tables fitted on the held-out flights, per τ.
    """
    choices, search, tables = {}, [], {}
    fused: dict[tuple[str, float], list[_Fused]] = {}
    for variant in VARIANTS:
        taus = VIEW_WEIGHTS if variant.rule == 'log_probability' else (1.0,)
        tries = []
        for tau in taus:
            if (variant.rule, tau) not in fused:
                fused[variant.rule, tau] = [
                    _fuse(o, variant.rule, tau, pairs, seed) for o in held_out
                ]
            items = fused[variant.rule, tau]
            if variant.measure == 'calibrated' and tau not in tables:
                tables[tau] = fit_calibration(
                    [(i.fused, i.observed.flight.world_labels) for i in items],
                    len(items[0].fused.class_costs),
                )
            for risk_weight in RISK_WEIGHTS:
                ratios = []
                for item in items:
                    records, _ = _plans(variant, item, risk_weight, tables.get(tau))
                    found = _to_optimal(records, item.reference.optimal)
                    ratios.append(float(np.mean(found)) if found else math.nan)
                score = float(np.mean(ratios))
                search.append((variant.name, tau, risk_weight, score))
                tries.append((score if math.isfinite(score) else math.inf, risk_weight, tau))
        score, risk_weight, tau = min(tries)
        choices[variant.name] = (tau, risk_weight, score)
    return choices, search, tables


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
    ok, n = labelled_accuracy(fused.labels, observed.flight.world_labels)
    nan = math.nan
    row = FlightRow(
        name,
        variant.name,
        observed.frame_accuracy,
        observed.projected_frame_accuracy,
        ok / max(n, 1),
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
        _surprises(
            records,
            fused.labels,
            mean_map,
            observed.flight.world_labels,
            observed.world_cost,
        ),
    )
    return row, ratios, [float(e < a) for e, a in zip(expected, actual, strict=True)], deltas


def run_flight_set(
    segmenter: Segmenter | None,
    setting: Setting,
    folder: Path,
    *,
    held_out: Sequence[FlightRecipe] = HELD_OUT,
    scored: Sequence[FlightRecipe] = SCORED,
    pairs: int = 20,
    seed: int = 0,
    progress: Callable[[str], None] = lambda _: None,
) -> FlightSetResult:
    """Choose τ and λ on ``held_out``, score every variant on ``scored`` (bags in ``folder``)."""
    if not (scored and held_out):
        msg = f'{len(held_out)} held-out and {len(scored)} scored flights: one of each is needed'
        raise EvaluationError(msg)
    observed_held = []
    for recipe in held_out:
        progress(f'held-out flight {recipe.name}')
        observed_held.append(observe_flight(recipe.make(folder), segmenter, setting))
    progress('choosing τ and λ on the held-out flights')
    choices, search, tables = _choose(observed_held, pairs, seed)
    rows, warnings = [], []
    per_path: dict[str, tuple[list[list[float]], ...]] = {
        v.name: ([], [], [], []) for v in VARIANTS
    }
    truth = Setting('ground_truth', 0.0, 0, 0)
    for recipe in scored:
        progress(f'scored flight {recipe.name}')
        bag = recipe.make(folder)
        observed = observe_flight(bag, segmenter, setting)
        fused: dict[tuple[str, float], _Fused] = {}
        baseline: list[PathRecord] = []
        for variant in (*VARIANTS, FRAMES_TRUTH):
            if variant is FRAMES_TRUTH:
                item, tau, risk_weight = (
                    _fuse(observe_flight(bag, None, truth), 'latest', 1.0, pairs, seed),
                    1.0,
                    0.0,
                )
            else:
                tau, risk_weight, _ = choices[variant.name]
                if (variant.rule, tau) not in fused:
                    fused[variant.rule, tau] = _fuse(observed, variant.rule, tau, pairs, seed)
                item = fused[variant.rule, tau]
            planned = _plans(variant, item, risk_weight, tables.get(tau))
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
                    (ratios, under, deltas, [row.accuracy, row.projected_frame_accuracy]),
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
            hierarchical_ci(ratio_groups, seed=seed),
            hierarchical_ci(under_groups, seed=seed),
            hierarchical_ci(delta_groups, seed=seed),
        )
        for name, (ratio_groups, under_groups, delta_groups, accuracy) in per_path.items()
    ]
    return FlightSetResult(setting, choices, search, rows, pooled, warnings, pairs, seed)
