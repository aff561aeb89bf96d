"""``riskaware-nav experiments``: the paper's Results section on the bundled bags, with controls.

Table I (ground truth / deterministic / dropout / bootstraps at λ = 8, T = K = 5) with the
one-pass ``max_prob`` baseline and the controls (placebo, constant, oracle, κ = 0), surprise and
actual cost vs λ (0 … 20), Table II (K = 2 … 10), Table III (T = 2, 3, 4, 5, 10), runtime vs T
and K, perception quality — each bag's full report in its own folder — and a summary
``report.md`` that sets the figures beside the paper's. λ is also chosen per method on a
validation split of the first bag (its even frames) by mean actual cost, and that choice is
scored on the held-out odd frames and on the other bags.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from riskaware_nav.evaluation.loop import (
    Evaluation,
    EvaluationConfig,
    MethodSummary,
    Setting,
    evaluate_bag,
    summarize_all,
)
from riskaware_nav.report.writer import (
    TITLES,
    controls_table,
    headline,
    perception_table,
    summary_table,
    title,
    write_report,
)

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from riskaware_nav.perception.sampler import Segmenter

__all__ = [
    'BUNDLED_BAGS',
    'PAPER_TABLE_1',
    'PAPER_TABLE_2',
    'PAPER_TABLE_3',
    'Choice',
    'choose_risk_weights',
    'experiment_settings',
    'run_experiments',
    'split_summaries',
]

BUNDLED_BAGS = ('aeroscapes_synth_val', 'mild_shift_synth', 'shifted_synth')
"""The bags shipped in ``bags/``: in-domain (20 frames, Aeroscapes' role), the same 20 scenes
through another sensor and light (a mild shift) and other scenes (16 frames, Kentland's role)."""
DEFAULT_PAIRS = 50
"""Start/goal pairs per frame in the experiments."""
SELECTED = ('max_prob', 'dropout', 'bootstrap')
"""The methods whose λ is chosen on the validation split (over their λ sweep)."""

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
    references = [Setting('dropout', lam, 5, 0)]
    out = [Setting('ground_truth', 0.0, 0, 0), Setting('deterministic', 0.0, 0, 0)]
    out += [Setting('max_prob', w, 0, 0, 'max_prob') for w in (lam, *RISK_WEIGHTS)]
    out += [Setting('dropout', w, 5, 0) for w in (lam, *RISK_WEIGHTS)]
    out += [Setting('dropout', lam, t, 0) for t in SAMPLES]
    if max_bootstraps > 0:
        out += [Setting('bootstrap', w, 0, k5) for w in (lam, *RISK_WEIGHTS)]
        out += [Setting('bootstrap', lam, 0, k) for k in BOOTSTRAPS if k <= max_bootstraps]
        references += [Setting('bootstrap', lam, 0, k5), Setting('combined', lam, 5, k5)]
        out += [references[-1], references[-1]._replace(risk_weight=0.0)]
    for s in references:  # the controls of Table I's risk-aware settings
        out += [s._replace(method=c, base=s.method) for c in ('placebo', 'constant', 'oracle')]
    return tuple(dict.fromkeys(out))


class Choice(NamedTuple):
    """λ chosen for a method on the validation frames: the lowest mean actual cost."""

    setting: Setting
    validation_actual_cost: dict[float, float]
    """Mean actual cost on the validation frames, by λ."""


def split_summaries(evaluation: Evaluation, *, validation: bool) -> list[MethodSummary]:
    """The summaries of the validation (even frame index) or test (odd) frames only."""
    parity = 0 if validation else 1
    records = [r for r in evaluation.records if r.frame_index % 2 == parity]
    return summarize_all(evaluation.config, records, {})


def choose_risk_weights(evaluation: Evaluation) -> list[Choice]:
    """For each of :data:`SELECTED`: the λ of its sweep with the lowest validation actual cost.

    The sweep is the method's settings at the T and K of its λ sweep (the most λ values); ties
    go to the smaller λ.
    """
    summaries = split_summaries(evaluation, validation=True)
    choices = []
    for method in SELECTED:
        own = [s for s in summaries if s.method == method and not s.setting.base]
        if not own:
            continue
        counts: dict[tuple[int, int], int] = {}
        for s in own:
            key = (s.num_samples, s.num_bootstraps)
            counts[key] = counts.get(key, 0) + 1
        t, k = max(counts, key=lambda key: counts[key])
        sweep = sorted(
            (s for s in own if (s.num_samples, s.num_bootstraps) == (t, k)),
            key=lambda s: s.risk_weight,
        )
        best = min(sweep, key=lambda s: (s.mean_actual_cost, s.risk_weight))
        choices.append(Choice(best.setting, {s.risk_weight: s.mean_actual_cost for s in sweep}))
    return choices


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


def summary_markdown(
    evaluations: Sequence[Evaluation],
    plots: Mapping[str, Sequence[Path]],
    elapsed_s: float | None = None,
) -> str:
    """Return the summary report: each table beside the paper's, the controls, the λ choice.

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
    if evaluations:
        lines += _selection_section(evaluations)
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


def _selection_section(evaluations: Sequence[Evaluation]) -> list[str]:
    """λ chosen on the first bag's even frames by actual cost, scored where it was not chosen."""
    first = evaluations[0]
    choices = choose_risk_weights(first)
    if not choices:
        return []
    test = split_summaries(first, validation=False)
    lines = [
        f'## λ chosen on a validation split (`{first.bag.name}`, even frames) by actual cost',
        '',
        "Surprise cannot choose λ (it keeps falling as λ grows in-domain). Each method's λ "
        'is the one of its sweep with the lowest mean actual cost on the even frames of '
        f'`{first.bag.name}`; it is scored on the held-out odd frames and on the other bags '
        '(all frames), against the deterministic paths of the same pairs.',
        '',
        '| Method | chosen λ | validation actual cost by λ |',
        '|---|---|---|',
    ]
    for choice in choices:
        curve = ', '.join(f'{w:g}: {c:.0f}' for w, c in choice.validation_actual_cost.items())
        lines.append(f'| {choice.setting.label()} | {choice.setting.risk_weight:g} | {curve} |')
    lines += [
        '',
        '| Bag (frames) | Setting | Actual cost | Δ actual vs deterministic [95% CI] | Win rate '
        '| Surprise | Δ surprise [95% CI] |',
        '|---|---|---|---|---|---|---|',
    ]
    scored = [(f'`{first.bag.name}` (odd)', test)]
    scored += [(f'`{e.bag.name}` (all)', e.summaries) for e in evaluations[1:]]
    for name, summaries in scored:
        for choice in choices:
            s = _at(summaries, choice.setting)
            if s is None or s.vs_deterministic is None:
                continue
            c = s.vs_deterministic
            lines.append(
                f'| {name} | {choice.setting.label()} | {s.mean_actual_cost:.0f} | '
                f'{c.actual_cost.mean:+.0f} [{c.actual_cost.low:+.0f}, {c.actual_cost.high:+.0f}] '
                f'| {c.win_rate:.2f} | {s.mean_surprise:.3f} | '
                f'{c.surprise.mean:+.3f} [{c.surprise.low:+.3f}, {c.surprise.high:+.3f}] |'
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
