"""The experiments command: the paper's settings, the per-bag reports and the summary."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from riskaware_nav.cli.experiments import in_domain_bag
from riskaware_nav.evaluation import (
    BOOTSTRAPS,
    RISK_WEIGHTS,
    SAMPLES,
    EvaluationConfig,
    Setting,
    choose_risk_weights,
    experiment_settings,
    pooled_summaries,
    split_summaries,
)
from riskaware_nav.io.bags import check_bag, read_frames, write_bag
from riskaware_nav.perception.loading import load_segmenter
from riskaware_nav.report.experiments import run_experiments
from test_evaluation import checkpoints, cli, scene  # noqa: F401 - checkpoints is a fixture


def test_the_settings_cover_every_table_and_figure_of_the_paper() -> None:
    chosen = set(experiment_settings())
    table_one = {
        Setting('ground_truth', 0.0, 0, 0),
        Setting('deterministic', 0.0, 0, 0),
        Setting('dropout', 8.0, 5, 0),
        Setting('bootstrap', 8.0, 0, 5),
    }
    assert table_one <= chosen
    assert {Setting('dropout', w, 5, 0) for w in RISK_WEIGHTS} <= chosen
    assert {Setting('bootstrap', w, 0, 5) for w in RISK_WEIGHTS} <= chosen
    assert {Setting('bootstrap', 8.0, 0, k) for k in BOOTSTRAPS} <= chosen
    assert {Setting('dropout', 8.0, t, 0) for t in SAMPLES} <= chosen
    assert {Setting('max_prob', w, 0, 0, 'max_prob') for w in RISK_WEIGHTS} <= chosen
    for base in (Setting('dropout', 8.0, 5, 0), Setting('bootstrap', 8.0, 0, 5)):
        controls = {base._replace(method=c, base=base.method) for c in ('placebo', 'oracle')}
        assert controls | {base._replace(risk_weight=0.0)} <= chosen  # κ = 0 too
    assert RISK_WEIGHTS[0] == 0 and RISK_WEIGHTS[-1] == 20
    for method, t, k in (('deterministic', 0, 0), ('dropout', 5, 0), ('bootstrap', 0, 5)):
        risk = {Setting(method, 0.0, t, k, 'expected_cost'), Setting(method, 1.0, t, k, 'cvar')}
        assert risk <= chosen
    assert len(chosen) == len(experiment_settings())


def test_the_settings_use_only_the_bootstrap_members_there_are() -> None:
    few = experiment_settings(max_bootstraps=3)
    assert max(s.num_bootstraps for s in few) == 3
    assert not any(s.method in ('bootstrap', 'combined') for s in experiment_settings(0))


def test_experiments_write_each_bags_report_and_the_summary(
    tmp_path: Path,
    checkpoints: list[Path],  # noqa: F811
) -> None:
    torch.set_num_threads(1)
    bags = []
    for name, seed in (('in_domain', 0), ('shifted', 10)):
        bags.append(tmp_path / name)
        write_bag(bags[-1], [scene(seed + k, 24, 32) for k in range(4)])
    segmenter = load_segmenter(checkpoints, 'cpu')
    config = EvaluationConfig(
        settings=experiment_settings(segmenter.num_bootstrap_models), pairs=2
    )
    out = tmp_path / 'out'
    evaluations = run_experiments(bags, segmenter, out, config, progress=False, in_domain=2)
    assert [e.frames.evaluated for e in evaluations] == [4, 4]
    twice = pooled_summaries([evaluations[0], evaluations[0]])  # two bags' worth of frames
    for pooled, single in zip(twice, evaluations[0].summaries, strict=True):
        assert (pooled.setting, pooled.paths, pooled.frames) == (
            single.setting,
            2 * single.paths,
            2 * single.frames,
        )
        assert pooled.mean_actual_cost == pytest.approx(single.mean_actual_cost)
        assert pooled.median_surprise == pytest.approx(single.median_surprise)
    choices = choose_risk_weights(evaluations[0])
    assert [c.setting.method for c in choices] == ['max_prob', 'dropout', 'bootstrap']
    validation = split_summaries(evaluations[0], validation=True)
    for choice in choices:
        costs = choice.validation_actual_cost
        assert set(costs) == set(RISK_WEIGHTS)
        assert costs[choice.setting.risk_weight] == min(costs.values())
        chosen = next(s for s in validation if s.setting == choice.setting)
        assert chosen.mean_actual_cost == min(costs.values())
        assert chosen.frames == 2  # frames 0 and 2
    for bag in bags:
        report = json.loads((out / bag.name / 'report.json').read_text())
        assert len(report['results']) == len(config.settings)
        assert (out / bag.name / 'surprise_vs_risk_weight.png').is_file()
        assert (out / bag.name / 'runtime_vs_samples.png').is_file()
    summary = (out / 'report.md').read_text()
    for heading in (
        '## Headline: are the risk-aware paths cheaper, and less surprising?',
        '## λ chosen on a validation split (`in_domain`, even frames) by actual cost',
        '| `shifted` (all) | dropout λ=',
        '## Table I: `in_domain`',
        '## In-domain bags, each and pooled (`in_domain`, `shifted`)',
        '| dropout λ=8 T=5 | **pooled** | ',
        '| deterministic λ=1 cvar | `shifted` | ',
        '## Table I: `shifted`',
        '## Table II: surprise vs the number of bootstraps K (λ = 8)',
        '## Table III: surprise vs the number of dropout passes T (λ = 8)',
        '| paper, Kentland | 0.776 | 0.704 | 0.761 | 0.771 | 0.790 |',
        '- wall time of the whole run: ',
        '- platform:',
        '![qualitative](in_domain/qualitative.png)',
        '- bootstrap members: 2',
    ):
        assert heading in summary


def test_experiments_cli_errors_are_one_line_and_exit_status_2(tmp_path: Path) -> None:
    result = cli('experiments', '--out', tmp_path / 'out', '--bags', tmp_path / 'none')
    assert result.returncode == 2
    assert result.stderr.count('\n') == 1 and 'Traceback' not in result.stderr
    assert 'does not exist' in result.stderr


@pytest.mark.parametrize('bag', ['aeroscapes_synth_val', 'mild_shift_synth', 'shifted_synth'])
def test_the_bundled_bags_hold_the_papers_frame_counts_all_usable(bag: str) -> None:
    path = Path(__file__).resolve().parents[1] / 'bags' / bag
    counts = {'aeroscapes_synth_val': 20, 'mild_shift_synth': 20, 'shifted_synth': 16}
    assert check_bag(path) == counts[bag]
    frames = list(read_frames(path))
    assert [f.skip_reason for f in frames] == [None] * len(frames)
    assert {f.image.shape for f in frames} == {(180, 240, 3)}


def test_the_mild_shift_keeps_the_scenes_and_labels_and_changes_the_pixels() -> None:
    bags = Path(__file__).resolve().parents[1] / 'bags'
    source = list(read_frames(bags / 'aeroscapes_synth_val'))
    shifted = list(read_frames(bags / 'mild_shift_synth'))
    assert [f.stamp_ns for f in shifted] == [f.stamp_ns for f in source]
    for a, b in zip(source, shifted, strict=True):
        assert a.labels is not None and b.labels is not None
        assert a.image is not None and b.image is not None
        np.testing.assert_array_equal(a.labels, b.labels)
        difference = np.abs(a.image.astype(int) - b.image.astype(int)).mean()
        assert 5 < difference < 60
        assert np.corrcoef(a.image.ravel(), b.image.ravel())[0, 1] > 0.6  # the same scene


def test_an_in_domain_bag_of_another_seed_is_made_as_the_bundled_one(tmp_path: Path) -> None:
    bag = in_domain_bag(9001, tmp_path, frames=2)
    assert bag.name == 'aeroscapes_synth_seed9001'
    check_bag(bag)
    frames = list(read_frames(bag))
    assert len(frames) == 2
    assert frames[0].image.shape == (180, 240, 3) and frames[0].labels.shape == (180, 240)
    assert in_domain_bag(9001, tmp_path, frames=2) == bag  # reused, not rewritten
