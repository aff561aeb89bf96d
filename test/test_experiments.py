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
    VALIDATION_WEIGHTS,
    Choice,
    EvaluationConfig,
    Goal,
    Setting,
    experiment_settings,
    families,
    pooled_summaries,
    scored_settings,
    validation_settings,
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
        risk = {
            Setting(method, 0.0, t, k, 'expected_cost'),
            Setting(method, 1.0, t, k, 'cvar', cvar_alpha=0.1),
        }
        assert risk <= chosen
    assert len(chosen) == len(experiment_settings())


def test_the_settings_use_only_the_bootstrap_members_there_are() -> None:
    few = experiment_settings(max_bootstraps=3)
    assert max(s.num_bootstraps for s in few) == 3
    assert not any(s.method in ('bootstrap', 'combined') for s in experiment_settings(0))


def test_the_validation_sweep_and_the_goal_rule() -> None:
    swept = families(5)
    assert list(swept) == [
        'max_prob',
        'dropout',
        'bootstrap',
        'combined',
        'cvar deterministic',
        'cvar dropout',
        'cvar bootstrap',
    ]
    assert set(VALIDATION_WEIGHTS) <= set(RISK_WEIGHTS)  # chosen λ: in the scored λ sweep too
    assert {s.cvar_alpha for s in swept['cvar dropout']} == {0.05, 0.1, 0.25, 0.5}
    assert 'bootstrap' not in families(0) and 'cvar bootstrap' not in families(0)
    assert validation_settings(5)[0] == Setting('deterministic', 0.0, 0, 0)
    dropout = Setting('dropout', 12.0, 5, 0)
    tail = Setting('dropout', 2.0, 5, 0, 'cvar', cvar_alpha=0.25)
    chosen = [Choice('dropout', dropout, ()), Choice('cvar dropout', tail, ())]
    scored = scored_settings([Setting('deterministic', 0.0, 0, 0)], chosen)
    assert scored[1:] == (dropout, dropout._replace(method='placebo', base='dropout'), tail)
    s = Setting('bootstrap', 8.0, 0, 5)
    assert Goal(s, 400.0, 150.0, beats_max_prob=True, mild_gain=True).reached
    assert not Goal(s, 250.0, 150.0, beats_max_prob=True, mild_gain=True).reached  # < 2×
    assert Goal(s, 10.0, -50.0, beats_max_prob=True, mild_gain=True).reached  # placebo hurts
    assert not Goal(s, 400.0, 150.0, beats_max_prob=False, mild_gain=True).reached
    assert not Goal(s, 400.0, 150.0, beats_max_prob=True, mild_gain=None).reached


def test_experiments_write_each_bags_report_and_the_summary(
    tmp_path: Path,
    checkpoints: list[Path],  # noqa: F811
) -> None:
    torch.set_num_threads(1)
    bags = []
    for name, seed in (('in_domain', 0), ('mild', 20), ('shifted', 10)):
        bags.append(tmp_path / name)
        write_bag(bags[-1], [scene(seed + k, 24, 32) for k in range(4)])
    validation = tmp_path / 'validation'
    write_bag(validation, [scene(30 + k, 24, 32) for k in range(2)])
    segmenter = load_segmenter(checkpoints, 'cpu')
    config = EvaluationConfig(
        settings=experiment_settings(segmenter.num_bootstrap_models), pairs=2
    )
    out = tmp_path / 'out'
    evaluations = run_experiments(
        bags, segmenter, out, config, progress=False, in_domain=1, validation=validation
    )
    assert [e.frames.evaluated for e in evaluations] == [4, 4, 4]
    twice = pooled_summaries([evaluations[0], evaluations[0]])  # two bags' worth of frames
    for pooled, single in zip(twice, evaluations[0].summaries, strict=True):
        assert (pooled.setting, pooled.paths, pooled.frames) == (
            single.setting,
            2 * single.paths,
            2 * single.frames,
        )
        assert pooled.mean_actual_cost == pytest.approx(single.mean_actual_cost)
        assert pooled.median_surprise == pytest.approx(single.median_surprise)
    answer = json.loads((out / 'report.json').read_text())
    swept = families(segmenter.num_bootstrap_models)
    assert [c['family'] for c in answer['validation_choices']] == list(swept)
    scored = set(evaluations[0].config.settings)
    for choice in answer['validation_choices']:  # the cheapest member, scored on every bag
        costs = [m['mean_actual_cost'] for m in choice['validation_actual_cost']]
        assert len(costs) == len(swept[choice['family']])
        best = next(
            m for m in choice['validation_actual_cost'] if m['mean_actual_cost'] == min(costs)
        )
        assert choice['risk_weight'] == best['risk_weight']
        assert any(s.label() == choice['setting'] for s in scored)
    assert [d['domain'] for d in answer['domains']] == ['in-domain (pooled)', 'mild', 'shifted']
    for domain in answer['domains']:
        costs = [c['mean_actual_cost'] for c in domain['candidates']]
        assert costs == sorted(costs) and domain['choice'] == domain['candidates'][0]['setting']
        dropout = next(c for c in domain['candidates'] if c['setting'].startswith('dropout λ='))
        assert dropout['vs_max_prob']['pairs'] == 8  # 4 frames × 2 pairs, paired
    assert {g['setting'] for g in answer['goal']} >= {'dropout λ=0 T=5 expected_cost'}
    for bag in bags:
        report = json.loads((out / bag.name / 'report.json').read_text())
        assert len(report['results']) == len(evaluations[0].config.settings)
        assert (out / bag.name / 'surprise_vs_risk_weight.png').is_file()
        assert (out / bag.name / 'runtime_vs_samples.png').is_file()
    summary = (out / 'report.md').read_text()
    for heading in (
        '## Headline: are the risk-aware paths cheaper, and less surprising?',
        '## The answer: which cost map to choose, per domain, by actual cost',
        '### in-domain (pooled) (`in_domain`)',
        '### mild (`mild`)',
        "## Issue 25's goal",
        '## λ and α chosen on validation frames only (`validation`)',
        '| cvar dropout | dropout λ=',
        '## Table I: `in_domain`',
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


def test_the_pooled_rows_of_several_in_domain_bags(
    tmp_path: Path,
    checkpoints: list[Path],  # noqa: F811
) -> None:
    torch.set_num_threads(1)
    bags = []
    for name, seed in (('in_domain', 0), ('other_seed', 40)):
        bags.append(tmp_path / name)
        write_bag(bags[-1], [scene(seed + k, 24, 32) for k in range(2)])
    segmenter = load_segmenter(checkpoints, 'cpu')
    table = (Setting('deterministic', 0.0, 0, 0), Setting('dropout', 8.0, 5, 0))
    config = EvaluationConfig(settings=table, pairs=2)
    run_experiments(bags, segmenter, tmp_path / 'out', config, progress=False, in_domain=2)
    summary = (tmp_path / 'out' / 'report.md').read_text()
    assert '## In-domain bags, each and pooled (`in_domain`, `other_seed`)' in summary
    assert '| dropout λ=8 T=5 | **pooled** | ' in summary


def test_experiments_cli_errors_are_one_line_and_exit_status_2(tmp_path: Path) -> None:
    result = cli('experiments', '--out', tmp_path / 'out', '--bags', tmp_path / 'none')
    assert result.returncode == 2
    assert result.stderr.count('\n') == 1 and 'Traceback' not in result.stderr
    assert 'does not exist' in result.stderr
    overlap = cli('experiments', '--out', tmp_path / 'out', '--validation-seed', '9001')
    assert overlap.returncode == 2 and overlap.stderr.count('\n') == 1
    assert '--validation-seed 9001 is an in-domain seed too' in overlap.stderr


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
