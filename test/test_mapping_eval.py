"""Fused-map evaluation of a flight bag, and the synth-flight / evaluate-flight commands."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from riskaware_nav.cli import main
from riskaware_nav.evaluation import Setting, evaluate_flight
from riskaware_nav.evaluation.flight import (
    FlightViews,
    fuse_views,
    labelled_accuracy,
    observe_flight,
)
from riskaware_nav.evaluation.flight_set import (
    RISK_WEIGHTS,
    VARIANTS,
    VIEW_WEIGHTS,
    FlightRecipe,
    Variant,
    hierarchical_ci,
    run_flight_set,
)
from riskaware_nav.evaluation.settings import EvaluationError
from riskaware_nav.io.bags import LabelledImage, write_bag
from riskaware_nav.maps.fusion import FusedMap, FusionError
from riskaware_nav.maps.grid import MapGeometry
from riskaware_nav.report import flight_report_markdown
from riskaware_nav.report.flight_set import flight_set_json, flight_set_markdown
from test_fusion import posterior_frame

FLIGHT = [
    '--world', '40x40', '--resolution', '0.25', '--altitude', '20', '--size', '48x64',
    '--spacing', '14', '--step', '10', '--margin', '12', '--pitch', '10',
]  # fmt: skip


@pytest.fixture(scope='module')
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp('flight') / 'bag'
    assert main(['synth-flight', '--out', str(out), *FLIGHT]) == 0
    return out


def test_fusing_the_ground_truth_frames_reproduces_the_world(bag: Path) -> None:
    evaluation = evaluate_flight(bag, None, Setting('ground_truth', 0.0, 0, 0), pairs=5)
    assert evaluation.frames.total == evaluation.frames.evaluated == 4
    assert evaluation.frame_accuracy == 1.0
    for result in evaluation.results:
        # 0.6 m frame pixels resampled onto 0.25 m cells: only resampling at edges is lost
        assert result.accuracy > 0.93, result
        assert 0.8 < result.coverage < 0.9
        assert result.summary.paths == 5 and result.summary.failed_paths == 0
        assert result.summary.mean_surprise < 0.25  # small objects lost at 0.6 m per pixel
    assert evaluation.min_distance > 100  # cells: longer than any frame's footprint
    text = flight_report_markdown(evaluation)
    assert '| Fused pixel accuracy |' in text and 'bayesian' in text


def test_evaluate_flight_writes_the_per_frame_report_files(bag: Path, tmp_path: Path) -> None:
    out = tmp_path / 'report'
    args = ['evaluate-flight', str(bag), '--out', str(out), '--method', 'ground_truth']
    assert main([*args, '--pairs', '4', '--seed', '3']) == 0
    evaluation = evaluate_flight(bag, None, Setting('ground_truth', 0.0, 0, 0), pairs=4, seed=3)
    for name in (
        'report.json',
        'report.md',
        'paths.csv',
        'fused_maps.png',
        'fused_uncertainty.png',
    ):
        assert (out / name).stat().st_size > 0, name
    data = json.loads((out / 'report.json').read_text())
    assert data['frames'] == {'total': 4, 'evaluated': 4, 'skipped': []}
    assert data['frame_accuracy'] == evaluation.frame_accuracy
    assert data['settings']['method'] == 'ground_truth' and data['settings']['pairs'] == 4
    assert data['settings']['seed'] == 3
    by_rule = {r['rule']: r for r in data['results']}
    assert list(by_rule) == [r.rule for r in evaluation.results]
    for result in evaluation.results:
        got, s = by_rule[result.rule], result.summary
        assert got['fused_pixel_accuracy'] == result.accuracy
        assert got['coverage'] == result.coverage
        assert got['paths'] == 4 and got['failed_paths'] == s.failed_paths == 0
        for key, value in (
            ('mean_expected_cost', s.mean_expected_cost),
            ('mean_actual_cost', s.mean_actual_cost),
            ('mean_surprise', s.mean_surprise),
            ('median_surprise', s.median_surprise),
            ('actual_to_optimal', s.actual_to_optimal),
        ):
            assert got[key] == pytest.approx(value), key
        assert got['ci95'] == pytest.approx(list(s.ci95))
        assert got['actual_to_optimal'] >= 1.0 - 1e-9  # never cheaper than the optimal path
        assert (got['vs_latest'] is None) == (result.rule == 'latest')
    with (out / 'paths.csv').open() as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 4 * len(evaluation.results)
    for result in evaluation.results:
        mine = [r for r in rows if r['rule'] == result.rule]
        actual = np.mean([float(r['actual_cost']) for r in mine])
        assert actual == pytest.approx(by_rule[result.rule]['mean_actual_cost'])
    text = (out / 'report.md').read_text()
    assert '| Fused pixel accuracy |' in text and '![fused_maps](fused_maps.png)' in text
    assert 'Δ surprise vs latest' in text


def test_a_bag_without_poses_is_refused_in_one_line(tmp_path: Path, capsys) -> None:

    plain = tmp_path / 'plain'
    write_bag(plain, [LabelledImage(np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4), np.uint8))])
    assert (
        main(
            [
                'evaluate-flight',
                str(plain),
                '--out',
                str(tmp_path / 'r'),
                '--method',
                'ground_truth',
            ]
        )
        == 2
    )
    assert 'not a flight bag' in capsys.readouterr().err


def test_fewer_pairs_than_asked_are_counted_and_warned_about(
    bag: Path, tmp_path: Path, capsys
) -> None:
    truth = Setting('ground_truth', 0.0, 0, 0)
    evaluation = evaluate_flight(bag, None, truth, pairs=6, min_distance=180)
    assert evaluation.requested_pairs == 6 and 0 < evaluation.pairs < 6
    args = ['evaluate-flight', str(bag), '--out', str(tmp_path / 'r'), '--method', 'ground_truth']
    assert main([*args, '--pairs', '6', '--min-distance', '180']) == 0
    assert f'warning: only {evaluation.pairs} of 6 pairs are 180 cells apart' in (
        capsys.readouterr().err
    )
    assert main([*args, '--min-distance', 'nan']) == 2
    assert 'a distance must be a finite number of cells' in capsys.readouterr().err


def test_the_expected_cost_is_the_posterior_mean_of_the_class_cost() -> None:
    area = MapGeometry(4, 4, 1.0, 0.0, 0.0)
    fused = FusedMap(area, 'log_probability', np.array([20.0, 5.0], np.float32))
    fused.fuse(*posterior_frame([51, 204]))  # p = 0.2, 0.8 over the 2 × 2 corner
    expected = fused.expected_cost()
    assert expected[0, 0] == pytest.approx(0.2 * 20 + 0.8 * 5, rel=1e-5)
    assert fused.class_cost[0, 0] == 5.0  # the argmax's cost: below the posterior mean
    assert np.isnan(expected[3, 3]) and np.isposinf(fused.cost(0.0, expected=True)[3, 3])
    planned = fused.cost(2.0, expected=True)[0, 0]
    assert planned == pytest.approx(expected[0, 0] + 2 * fused.uncertainty[0, 0], rel=1e-5)
    with pytest.raises(FusionError, match='latest rule keeps no class posterior'):
        FusedMap(area, 'latest', np.array([20.0, 5.0], np.float32)).expected_cost()


def test_the_hierarchical_interval_resamples_whole_flights() -> None:
    apart = hierarchical_ci([[0.0] * 50, [10.0] * 5], seed=1)
    assert apart[0] == pytest.approx(5.0)  # each flight counts once, whatever its paths
    assert apart[1] <= 0.5 and apart[2] >= 9.5  # two flights that disagree: no certainty
    alike = hierarchical_ci([[4.0, 6.0] * 10, [4.0, 6.0] * 10], seed=1)
    assert alike[0] == pytest.approx(5.0) and 4.4 < alike[1] < alike[2] < 5.6


def _log_probability_accuracy(observed: FlightViews, tau: float) -> dict[bool, float]:
    """The accuracy of a flight fused under log_probability at τ, view_geometry off and on."""
    accuracy = {}
    for geometry in (False, True):
        fused, _ = fuse_views(observed, 'log_probability', tau, view_geometry=geometry)
        ok, n = labelled_accuracy(fused.labels, observed.flight.world_labels)
        accuracy[geometry] = ok / n
    return accuracy


def test_the_flight_set_chooses_on_held_out_flights_and_scores_the_others(
    tmp_path: Path,
) -> None:
    small = {'world': 40.0, 'size': (48, 64)}
    result = run_flight_set(
        None,
        Setting('ground_truth', 0.0, 0, 0),
        tmp_path,
        held_out=[FlightRecipe('held', 5, 'lawnmower', **small)],
        scored=[
            FlightRecipe('a', 6, 'lawnmower', **small),
            FlightRecipe('b', 7, 'freeform', **small),
        ],
        pairs=3,
    )
    assert all((tmp_path / name / 'metadata.yaml').exists() for name in ('held', 'a', 'b'))
    assert set(result.choices) == {v.name for v in VARIANTS}
    for name, (tau, risk_weight, score, _) in result.choices.items():
        assert risk_weight in RISK_WEIGHTS and tau in VIEW_WEIGHTS and score >= 1.0 - 1e-9
        tried = [r for v, _, _, r in result.search if v == name]
        assert score == min(tried)
    # view_geometry: chosen by held-out fused accuracy where a variant tries it, off elsewhere
    geometry = {v.name: v.view_geometry for v in VARIANTS}
    for name, choice in result.choices.items():
        accuracy = {g: a for v, g, a in result.geometry_search if v == name}
        assert set(accuracy) == ({False, True} if len(geometry[name]) > 1 else set())
        assert choice.view_geometry == (bool(accuracy) and accuracy[True] > accuracy[False])
        if accuracy:  # weighting the views changes the fused labels somewhere
            assert accuracy[True] != accuracy[False]
    flipped = [f'{v.name}, flipped' for v in VARIANTS if len(v.view_geometry) > 1]
    scored = [*(v.name for v in VARIANTS), *flipped]
    assert [(r.flight, r.variant) for r in result.rows] == [
        (f, v) for f in 'ab' for v in [*scored, 'frames_truth']
    ]
    for row in result.rows:
        assert row.accuracy > 0.9, row
        shares = [s.share for s in row.by_views]
        assert sum(shares) == pytest.approx(1.0) and row.by_views[0].views == 1
        cells = sum(s.share * s.frame_accuracy for s in row.by_views if s.share)
        assert cells == pytest.approx(row.cell_frame_accuracy, abs=0.01)
        fused = sum(s.share * s.accuracy for s in row.by_views if s.share)
        assert fused == pytest.approx(row.accuracy, abs=0.01)
        if row.variant == 'latest':  # a cell one frame saw holds that frame's label
            assert row.by_views[0].accuracy == row.by_views[0].frame_accuracy
        warned = any(w.startswith(f'{row.flight}:') for w in result.warnings)
        assert (row.pairs < row.requested_pairs) == warned
        assert row.to_optimal >= 1.0 - 1e-9  # never cheaper than the optimum
        assert row.to_covered <= row.to_optimal + 1e-9  # the covered optimum costs more
    assert [p.variant for p in result.pooled] == scored
    latest = next(p for p in result.pooled if p.variant == 'latest')
    assert latest.delta[0] == 0.0 and latest.accuracy_gain[0] == 0.0
    data = flight_set_json(result)
    assert data['chosen_on_held_out']['latest']['risk_weight'] == result.choices['latest'][1]
    assert len(data['flights']) == len(result.rows)
    assert '| a | log_probability E_post[L] |' in flight_set_markdown(result)
    # the scored rows are fused with the view_geometry chosen on the held-out flight
    observed = observe_flight(tmp_path / 'a', None, Setting('ground_truth', 0.0, 0, 0))
    for name in ('log_probability', 'log_probability view_geometry'):
        choice = result.choices[name]
        row = next(r for r in result.rows if (r.flight, r.variant) == ('a', name))
        accuracy = _log_probability_accuracy(observed, choice.view_weight)
        assert accuracy[False] != accuracy[True]
        assert row.accuracy == accuracy[choice.view_geometry]
    flip = next(r for r in result.rows if (r.flight, r.variant) == ('a', flipped[0]))
    assert flip.accuracy == accuracy[not choice.view_geometry]  # the same τ, the other way


def test_the_flight_set_fuses_the_scored_flights_with_view_geometry_where_asked(
    tmp_path: Path,
) -> None:
    small = {'world': 40.0, 'size': (48, 64)}
    truth = Setting('ground_truth', 0.0, 0, 0)
    recipes = {
        'held_out': [FlightRecipe('held', 5, 'lawnmower', **small)],
        'scored': [FlightRecipe('a', 6, 'lawnmower', **small)],
    }
    weighted = Variant('weighted', 'log_probability', 'class_cost', (True,))
    result = run_flight_set(None, truth, tmp_path, **recipes, variants=[VARIANTS[0], weighted])
    choice = result.choices['weighted']
    assert choice.view_geometry and result.geometry_search == []  # one setting: nothing to try
    observed = observe_flight(tmp_path / 'a', None, truth)
    accuracy = _log_probability_accuracy(observed, choice.view_weight)
    row = next(r for r in result.rows if r.variant == 'weighted')
    assert row.accuracy == accuracy[True] != accuracy[False]
    with pytest.raises(EvaluationError, match='lack the baseline, latest'):
        run_flight_set(None, truth, tmp_path, **recipes, variants=[weighted])
