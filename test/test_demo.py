"""The README's demo command (scripts/demo.sh, run by `make demo`), on a reduced setting."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_demo_replays_the_bundled_bag_through_the_graph_and_prints_table_one(
    tmp_path: Path,
) -> None:
    env = dict(os.environ, DEMO_OUT=str(tmp_path), DEMO_PAIRS='2')
    result = subprocess.run(
        ['scripts/demo.sh'], cwd=REPO, env=env, capture_output=True, text=True, timeout=900
    )
    assert result.returncode == 0, result.stdout + result.stderr
    for column in ('Ground Truth', 'Deterministic', 'Dropout', 'Bootstraps', 'Surprise factor'):
        assert column in result.stdout
    report = json.loads((tmp_path / 'report.json').read_text())
    frames = report['frames']
    assert frames['total'] == frames['evaluated'] + len(frames['skipped']) == 20
    assert frames['evaluated'] == 20
    assert {r['method'] for r in report['results']} == {
        'ground_truth',
        'deterministic',
        'max_prob',
        'dropout',
        'bootstrap',
        'placebo',
        'constant',
        'oracle',
    }
    assert len(report['perception']) == 4
    assert 'Traceback' not in result.stderr
