"""``riskaware-nav experiments``: the paper's Results section on the bundled bags.

Table I (ground truth / deterministic / dropout / bootstraps at λ = 8, T = K = 5), surprise vs λ
(0 … 20) for dropout and bootstraps at T = K = 5, Table II (K = 2 … 10), Table III
(T = 2, 3, 4, 5, 10), runtime vs T and vs K — each bag's full report in its own folder, and a
summary ``report.md`` that sets the figures beside the paper's.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

from riskaware_nav.evaluation import (
    Evaluation,
    EvaluationConfig,
    MethodSummary,
    Setting,
    evaluate_bag,
)
from riskaware_nav.report import TITLES, headline, summary_table, title, write_report

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from riskaware_nav.sampler import Segmenter

__all__ = [
    'BUNDLED_BAGS',
    'PAPER_TABLE_1',
    'PAPER_TABLE_2',
    'PAPER_TABLE_3',
    'experiment_settings',
    'run_experiments',
]

BUNDLED_BAGS = ('aeroscapes_synth_val', 'shifted_synth')
"""The bags shipped in ``bags/``: in-domain (20 frames, Aeroscapes' role) and shifted (16 frames,
Kentland's role)."""

RISK_WEIGHTS = (0.0, 1.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0, 20.0)
BOOTSTRAPS = (2, 3, 4, 5, 6, 7, 8, 9, 10)
SAMPLES = (2, 3, 4, 5, 10)
PAPER_RISK_WEIGHT = 8.0

PAPER_TABLE_1: dict[str, float] = {
    'ground_truth': 0.000,
    'deterministic': 0.591,
    'dropout': 0.484,
    'bootstrap': 0.427,
}
"""The paper's Table I: mean surprise on 20 Aeroscapes images, λ = 8."""

PAPER_TABLE_2: dict[str, tuple[float, ...]] = {
    'Aeroscapes': (0.436, 0.437, 0.440, 0.418, 0.435, 0.405, 0.400, 0.395, 0.395),
    'Kentland': (1.018, 1.124, 0.912, 0.892, 0.964, 0.878, 0.850, 0.866, 0.889),
}
"""The paper's Table II: mean surprise for K = 2 … 10 bootstraps, λ = 8."""

PAPER_TABLE_3: dict[str, tuple[float, ...]] = {
    'Aeroscapes': (0.501, 0.476, 0.475, 0.471, 0.477),
    'Kentland': (0.776, 0.704, 0.761, 0.771, 0.79),
}
"""The paper's Table III: mean surprise for T = 2, 3, 4, 5, 10 dropout passes, λ = 8."""


def experiment_settings(max_bootstraps: int = max(BOOTSTRAPS)) -> tuple[Setting, ...]:
    """Return every setting the Results section needs, with K ≤ ``max_bootstraps``.

    Without bootstrap members (``max_bootstraps`` 0) the bootstrap and combined settings are
    left out.
    """
    lam = PAPER_RISK_WEIGHT
    k5 = min(5, max_bootstraps)
    out = [Setting('ground_truth', 0.0, 0, 0), Setting('deterministic', 0.0, 0, 0)]
    out += [Setting('dropout', w, 5, 0) for w in (lam, *RISK_WEIGHTS)]
    out += [Setting('dropout', lam, t, 0) for t in SAMPLES]
    if max_bootstraps > 0:
        out += [Setting('bootstrap', w, 0, k5) for w in (lam, *RISK_WEIGHTS)]
        out += [Setting('bootstrap', lam, 0, k) for k in BOOTSTRAPS if k <= max_bootstraps]
        out.append(Setting('combined', lam, 5, k5))
    return tuple(dict.fromkeys(out))


def run_experiments(
    bags: Sequence[Path],
    segmenter: Segmenter,
    out_dir: Path,
    config: EvaluationConfig,
    *,
    progress: bool | None = None,
) -> list[Evaluation]:
    """Evaluate ``config`` on every bag, write each report and the summary; return them."""
    started = time.perf_counter()
    evaluations = []
    written = {}
    for bag in bags:
        evaluation = evaluate_bag(bag, segmenter, config, progress=progress)
        written[bag.name] = write_report(evaluation, out_dir / bag.name)
        evaluations.append(evaluation)
    elapsed = time.perf_counter() - started
    (out_dir / 'report.md').write_text(summary_markdown(evaluations, written, elapsed))
    return evaluations


def _at(summaries: Sequence[MethodSummary], setting: Setting) -> MethodSummary | None:
    return next((s for s in summaries if s.setting == setting), None)


def _surprise(summary: MethodSummary | None) -> str:
    if summary is None:
        return '–'
    low, high = summary.ci95
    return f'{summary.mean_surprise:.3f} [{low:.3f}, {high:.3f}]'


def summary_markdown(
    evaluations: Sequence[Evaluation],
    plots: Mapping[str, Sequence[Path]],
    elapsed_s: float | None = None,
) -> str:
    """Return the summary report: each table beside the paper's, the headline, the machine.

    ``plots``: the files of each bag's report, by bag name (the plots are linked).
    ``elapsed_s``: the wall time of the whole run, stated with the machine.
    """
    unlabelled = sorted({e.config.effective_unlabelled_cost for e in evaluations})
    lines = [
        "# The paper's Results section on the bundled bags",
        '',
        'Each bag has its full report (every setting, per-path CSV, plots) in its own folder. '
        'Surprise = mean over paths of |expected − actual| / actual, with a 95% bootstrap CI; '
        'Δ = paired difference to the deterministic baseline on the same start/goal pairs. '
        "Over- and underestimates of the path cost count alike (the paper's definition), so "
        'a risk-aware path can be cheaper in reality (lower actual cost) and still more '
        'surprising when the model overestimates its cost.',
        '',
        'Unlabelled (255) ground-truth pixels cost '
        + ', '.join(f'{c:g}' for c in unlabelled)
        + " (a documented choice: Background's cost by default).",
        '',
        '## Headline: does taking uncertainty into account lower the surprise?',
        '',
        'The paper (20 Aeroscapes images): deterministic 0.591 → dropout 0.484, bootstraps '
        '0.427 ("18% less risky").',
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
    for evaluation in evaluations:
        lines += [f'## Table I: `{evaluation.bag.name}`', '', summary_table(evaluation), '']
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
    lines += ['## Surprise vs λ (T = K = 5) and runtime', '']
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


def _headline_line(summary: MethodSummary, deterministic: MethodSummary) -> str:
    base, mean = deterministic.mean_surprise, summary.mean_surprise
    text = (
        f'  - {title(summary)}: {base:.3f} → {mean:.3f} ({(mean - base) / base:+.0%}); '
        f'mean actual path cost {deterministic.mean_actual_cost:.0f} → '
        f'{summary.mean_actual_cost:.0f}'
    )
    d = summary.vs_deterministic
    if d is not None:
        verdict = (
            'lower (the CI excludes 0)'
            if d.high < 0
            else 'higher (the CI excludes 0)'
            if d.low > 0
            else 'no significant difference'
        )
        text += f'; paired Δ {d.mean:+.3f} [{d.low:+.3f}, {d.high:+.3f}]: {verdict}'
    return text


def _lambda_rows(evaluation: Evaluation) -> list[str]:
    """Surprise vs λ for dropout (T = 5) and bootstraps (K = 5, or all the members there are)."""
    lines = []
    for method in ('dropout', 'bootstrap'):
        own = [s for s in evaluation.summaries if s.method == method]
        if not own:
            continue
        t = 5 if method == 'dropout' else 0
        k = 0 if method == 'dropout' else min(5, max(s.num_bootstraps for s in own))
        row = [_at(own, Setting(method, w, t, k)) for w in RISK_WEIGHTS]
        samples = f'T={t}' if t else f'K={k}'
        lines += [
            f'| {TITLES[method]} ({samples}), λ = | '
            + ' | '.join(f'{w:g}' for w in RISK_WEIGHTS)
            + ' |',
            '|' + '---|' * (len(RISK_WEIGHTS) + 1),
            '| Surprise | '
            + ' | '.join('–' if s is None else f'{s.mean_surprise:.3f}' for s in row)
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
