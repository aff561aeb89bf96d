"""The evaluation report: ``report.json``, ``report.md``, ``paths.csv`` and matplotlib plots."""

from __future__ import annotations

import csv
import json
import math
from collections import defaultdict
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure

from riskaware_nav.evaluation.loop import METHODS, REFERENCE, STOCHASTIC, perception_name
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, colorize

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Sequence
    from pathlib import Path

    from numpy.typing import NDArray

    from riskaware_nav.evaluation.flight import FlightEvaluation
    from riskaware_nav.evaluation.loop import (
        Evaluation,
        FrameAccount,
        MethodSummary,
        PathRecord,
        Perception,
    )

__all__ = [
    'controls_table',
    'flight_report_json',
    'flight_report_markdown',
    'headline',
    'perception_table',
    'report_json',
    'report_markdown',
    'summary_table',
    'title',
    'write_flight_report',
    'write_report',
]

TITLES = {
    'ground_truth': 'Ground Truth',
    'deterministic': 'Deterministic',
    'max_prob': '1 − max prob',
    'dropout': 'Dropout',
    'bootstrap': 'Bootstraps',
    'combined': 'Combined',
    'placebo': 'Placebo',
    'constant': 'Constant',
    'oracle': 'Oracle',
}
COLOURS = {
    'ground_truth': '#2ca02c',
    'deterministic': '#d62728',
    'max_prob': '#8c564b',
    'dropout': '#1f77b4',
    'bootstrap': '#ff7f0e',
    'combined': '#9467bd',
    'placebo': '#7f7f7f',
    'constant': '#bcbd22',
    'oracle': '#17becf',
}


SURPRISE_TEXT = {
    'actual': "|E − A| / A (the paper's)",
    'expected': '|E − A| / E',
    'log': '|log(E / A)|',
}


def _number(value: float) -> float | None:
    return None if math.isnan(value) else value


def _fmt(value: float, digits: int = 3) -> str:
    return '–' if math.isnan(value) else f'{value:.{digits}f}'


def _ci(low: float, high: float, digits: int = 3) -> str:
    return '–' if math.isnan(low) else f'[{low:.{digits}f}, {high:.{digits}f}]'


def _nearest_reference(summaries: Sequence[MethodSummary]) -> MethodSummary:
    def distance(s: MethodSummary) -> tuple[float, int, int]:
        t = abs(s.num_samples - REFERENCE.num_samples) if s.num_samples else 0
        k = abs(s.num_bootstraps - REFERENCE.num_bootstraps) if s.num_bootstraps else 0
        return abs(s.risk_weight - REFERENCE.risk_weight), t, k

    return min(summaries, key=distance)


def headline(evaluation: Evaluation) -> list[MethodSummary]:
    """Return one summary per method: the setting nearest the paper's λ = 8, T = K = 5."""
    by_method: dict[str, list[MethodSummary]] = defaultdict(list)
    for summary in evaluation.summaries:
        by_method[summary.method].append(summary)
    return [_nearest_reference(by_method[m]) for m in METHODS if m in by_method]


# report.json


def report_json(evaluation: Evaluation) -> dict[str, Any]:
    """Return the report as JSON-ready data (NaN becomes null)."""
    config = evaluation.config
    return {
        'bag': str(evaluation.bag),
        'settings': {
            'pairs_per_frame': config.pairs,
            'seed': config.seed,
            'class_costs': dict(zip(AEROSCAPES_CLASSES, config.class_costs, strict=True)),
            'unlabelled_cost': config.effective_unlabelled_cost,
            'non_traversable': [AEROSCAPES_CLASSES[c] for c in config.non_traversable],
            'image_topic': config.image_topic,
            'label_topic': config.label_topic,
            'surprise': config.surprise,
            'ci': 'cluster bootstrap over frames'
            if config.ci_unit == 'frame'
            else 'bootstrap over paths',
        },
        'machine': evaluation.machine,
        'models': evaluation.models,
        'frames': _frames_json(evaluation.frames),
        'results': [_result_json(s) for s in evaluation.summaries],
        'perception': [_perception_json(p) for p in evaluation.perception],
    }


def _result_json(summary: MethodSummary, baseline: str = 'deterministic') -> dict[str, Any]:
    """One setting's path metrics; the paired comparison is keyed ``vs_<baseline>``."""
    setting = summary.setting
    comparison = summary.vs_deterministic
    return {
        'method': setting.method,
        'base': setting.base or None,
        'measure': setting.measure if setting.method != 'ground_truth' else None,
        'risk_weight': setting.risk_weight,
        'samples': summary.samples,
        'num_samples': setting.num_samples,
        'num_bootstraps': setting.num_bootstraps,
        'frames': summary.frames,
        'paths': summary.paths,
        'failed_paths': summary.failed_paths,
        'mean_expected_cost': _number(summary.mean_expected_cost),
        'mean_actual_cost': _number(summary.mean_actual_cost),
        'actual_cost_ci95': [_number(v) for v in summary.actual_cost_ci95],
        'actual_to_optimal': _number(summary.actual_to_optimal),
        'mean_signed_error': _number(summary.signed_error),
        'overestimated_fraction': _number(summary.overestimated),
        'underestimated_fraction': _number(summary.underestimated),
        'mean_surprise': _number(summary.mean_surprise),
        'ci95': [_number(v) for v in summary.ci95],
        'median_surprise': _number(summary.median_surprise),
        f'vs_{baseline}': None
        if comparison is None
        else {
            'surprise_difference': comparison.surprise.mean,
            'surprise_ci95': [comparison.surprise.low, comparison.surprise.high],
            'actual_cost_difference': comparison.actual_cost.mean,
            'actual_cost_ci95': [comparison.actual_cost.low, comparison.actual_cost.high],
            'win_rate': comparison.win_rate,
            'pairs': comparison.pairs,
        },
        'inference_ms': _number(summary.inference_ms),
    }


def _perception_json(perception: Perception) -> dict[str, Any]:
    calibration = perception.calibration
    return {
        'segmentation': perception.name,
        'pixels': perception.pixels,
        'pixel_accuracy': _number(perception.pixel_accuracy),
        'mean_iou': _number(perception.mean_iou),
        'ece': _number(perception.ece),
        'reliability': {
            'bins': calibration.bins,
            'counts': calibration.counts.tolist(),
            'confidence': [_number(float(v)) for v in calibration.confidence],
            'accuracy': [_number(float(v)) for v in calibration.accuracy],
        },
        'auroc': {name: _number(value) for name, value in perception.auroc.items()},
        'cost_error': {
            'over_fraction': _number(perception.over),
            'under_fraction': _number(perception.under),
            'mean_over': _number(perception.mean_over),
            'mean_under': _number(perception.mean_under),
        },
    }


# report.md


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


def title(summary: MethodSummary) -> str:
    """Return the column title of a summary, e.g. ``Dropout (λ=8 T=5)``, ``Dropout κ=0 (T=5)``."""
    s = summary.setting
    name = TITLES[s.method]
    if s.method in ('ground_truth', 'deterministic'):
        return name
    if s.base:
        name = f'{name} of {TITLES[s.base]}'
    rest = s.label().split(' ', 1)[1]
    if s.method in STOCHASTIC and s.risk_weight == 0:
        return f'{name} κ=0 (' + rest.replace('λ=0', '').strip() + ')'
    return f'{name} ({rest})'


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
        '| Expected | E − A | Surprise | 95% CI | Median | Δ surprise vs det. [95% CI] '
        '| Inference ms (median) |',
        '|' + '---|' * 14,
    ]
    for s in evaluation.summaries:
        lines.append(
            f'| {s.setting.label()} | {s.paths} | {s.failed_paths} | '
            f'{_fmt(s.mean_actual_cost, 1)} | {_fmt(s.actual_to_optimal)} | '
            f'{_difference(s, "actual_cost")} | {_win_rate(s)} | '
            f'{_fmt(s.mean_expected_cost, 1)} | {_fmt(s.signed_error, 1)} | '
            f'{_fmt(s.mean_surprise)} | {_ci(*s.ci95)} | {_fmt(s.median_surprise)} | '
            f'{_difference(s, "surprise")} | {_fmt(s.inference_ms, 1)} |'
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


# paths.csv

CSV_FIELDS = (
    'frame',
    'stamp_ns',
    'method',
    'base',
    'measure',
    'risk_weight',
    'num_samples',
    'num_bootstraps',
    'pair',
    'start_row',
    'start_col',
    'goal_row',
    'goal_col',
    'expected_cost',
    'actual_cost',
    'surprise',
    'path_cells',
    'error',
)


def _write_csv(path: Path, fields: Sequence[str], rows: Iterable[Sequence[object]]) -> None:
    with path.open('w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(fields)
        writer.writerows(rows)


def _csv_row(record: PathRecord) -> list[object]:
    """One path of :data:`CSV_FIELDS`; a failed path has empty costs and its error."""
    r, s = record.result, record.setting
    return [
        record.frame_index,
        record.stamp_ns,
        s.method,
        s.base,
        s.measure,
        s.risk_weight,
        s.num_samples,
        s.num_bootstraps,
        r.pair,
        *r.start,
        *r.goal,
        '' if r.error else repr(r.expected_cost),
        '' if r.error else repr(r.actual_cost),
        '' if r.error else repr(r.surprise),
        r.cells,
        r.error or '',
    ]


# Plots


def _line_plot(
    title: str,
    xlabel: str,
    ylabel: str,
    series: dict[str, list[tuple[float, float, float, float]]],
) -> Figure | None:
    """Plot (x, y, low, high) series; None when no series has two points."""
    series = {name: sorted(points) for name, points in series.items() if len(points) >= 2}
    if not series:
        return None
    figure = Figure(figsize=(6, 4), layout='constrained')
    axes = figure.add_subplot()
    for name, points in series.items():
        x, y, low, high = (np.array(v, dtype=np.float64) for v in zip(*points, strict=True))
        (line,) = axes.plot(x, y, marker='o', label=name)
        if not np.isnan(low).all():
            axes.fill_between(x, low, high, alpha=0.15, color=line.get_color())
    axes.set_title(title)
    axes.set_xlabel(xlabel)
    axes.set_ylabel(ylabel)
    axes.grid(alpha=0.3)
    axes.legend()
    return figure


def _surprise_point(x: float, s: MethodSummary) -> tuple[float, float, float, float]:
    return x, s.mean_surprise, *s.ci95


def _sweep_plots(evaluation: Evaluation) -> dict[str, Figure]:
    summaries = evaluation.summaries
    by_lambda: dict[str, list[tuple[float, float, float, float]]] = defaultdict(list)
    actual_by_lambda: dict[str, list[tuple[float, float, float, float]]] = defaultdict(list)
    by_t: dict[str, list[tuple[float, float, float, float]]] = defaultdict(list)
    by_k: dict[str, list[tuple[float, float, float, float]]] = defaultdict(list)
    time_t: dict[str, dict[int, float]] = defaultdict(dict)
    time_k: dict[str, dict[int, float]] = defaultdict(dict)
    for s in summaries:
        if s.method in ('ground_truth', 'deterministic') or s.setting.base:
            continue
        name = perception_name(s.setting)
        by_lambda[name].append(_surprise_point(s.risk_weight, s))
        actual_by_lambda[name].append((s.risk_weight, s.mean_actual_cost, *s.actual_cost_ci95))
        if s.method == 'dropout':
            by_t[f'dropout λ={s.risk_weight:g}'].append(_surprise_point(s.num_samples, s))
            time_t['dropout'][s.num_samples] = s.inference_ms
        if s.method == 'bootstrap':
            by_k[f'bootstrap λ={s.risk_weight:g}'].append(_surprise_point(s.num_bootstraps, s))
            time_k['bootstrap'][s.num_bootstraps] = s.inference_ms
    nan = math.nan
    plots = {
        'surprise_vs_risk_weight': _line_plot(
            'Surprise factor vs λ', 'risk weight λ', 'mean surprise', by_lambda
        ),
        'actual_cost_vs_risk_weight': _line_plot(
            'Actual path cost vs λ', 'risk weight λ', 'mean actual cost', actual_by_lambda
        ),
        'surprise_vs_samples': _line_plot(
            'Surprise factor vs dropout passes', 'dropout passes T', 'mean surprise', by_t
        ),
        'surprise_vs_bootstraps': _line_plot(
            'Surprise factor vs bootstraps', 'bootstrap members K', 'mean surprise', by_k
        ),
        'runtime_vs_samples': _line_plot(
            'Inference time vs dropout passes',
            'dropout passes T',
            'ms per frame (median)',
            {m: [(x, y, nan, nan) for x, y in v.items()] for m, v in time_t.items()},
        ),
        'runtime_vs_bootstraps': _line_plot(
            'Inference time vs bootstraps',
            'bootstrap members K',
            'ms per frame (median)',
            {m: [(x, y, nan, nan) for x, y in v.items()] for m, v in time_k.items()},
        ),
    }
    deterministic = [s for s in summaries if s.method == 'deterministic']
    for name, value in (
        ('surprise_vs_risk_weight', 'mean_surprise'),
        ('actual_cost_vs_risk_weight', 'mean_actual_cost'),
    ):
        lambda_plot = plots[name]
        if lambda_plot is not None and deterministic:
            axes = lambda_plot.axes[0]
            axes.axhline(
                getattr(deterministic[0], value),
                color=COLOURS['deterministic'],
                ls='--',
                label='deterministic',
            )
            axes.legend()
    plots['reliability'] = _reliability(evaluation)
    return {name: figure for name, figure in plots.items() if figure is not None}


def _reliability(evaluation: Evaluation) -> Figure | None:
    """The reliability diagram: accuracy vs confidence per bin, one line per segmentation."""
    shown = [p for p in evaluation.perception if p.pixels and p.name != 'max_prob']
    if not shown:
        return None
    figure = Figure(figsize=(5, 5), layout='constrained')
    axes = figure.add_subplot()
    axes.plot([0, 1], [0, 1], 'k--', lw=1, label='perfect calibration')
    for p in shown:
        c = p.calibration
        filled = c.counts > 0
        axes.plot(
            c.confidence[filled],
            c.accuracy[filled],
            marker='o',
            label=f'{p.name} (ECE {p.ece:.3f})',
        )
    axes.set_title(f'Reliability ({shown[0].calibration.bins} bins)')
    axes.set_xlabel('confidence (top mean softmax probability)')
    axes.set_ylabel('pixel accuracy')
    axes.set_xlim(0, 1)
    axes.set_ylim(0, 1)
    axes.grid(alpha=0.3)
    axes.legend(fontsize='small')
    return figure


def _qualitative(evaluation: Evaluation) -> Figure | None:
    """The Figure-1-like panel: image, ground truth, each method's segmentation and V̂, paths."""
    frame = evaluation.figure
    if frame is None:
        return None
    images: list[tuple[str, NDArray[Any], str | None]] = [
        (f'image (frame {frame.index})', frame.image, None),
        ('ground truth', colorize(frame.gt_labels), None),
    ]
    for method in ('deterministic', 'dropout', 'bootstrap', 'combined'):
        seg = frame.segmentations.get(method)
        if seg is not None:
            images.append((f'segmentation: {TITLES[method]}', colorize(seg.labels), None))
            if method != 'deterministic':
                images.append((f'uncertainty V̂: {TITLES[method]}', seg.uncertainty, 'inferno'))
    count = len(images) + 2
    rows = -(-count // 3)
    figure = Figure(figsize=(12, 3.4 * rows), layout='constrained')
    panels = list(figure.subplots(rows, 3, squeeze=False).flat)
    for axes in panels:
        axes.set_axis_off()
    for axes, (caption, picture, colour_map) in zip(panels, images, strict=False):
        shown = axes.imshow(picture, cmap=colour_map)
        axes.set_title(caption)
        if colour_map is not None:
            figure.colorbar(shown, ax=axes, shrink=0.8)
    chosen = {s.method: s.setting for s in headline(evaluation)}
    path_panels = panels[len(images) : len(images) + 2]
    for axes, background, caption in zip(
        path_panels,
        (frame.image, colorize(frame.gt_labels)),
        ('paths of pair 0 over the image', 'paths over the ground truth'),
        strict=True,
    ):
        axes.imshow(background)
        axes.set_title(caption)
        for method, setting in chosen.items():
            path = frame.paths.get(setting)
            if path is not None:
                label = setting.label()
                axes.plot(path[:, 1], path[:, 0], color=COLOURS[method], lw=1.5, label=label)
        if frame.paths:
            path = next(iter(frame.paths.values()))
            axes.plot(*path[0, ::-1], 'wo', ms=6, mec='k')
            axes.plot(*path[-1, ::-1], 'w*', ms=10, mec='k')
    handles, labels = path_panels[0].get_legend_handles_labels()
    figure.legend(handles, labels, loc='outside lower center', ncols=len(labels) or 1)
    return figure


def _write_files(
    out_dir: Path,
    figures: dict[str, Figure],
    data: dict[str, Any],
    markdown: Callable[[Sequence[Path]], str],
    fields: Sequence[str],
    rows: Iterable[Sequence[object]],
) -> list[Path]:
    """Write the plots, report.json, report.md and paths.csv to ``out_dir``; return the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    plots: list[Path] = []
    for name, figure in figures.items():
        path = out_dir / f'{name}.png'
        figure.savefig(path, dpi=110)
        plots.append(path)
    json_path = out_dir / 'report.json'
    json_path.write_text(json.dumps(data, indent=2, allow_nan=False) + '\n')
    md_path = out_dir / 'report.md'
    md_path.write_text(markdown(plots))
    csv_path = out_dir / 'paths.csv'
    _write_csv(csv_path, fields, rows)
    return [json_path, md_path, csv_path, *plots]


def write_report(evaluation: Evaluation, out_dir: Path) -> list[Path]:
    """Write report.json, report.md, paths.csv and the plots to ``out_dir``; return the paths."""
    figures = _sweep_plots(evaluation)
    qualitative = _qualitative(evaluation)
    if qualitative is not None:
        figures['qualitative'] = qualitative
    return _write_files(
        out_dir,
        figures,
        report_json(evaluation),
        lambda plots: report_markdown(evaluation, plots),
        CSV_FIELDS,
        (_csv_row(r) for r in evaluation.records),
    )


# The flight report (riskaware-nav evaluate-flight)

FLIGHT_CSV_FIELDS = ('rule', *CSV_FIELDS)


def _frames_json(frames: FrameAccount) -> dict[str, Any]:
    return {
        'total': frames.total,
        'evaluated': frames.evaluated,
        'skipped': [
            {'index': s.index, 'stamp': s.stamp_ns, 'reason': s.reason} for s in frames.skipped
        ],
    }


def flight_report_json(evaluation: FlightEvaluation) -> dict[str, Any]:
    """Return the fused-map report as JSON-ready data: one result per fusion rule."""
    setting = evaluation.setting
    return {
        'bag': str(evaluation.bag),
        'settings': {
            'method': setting.method,
            'measure': setting.measure if setting.method != 'ground_truth' else None,
            'risk_weight': setting.risk_weight,
            'num_samples': setting.num_samples,
            'num_bootstraps': setting.num_bootstraps,
            'pairs': len(next(iter(evaluation.records.values()), [])),
            'seed': evaluation.seed,
            'min_distance_cells': evaluation.min_distance,
            'surprise': 'actual',
            'ci': 'bootstrap over paths',
            'baseline_rule': 'latest',
        },
        'machine': evaluation.machine,
        'frames': _frames_json(evaluation.frames),
        'frame_accuracy': evaluation.frame_accuracy,
        'projected_frame_accuracy': evaluation.projected_frame_accuracy,
        'results': [
            {
                'rule': r.rule,
                'fused_pixel_accuracy': r.accuracy,
                'coverage': r.coverage,
                'fuse_ms': evaluation.fuse_ms[r.rule],
                **_result_json(r.summary, 'latest'),
            }
            for r in evaluation.results
        ],
    }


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


def _fused_maps(evaluation: FlightEvaluation, uncertainty: bool) -> Figure:
    """The world truth beside each rule's fused labels (or V̂), with each rule's path of pair 0."""
    step = max(1, max(evaluation.world_labels.shape) // 800)  # at most ~800 pixels a side
    panels: list[tuple[str | None, str, NDArray[Any], str | None]] = [
        (None, 'world ground truth', colorize(evaluation.world_labels[::step, ::step]), None)
    ]
    for rule, fused in evaluation.maps.items():
        if uncertainty:
            panels.append((rule, f'{rule}: fused V̂', fused.uncertainty[::step, ::step], 'inferno'))
        else:
            labels = colorize(fused.labels[::step, ::step])
            panels.append((rule, f'{rule}: fused labels', labels, None))
    paths = {
        rule: records[0].result.path
        for rule, records in evaluation.records.items()
        if records and records[0].result.path is not None
    }
    colours = dict(
        zip(evaluation.records, ('#1f77b4', '#ff7f0e', '#2ca02c', '#d62728'), strict=False)
    )
    figure = Figure(figsize=(4.2 * len(panels), 4.6), layout='constrained')
    axes_row = figure.subplots(1, len(panels), squeeze=False)[0]
    for axes, (own, caption, picture, colour_map) in zip(axes_row, panels, strict=True):
        shown = axes.imshow(picture, cmap=colour_map)
        axes.set_title(caption)
        axes.set_axis_off()
        if colour_map is not None:
            figure.colorbar(shown, ax=axes, shrink=0.7)
        for rule, path in paths.items():
            if own in (None, rule):
                cells = path / step
                axes.plot(cells[:, 1], cells[:, 0], color=colours.get(rule), lw=1.5, label=rule)
                axes.plot(cells[0, 1], cells[0, 0], 'wo', ms=6, mec='k')
                axes.plot(cells[-1, 1], cells[-1, 0], 'w*', ms=10, mec='k')
    handles, labels = axes_row[0].get_legend_handles_labels()
    if labels:
        figure.legend(handles, labels, loc='outside lower center', ncols=len(labels))
    return figure


def write_flight_report(evaluation: FlightEvaluation, out_dir: Path) -> list[Path]:
    """Write the fused-map report.json, report.md, paths.csv and plots; return the paths."""
    return _write_files(
        out_dir,
        {
            'fused_maps': _fused_maps(evaluation, uncertainty=False),
            'fused_uncertainty': _fused_maps(evaluation, uncertainty=True),
        },
        flight_report_json(evaluation),
        lambda plots: flight_report_markdown(evaluation, plots),
        FLIGHT_CSV_FIELDS,
        (
            [rule, *_csv_row(record)]
            for rule, records in evaluation.records.items()
            for record in records
        ),
    )
