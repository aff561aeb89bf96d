"""Fused-map evaluation of a flight bag, and the synth-flight / evaluate-flight commands."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from riskaware_nav.cli import main
from riskaware_nav.evaluation import Setting, evaluate_flight
from riskaware_nav.io.bags import LabelledImage, write_bag
from riskaware_nav.report import flight_report_markdown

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
