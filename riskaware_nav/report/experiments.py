"""The experiments' reports: each bag's full report and the summary beside the paper's figures.

:func:`run_experiments` evaluates the settings of
:func:`~riskaware_nav.evaluation.experiments.experiment_settings` on every bag and writes each
bag's report in its own folder and a summary ``report.md``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from typing import TYPE_CHECKING

from riskaware_nav.evaluation import (
    BOOTSTRAPS,
    CVAR_ALPHA,
    PAPER_RISK_WEIGHT,
    PAPER_TABLE_1,
    PAPER_TABLE_2,
    PAPER_TABLE_3,
    RISK_WEIGHTS,
    SAMPLES,
    VALIDATION_PAIRS,
    Setting,
    answer,
    choose,
    evaluate_bag,
    pooled_summaries,
    scored_settings,
    validation_settings,
)
from riskaware_nav.report import (
    TITLES,
    controls_table,
    headline,
    perception_table,
    summary_table,
    title,
    write_report,
)
from riskaware_nav.report.answer import answer_json, answer_markdown, validation_markdown

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence
    from pathlib import Path

    from riskaware_nav.evaluation import Choice, Evaluation, EvaluationConfig, MethodSummary
    from riskaware_nav.perception.sampler import Segmenter

__all__ = ['run_experiments', 'summary_markdown']


def run_experiments(
    bags: Sequence[Path],
    segmenter: Segmenter,
    out_dir: Path,
    config: EvaluationConfig,
    *,
    progress: bool | None = None,
    in_domain: int = 1,
    validation: Path | None = None,
) -> list[Evaluation]:
    """Evaluate ``config`` on every bag, write each report and the summary; return them.

    ``in_domain``: the first bags are of one domain (e.g. scenes of different seeds); with more
    than one the summary has their per-bag and pooled rows. ``validation``: a bag no table
    scores; λ and α are chosen on it (:mod:`riskaware_nav.evaluation.validation`), the chosen
    settings are added to ``config`` and the summary (``report.md``, ``report.json``) answers
    which cost map to choose per domain.
    """
    started = time.perf_counter()
    chosen: tuple[Evaluation, list[Choice]] | None = None
    if validation is not None:
        members = segmenter.num_bootstrap_models
        sweep = dataclasses.replace(
            config, settings=validation_settings(members), pairs=VALIDATION_PAIRS
        )
        swept = evaluate_bag(validation, segmenter, sweep, progress=progress)
        chosen = (swept, choose(swept, members))
        config = dataclasses.replace(config, settings=scored_settings(config.settings, chosen[1]))
    evaluations = []
    written = {}
    for bag in bags:
        evaluation = evaluate_bag(bag, segmenter, config, progress=progress)
        written[bag.name] = write_report(evaluation, out_dir / bag.name)
        evaluations.append(evaluation)
    elapsed = time.perf_counter() - started
    text = summary_markdown(evaluations, written, elapsed, in_domain=in_domain, validation=chosen)
    (out_dir / 'report.md').write_text(text)
    if chosen is not None:
        domains, goals = answer(evaluations, chosen[1], in_domain=in_domain)
        data = {
            'validation_bag': str(validation),
            'bags': [str(b) for b in bags],
            'in_domain': in_domain,
            'wall_time_s': elapsed,
            'load_average': list(os.getloadavg()),
            **answer_json(chosen[1], domains, goals),
        }
        (out_dir / 'report.json').write_text(json.dumps(data, indent=1, allow_nan=False) + '\n')
    return evaluations


def _at(summaries: Sequence[MethodSummary], setting: Setting) -> MethodSummary | None:
    return next((s for s in summaries if s.setting == setting), None)


def summary_markdown(
    evaluations: Sequence[Evaluation],
    plots: Mapping[str, Sequence[Path]],
    elapsed_s: float | None = None,
    *,
    in_domain: int = 1,
    validation: tuple[Evaluation, Sequence[Choice]] | None = None,
) -> str:
    """Return the summary report: each table beside the paper's, the controls, the answer.

    ``in_domain``: how many of the first bags are pooled (:func:`_pooled_section`).
    ``validation``: the validation sweep and its choices: the answer per domain is stated.
    ``plots``: the files of each bag's report, by bag name (the plots are linked).
    ``elapsed_s``: the wall time of the whole run, stated with the machine.
    """
    unlabelled = sorted({e.config.effective_unlabelled_cost for e in evaluations})
    pairs = sorted({e.config.pairs for e in evaluations})
    lines = [
        "# The paper's Results section on the bundled bags",
        '',
        'Each bag has its full report (every setting, per-path CSV, plots) in its own folder. '
        'Actual cost A = Σ ground-truth class cost along the planned path, expected E = Σ L(p); '
        'surprise = mean over paths of |E − A| / A. '
        f'{", ".join(map(str, pairs))} start/goal pairs per frame, the same for every setting; '
        "95% CIs are cluster bootstraps over frames (a frame's pairs share one segmentation); "
        'Δ = paired difference to the deterministic baseline on the same pairs; win rate = '
        'share of pairs whose path is cheaper in reality than the deterministic one. '
        'Over- and underestimates of the path cost count alike in the surprise, so any added '
        'penalty that raises E on paths that underestimate lowers it: read the actual cost and '
        'the controls first.',
        '',
        'Unlabelled (255) ground-truth pixels cost '
        + ', '.join(f'{c:g}' for c in unlabelled)
        + " (a documented choice: Background's cost by default).",
        '',
        '## Headline: are the risk-aware paths cheaper, and less surprising?',
        '',
        'The paper (20 Aeroscapes images): surprise deterministic 0.591 → dropout 0.484, '
        'bootstraps 0.427 ("18% less risky"); it reports no actual costs.',
        '',
    ]
    for evaluation in evaluations:
        deterministic = _at(evaluation.summaries, Setting('deterministic', 0.0, 0, 0))
        lines.append(f'- `{evaluation.bag.name}` ({evaluation.frames.evaluated} frames):')
        if deterministic is not None:
            lines += [
                _headline_line(summary, deterministic)
                for summary in headline(evaluation)
                if summary.method not in ('ground_truth', 'deterministic')
            ]
    lines.append('')
    if validation is not None and evaluations:
        swept, choices = validation
        domains, goals = answer(evaluations, choices, in_domain=in_domain)
        lines += answer_markdown(domains, goals)
        lines += validation_markdown(swept, choices)
    if in_domain > 1:
        lines += _pooled_section(evaluations[:in_domain])
    for evaluation in evaluations:
        name = evaluation.bag.name
        lines += [f'## Table I: `{name}`', '', summary_table(evaluation), '']
        controls = controls_table(evaluation)
        if controls:
            lines += [
                f"Controls, `{name}` (placebo: V̂ of the next frame; constant: the frame's "
                'mean V̂; oracle: V̂ = |L − L_gt|; κ = 0: the averaged labels, no risk term):',
                '',
                controls,
            ]
        if evaluation.perception:
            lines += [f'Perception quality, `{name}`:', '', perception_table(evaluation), '']
    paper_t1 = PAPER_TABLE_1
    lines += [
        "The paper's Table I (Aeroscapes): "
        + ', '.join(f'{TITLES[m]} {v:.3f}' for m, v in paper_t1.items())
        + '.',
        '',
    ]
    lines += _sweep_section(
        evaluations,
        'Table II: surprise vs the number of bootstraps K (λ = 8)',
        'K',
        [Setting('bootstrap', PAPER_RISK_WEIGHT, 0, k) for k in BOOTSTRAPS],
        PAPER_TABLE_2,
    )
    lines += _sweep_section(
        evaluations,
        'Table III: surprise vs the number of dropout passes T (λ = 8)',
        'T',
        [Setting('dropout', PAPER_RISK_WEIGHT, t, 0) for t in SAMPLES],
        PAPER_TABLE_3,
    )
    lines += ['## Surprise and actual cost vs λ (T = K = 5) and runtime', '']
    for evaluation in evaluations:
        name = evaluation.bag.name
        shown = plots.get(name, ())
        lines += [f'`{name}`:', '']
        lines += [f'![{p.stem}]({name}/{p.name})' for p in shown if p.suffix == '.png']
        lines.append('')
        lines += _lambda_rows(evaluation)
    if evaluations:
        lines += ['## Machine and models', '']
        if elapsed_s is not None:
            lines.append(f'- wall time of the whole run: {elapsed_s / 60:.1f} min')
        lines += [f'- {key}: {value}' for key, value in evaluations[0].machine.items()]
        lines += [f'- {key}: {value}' for key, value in evaluations[0].models.items()]
    return '\n'.join(lines) + '\n'


POOLED = (
    Setting('max_prob', PAPER_RISK_WEIGHT, 0, 0, 'max_prob'),
    Setting('dropout', PAPER_RISK_WEIGHT, 5, 0),
    Setting('bootstrap', PAPER_RISK_WEIGHT, 0, 5),
    Setting('placebo', PAPER_RISK_WEIGHT, 5, 0, base='dropout'),
    Setting('constant', PAPER_RISK_WEIGHT, 5, 0, base='dropout'),
    Setting('deterministic', 0.0, 0, 0, 'expected_cost'),
    Setting('deterministic', 1.0, 0, 0, 'cvar', cvar_alpha=CVAR_ALPHA),
    Setting('dropout', 0.0, 5, 0, 'expected_cost'),
    Setting('dropout', 1.0, 5, 0, 'cvar', cvar_alpha=CVAR_ALPHA),
    Setting('bootstrap', 0.0, 0, 5, 'expected_cost'),
    Setting('bootstrap', 1.0, 0, 5, 'cvar', cvar_alpha=CVAR_ALPHA),
)
"""The settings of the per-bag and pooled table (those the bags have)."""


def _pooled_section(evaluations: Sequence[Evaluation]) -> list[str]:
    """Per-bag and pooled rows of the in-domain bags: actual cost and surprise vs deterministic."""
    names = ', '.join(f'`{e.bag.name}`' for e in evaluations)
    lines = [
        f'## In-domain bags, each and pooled ({names})',
        '',
        'Pooled: all their paths, the CIs resampling whole frames of every bag (clusters: bag '
        'and frame). Surprise as mean, median and 10 % trimmed mean (its tail is heavy).',
        '',
        '| Setting | Bag | Actual cost | Δ actual vs deterministic [95% CI] | Surprise | Median '
        '| Trimmed mean | Δ surprise [95% CI] |',
        '|---|---|---|---|---|---|---|---|',
    ]
    scored = [(f'`{e.bag.name}`', e.summaries) for e in evaluations]
    scored.append(('**pooled**', pooled_summaries(evaluations)))
    for setting in (Setting('deterministic', 0.0, 0, 0), *POOLED):
        for name, summaries in scored:
            s = _at(summaries, setting)
            if s is None:
                continue
            c = s.vs_deterministic
            actual = surprise = '—'
            if c is not None:
                a, d = c.actual_cost, c.surprise
                actual = f'{a.mean:+.0f} [{a.low:+.0f}, {a.high:+.0f}]'
                surprise = f'{d.mean:+.3f} [{d.low:+.3f}, {d.high:+.3f}]'
            lines.append(
                f'| {setting.label()} | {name} | {s.mean_actual_cost:.0f} | {actual} | '
                f'{s.mean_surprise:.3f} | {s.median_surprise:.3f} | {s.trimmed_surprise:.3f} | '
                f'{surprise} |'
            )
    return [*lines, '']


def _headline_line(summary: MethodSummary, deterministic: MethodSummary) -> str:
    base, mean = deterministic.mean_surprise, summary.mean_surprise
    text = (
        f'  - {title(summary)}: actual cost {deterministic.mean_actual_cost:.0f} → '
        f'{summary.mean_actual_cost:.0f}'
    )
    c = summary.vs_deterministic
    if c is not None:
        text += (
            f' (Δ {c.actual_cost.mean:+.0f} [{c.actual_cost.low:+.0f}, {c.actual_cost.high:+.0f}]'
            f', {_verdict(c.actual_cost.low, c.actual_cost.high)}; cheaper on '
            f'{c.win_rate:.0%} of pairs)'
        )
    text += f'; surprise {base:.3f} → {mean:.3f} ({(mean - base) / base:+.0%})'
    if c is not None:
        d = c.surprise
        text += f', Δ {d.mean:+.3f} [{d.low:+.3f}, {d.high:+.3f}]: {_verdict(d.low, d.high)}'
    return text


def _verdict(low: float, high: float) -> str:
    if high < 0:
        return 'lower (the CI excludes 0)'
    if low > 0:
        return 'higher (the CI excludes 0)'
    return 'no significant difference'


def _lambda_rows(evaluation: Evaluation) -> list[str]:
    """Surprise vs λ for dropout (T = 5) and bootstraps (K = 5, or all the members there are)."""
    lines = []
    for method in ('max_prob', 'dropout', 'bootstrap'):
        own = [s for s in evaluation.summaries if s.method == method]
        if not own:
            continue
        t = 5 if method == 'dropout' else 0
        k = 0 if method != 'bootstrap' else min(5, max(s.num_bootstraps for s in own))
        measure = 'max_prob' if method == 'max_prob' else 'cost_std'
        row = [_at(own, Setting(method, w, t, k, measure)) for w in RISK_WEIGHTS]
        samples = f'T={t}' if t else f'K={k}' if k else 'one pass'
        lines += [
            f'| {TITLES[method]} ({samples}), λ = | '
            + ' | '.join(f'{w:g}' for w in RISK_WEIGHTS)
            + ' |',
            '|' + '---|' * (len(RISK_WEIGHTS) + 1),
            '| Surprise | '
            + ' | '.join('–' if s is None else f'{s.mean_surprise:.3f}' for s in row)
            + ' |',
            '| Actual cost | '
            + ' | '.join('–' if s is None else f'{s.mean_actual_cost:.0f}' for s in row)
            + ' |',
            '',
        ]
    return lines


def _sweep_section(
    evaluations: Sequence[Evaluation],
    title: str,
    name: str,
    sweep: Sequence[Setting],
    paper: dict[str, tuple[float, ...]],
) -> list[str]:
    values = [s.num_bootstraps or s.num_samples for s in sweep]
    lines = [
        f'## {title}',
        '',
        f'| {name} | ' + ' | '.join(map(str, values)) + ' |',
        '|' + '---|' * (len(values) + 1),
    ]
    for evaluation in evaluations:
        row = [_at(evaluation.summaries, s) for s in sweep]
        lines.append(
            f'| `{evaluation.bag.name}` | '
            + ' | '.join('–' if s is None else f'{s.mean_surprise:.3f}' for s in row)
            + ' |'
        )
        lines.append(
            '| 95% CI | '
            + ' | '.join('–' if s is None else f'[{s.ci95[0]:.3f}, {s.ci95[1]:.3f}]' for s in row)
            + ' |'
        )
    for dataset, figures in paper.items():
        lines.append(f'| paper, {dataset} | ' + ' | '.join(f'{v:.3f}' for v in figures) + ' |')
    return [*lines, '']
