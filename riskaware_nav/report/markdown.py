"""``report.md``: the tables like the paper's, every setting, the frames, plots and machine."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from riskaware_nav.evaluation import REFERENCE, STOCHASTIC
from riskaware_nav.report.titles import TITLES, headline, title
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence
    from pathlib import Path

    from riskaware_nav.evaluation import Evaluation, FlightEvaluation, FrameAccount, MethodSummary

__all__ = [
    'SURPRISE_TEXT',
    'controls_table',
    'flight_report_markdown',
    'perception_table',
    'report_markdown',
    'summary_table',
]

SURPRISE_TEXT = {
    'actual': "|E − A| / A (the paper's)",
    'expected': '|E − A| / E',
    'log': '|log(E / A)|',
}


def _fmt(value: float, digits: int = 3) -> str:
    return '–' if math.isnan(value) else f'{value:.{digits}f}'


def _ci(low: float, high: float, digits: int = 3) -> str:
    return '–' if math.isnan(low) else f'[{low:.{digits}f}, {high:.{digits}f}]'


def summary_table(evaluation: Evaluation) -> str:
    """Return the paper's Table I for this evaluation (actual cost first), as Markdown."""
    return _table(headline(evaluation))


def _table(
    rows: Sequence[MethodSummary],
    titles: Sequence[str] | None = None,
    baseline: str = 'deterministic',
    before: Sequence[tuple[str, Sequence[str]]] = (),
) -> str:
    """Table I's rows for ``rows``; ``before``: (name, cells) rows put first."""
    header = ['Measure', *(titles if titles is not None else [title(s) for s in rows])]

    def row(name: str, cell: Callable[[MethodSummary], str]) -> str:
        return f'| {name} | ' + ' | '.join(cell(s) for s in rows) + ' |'

    lines = [
        '| ' + ' | '.join(header) + ' |',
        '|' + '---|' * len(header),
        *(f'| {name} | ' + ' | '.join(cells) + ' |' for name, cells in before),
        row('Actual cost', lambda s: _fmt(s.mean_actual_cost, 1)),
        row('95% CI', lambda s: _ci(*s.actual_cost_ci95, digits=1)),
        row('Actual / ground-truth optimal', lambda s: _fmt(s.actual_to_optimal)),
        row(f'Δ actual cost vs {baseline} [95% CI]', lambda s: _difference(s, 'actual_cost')),
        row(f'Cheaper than {baseline} (win rate)', _win_rate),
        row('Expected cost', lambda s: _fmt(s.mean_expected_cost, 1)),
        row('E − A (mean)', lambda s: _fmt(s.signed_error, 1)),
        row(
            'E > A / E < A', lambda s: f'{_fmt(s.overestimated, 2)} / {_fmt(s.underestimated, 2)}'
        ),
        row('Surprise factor (mean)', lambda s: _fmt(s.mean_surprise)),
        row('95% CI', lambda s: _ci(*s.ci95)),
        row('Surprise (median)', lambda s: _fmt(s.median_surprise)),
        row('Surprise (10 % trimmed mean)', lambda s: _fmt(s.trimmed_surprise)),
        row(f'Δ surprise vs {baseline} [95% CI]', lambda s: _difference(s, 'surprise')),
        row('Failed paths', lambda s: f'{s.failed_paths}/{s.paths}'),
    ]
    return '\n'.join(lines)


def controls_table(evaluation: Evaluation) -> str:
    """Each headline stochastic setting beside its controls (placebo, constant, oracle, κ = 0)."""
    lines = []
    for summary in headline(evaluation):
        s = summary.setting
        if s.method not in STOCHASTIC:
            continue
        related = [
            other
            for other in evaluation.summaries
            if (
                other.setting.base == s.method
                and other.setting._replace(method=s.method, base='') == s
            )
            or other.setting == s._replace(risk_weight=0.0)
        ]
        if related:
            lines += [_table([summary, *related]), '']
    return '\n'.join(lines)


def _difference(summary: MethodSummary, name: str) -> str:
    c = summary.vs_deterministic
    if c is None:
        return '–'
    d = getattr(c, name)
    digits = 1 if name == 'actual_cost' else 3
    return f'{d.mean:+.{digits}f} [{d.low:+.{digits}f}, {d.high:+.{digits}f}]'


def _win_rate(summary: MethodSummary) -> str:
    c = summary.vs_deterministic
    return '–' if c is None else f'{c.win_rate:.2f}'


def perception_table(evaluation: Evaluation) -> str:
    """Pixel-level quality of each segmentation: accuracy, IoU, ECE, AUROC, cost errors."""
    measures = list(dict.fromkeys(m for p in evaluation.perception for m in p.auroc))
    lines = [
        '| Segmentation | Pixel accuracy | Mean IoU | ECE (15 bins) | '
        + ' | '.join(f'AUROC {m}' for m in measures)
        + ' | Cost over-predicted (pixels, mean) | Cost under-predicted (pixels, mean) |',
        '|' + '---|' * (6 + len(measures)),
    ]
    for p in evaluation.perception:
        aurocs = ' | '.join(_fmt(p.auroc.get(m, math.nan)) for m in measures)
        lines.append(
            f'| {p.name} | {_fmt(p.pixel_accuracy)} | {_fmt(p.mean_iou)} | {_fmt(p.ece)} | '
            f'{aurocs} | {_fmt(p.over)}, {_fmt(p.mean_over, 1)} | '
            f'{_fmt(p.under)}, {_fmt(p.mean_under, 1)} |'
        )
    return '\n'.join(lines)


def _sweep_table(
    summaries: Sequence[MethodSummary], method: str, key: Callable[[MethodSummary], int], name: str
) -> list[str]:
    """Surprise and runtime vs ``key`` for ``method`` at the λ nearest the paper's λ = 8.

    Empty when ``method`` has fewer than two values of ``key`` at that λ.
    """
    own = [s for s in summaries if s.method == method]
    if not own:
        return []
    weight = min((s.risk_weight for s in own), key=lambda w: abs(w - REFERENCE.risk_weight))
    group = sorted((s for s in own if s.risk_weight == weight), key=key)
    if len({key(s) for s in group}) < 2:
        return []
    return [
        f'{TITLES[method]}, λ = {weight:g}:',
        '',
        f'| {name} | ' + ' | '.join(str(key(s)) for s in group) + ' |',
        '|' + '---|' * (len(group) + 1),
        '| Surprise | ' + ' | '.join(_fmt(s.mean_surprise) for s in group) + ' |',
        '| 95% CI | ' + ' | '.join(_ci(*s.ci95) for s in group) + ' |',
        '| Inference ms (median) | ' + ' | '.join(_fmt(s.inference_ms, 1) for s in group) + ' |',
        '',
    ]


def report_markdown(evaluation: Evaluation, plots: Sequence[Path] = ()) -> str:
    """Return ``report.md``: the tables like the paper's, every setting, frames, machine."""
    config = evaluation.config
    frames = evaluation.frames
    lines = [
        f'# Surprise factor: {evaluation.bag.name}',
        '',
        f'Bag `{evaluation.bag}`: {frames.total} frames, {frames.evaluated} evaluated, '
        f'{len(frames.skipped)} skipped; {config.pairs} start/goal pairs per frame '
        f'(seed {config.seed}), the same pairs for every method.',
        '',
        'Actual cost A = Σ cost of the ground-truth class along the path planned on '
        'C = L + λ·V̂, expected E = Σ L(p) (cost of the predicted class); surprise = '
        + SURPRISE_TEXT[config.surprise]
        + ' per path, averaged over all paths (a mean of ratios). 95% CIs: '
        + (
            'a cluster bootstrap over frames (each frame with all its pairs)'
            if config.ci_unit == 'frame'
            else 'a bootstrap over paths'
        )
        + '; Δ: paired difference to the deterministic baseline on the same pairs; win rate: '
        'the fraction of pairs whose path is cheaper in reality than the deterministic one '
        '(ties half).',
        f'Unlabelled ground-truth pixels (255) count at cost {config.effective_unlabelled_cost:g}'
        + (" (Background's)." if config.unlabelled_cost is None else '.'),
        'Non-traversable classes: '
        + (', '.join(AEROSCAPES_CLASSES[c] for c in config.non_traversable) or 'none')
        + '.',
        '',
        '## Table I: average costs and surprise',
        '',
        summary_table(evaluation),
        '',
    ]
    controls = controls_table(evaluation)
    if controls:
        lines += [
            '## Controls: how much of the gain comes from the uncertainty itself',
            '',
            "Placebo: V̂ of the next frame; constant: the frame's mean V̂ everywhere; oracle: "
            'V̂ = |L − L_gt|; κ = 0: the averaged labels without the risk term.',
            '',
            controls,
        ]
    if evaluation.perception:
        lines += [
            '## Perception quality',
            '',
            'Labelled ground-truth pixels of the evaluated frames. AUROC: how well a score ranks '
            'misclassified pixels above correct ones (0.5: no better than chance).',
            '',
            perception_table(evaluation),
            '',
        ]
    table_t = _sweep_table(
        evaluation.summaries, 'dropout', lambda s: s.num_samples, 'Dropout passes T'
    )
    table_k = _sweep_table(
        evaluation.summaries, 'bootstrap', lambda s: s.num_bootstraps, 'Bootstraps K'
    )
    if table_k:
        lines += ['## Table II: surprise vs the number of bootstraps', '', *table_k]
    if table_t:
        lines += ['## Table III: surprise vs the number of dropout passes', '', *table_t]
    lines += [
        '## Every setting',
        '',
        '| Setting | Paths | Failed | Actual | / optimal | Δ actual vs det. [95% CI] | Win rate '
        '| Expected | E − A | Surprise | 95% CI | Median | Trimmed mean (10 %) '
        '| Δ surprise vs det. [95% CI] | Inference ms (median) |',
        '|' + '---|' * 15,
    ]
    for s in evaluation.summaries:
        lines.append(
            f'| {s.setting.label()} | {s.paths} | {s.failed_paths} | '
            f'{_fmt(s.mean_actual_cost, 1)} | {_fmt(s.actual_to_optimal)} | '
            f'{_difference(s, "actual_cost")} | {_win_rate(s)} | '
            f'{_fmt(s.mean_expected_cost, 1)} | {_fmt(s.signed_error, 1)} | '
            f'{_fmt(s.mean_surprise)} | {_ci(*s.ci95)} | {_fmt(s.median_surprise)} | '
            f'{_fmt(s.trimmed_surprise)} | {_difference(s, "surprise")} | '
            f'{_fmt(s.inference_ms, 1)} |'
        )
    lines += ['']
    lines += _closing(
        frames,
        'evaluated',
        plots,
        'Machine and models',
        {**evaluation.machine, **evaluation.models},
    )
    return '\n'.join(lines) + '\n'


def _closing(
    frames: FrameAccount, done: str, plots: Sequence[Path], heading: str, facts: dict[str, str]
) -> list[str]:
    """The report's last sections: the skipped frames, the plots, the machine (and models)."""
    lines = ['## Frames', '']
    if frames.skipped:
        lines += ['| Frame | Stamp (ns) | Skipped because |', '|---|---|---|']
        lines += [f'| {s.index} | {s.stamp_ns} | {s.reason} |' for s in frames.skipped]
    else:
        lines.append(f'All {frames.total} frames were {done}.')
    if plots:
        lines += ['', '## Plots', '']
        lines += [f'![{p.stem}]({p.name})' for p in plots]
    lines += ['', f'## {heading}', '']
    lines += [f'- {key}: {value}' for key, value in facts.items()]
    return lines


def flight_report_markdown(evaluation: FlightEvaluation, plots: Sequence[Path] = ()) -> str:
    """Return the fused-map ``report.md``: one column per fusion rule, frames, plots, machine."""
    results = evaluation.results
    setting, frames = evaluation.setting, evaluation.frames
    table = _table(
        [r.summary for r in results],
        [r.rule for r in results],
        'latest',
        [
            ('Fused pixel accuracy', [_fmt(r.accuracy) for r in results]),
            ('Coverage', [_fmt(r.coverage) for r in results]),
            (
                'Projection + fusion, ms/frame',
                [_fmt(evaluation.fuse_ms[r.rule], 2) for r in results],
            ),
        ],
    )
    lines = [
        f'# Fused maps of {evaluation.bag.name}: {setting.label()}',
        '',
        f'Bag `{evaluation.bag}`: {frames.total} frames, {frames.evaluated} fused, '
        f'{len(frames.skipped)} skipped. Per-frame pixel accuracy: '
        f'{evaluation.frame_accuracy:.3f} in the images, '
        f'{evaluation.projected_frame_accuracy:.3f} projected onto the world (each frame alone).',
        '',
        'The same start/goal pairs for every rule, drawn on covered traversable cells at least '
        f'{evaluation.min_distance:.0f} cells apart, planned on the fused C = L + λ·V̂ (unknown '
        "cells impassable); expected E = Σ fused L, actual A = Σ the world's ground-truth class "
        'cost; surprise = ' + SURPRISE_TEXT['actual'] + '. 95% CIs: a bootstrap over paths; Δ: '
        "paired difference to the `latest` rule's paths; / optimal: over the ground-truth "
        'optimal paths of the same pairs.',
        '',
        table,
        '',
        *_closing(frames, 'fused', plots, 'Machine', evaluation.machine),
    ]
    return '\n'.join(lines) + '\n'
