"""Fused-map evaluation of a flight bag, and the synth-flight / evaluate-flight commands."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from riskaware_nav.bags import LabelledImage, write_bag
from riskaware_nav.cli import main
from riskaware_nav.evaluation import Setting
from riskaware_nav.mapping_eval import evaluate_flight, flight_report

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
    text = flight_report(evaluation)
    assert '| Fused pixel accuracy |' in text and 'bayesian' in text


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
