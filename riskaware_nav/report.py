"""The evaluation report: ``report.json``, ``report.md``, ``paths.csv`` and matplotlib plots."""

from __future__ import annotations

import csv
import json
import math
from collections import defaultdict
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure

from riskaware_nav.classes import AEROSCAPES_CLASSES, colorize
from riskaware_nav.evaluation import METHODS, REFERENCE

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence
    from pathlib import Path

    from numpy.typing import NDArray

    from riskaware_nav.evaluation import Evaluation, MethodSummary

__all__ = [
    'headline',
    'report_json',
    'report_markdown',
    'summary_table',
    'title',
    'write_report',
]

TITLES = {
    'ground_truth': 'Ground Truth',
    'deterministic': 'Deterministic',
    'dropout': 'Dropout',
    'bootstrap': 'Bootstraps',
    'combined': 'Combined',
}
COLOURS = {
    'ground_truth': '#2ca02c',
    'deterministic': '#d62728',
    'dropout': '#1f77b4',
    'bootstrap': '#ff7f0e',
    'combined': '#9467bd',
}


def _number(value: float) -> float | None:
    return None if math.isnan(value) else value


def _fmt(value: float, digits: int = 3) -> str:
    return '–' if math.isnan(value) else f'{value:.{digits}f}'


def _ci(low: float, high: float) -> str:
    return '–' if math.isnan(low) else f'[{low:.3f}, {high:.3f}]'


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
        },
        'machine': evaluation.machine,
        'models': evaluation.models,
        'frames': {
            'total': evaluation.frames.total,
            'evaluated': evaluation.frames.evaluated,
            'skipped': [
                {'index': s.index, 'stamp': s.stamp_ns, 'reason': s.reason}
                for s in evaluation.frames.skipped
            ],
        },
        'results': [_result_json(s) for s in evaluation.summaries],
    }


def _result_json(summary: MethodSummary) -> dict[str, Any]:
    difference = summary.vs_deterministic
    return {
        'method': summary.method,
        'risk_weight': summary.risk_weight,
        'samples': summary.samples,
        'num_samples': summary.num_samples,
        'num_bootstraps': summary.num_bootstraps,
        'frames': summary.frames,
        'mean_expected_cost': _number(summary.mean_expected_cost),
        'mean_actual_cost': _number(summary.mean_actual_cost),
        'mean_surprise': _number(summary.mean_surprise),
        'ci95': [_number(v) for v in summary.ci95],
        'vs_deterministic': None
        if difference is None
        else {
            'mean_difference': difference.mean,
            'ci95': [difference.low, difference.high],
        },
        'paths': summary.paths,
        'failed_paths': summary.failed_paths,
        'inference_ms': _number(summary.inference_ms),
    }


# report.md


def summary_table(evaluation: Evaluation) -> str:
    """Return the paper's Table I for this evaluation, as a Markdown table."""
    rows = headline(evaluation)
    header = ['Measure', *(title(s) for s in rows)]
    lines = [
        '| ' + ' | '.join(header) + ' |',
        '|' + '---|' * len(header),
        '| Expected cost | ' + ' | '.join(_fmt(s.mean_expected_cost) for s in rows) + ' |',
        '| Actual cost | ' + ' | '.join(_fmt(s.mean_actual_cost) for s in rows) + ' |',
        '| Surprise factor | ' + ' | '.join(_fmt(s.mean_surprise) for s in rows) + ' |',
        '| 95% CI | ' + ' | '.join(_ci(*s.ci95) for s in rows) + ' |',
        '| Δ surprise vs deterministic [95% CI] | '
        + ' | '.join(_difference(s) for s in rows)
        + ' |',
        '| Failed paths | ' + ' | '.join(f'{s.failed_paths}/{s.paths}' for s in rows) + ' |',
    ]
    return '\n'.join(lines)


def title(summary: MethodSummary) -> str:
    """Return the column title of a summary, e.g. ``Dropout (λ=8 T=5)``."""
    name = TITLES[summary.method]
    if summary.method in ('ground_truth', 'deterministic'):
        return name
    return f'{name} (' + summary.setting.label().split(' ', 1)[1] + ')'


def _difference(summary: MethodSummary) -> str:
    d = summary.vs_deterministic
    if d is None:
        return '–'
    return f'{d.mean:+.3f} [{d.low:+.3f}, {d.high:+.3f}]'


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
        'Surprise = |expected − actual| / actual per path, expected = Σ L(p) (cost of the '
        'predicted class) and actual = Σ cost of the ground-truth class along the path planned '
        'on C = L + λ·V̂; the mean is over all paths (a mean of ratios), the 95% CI a bootstrap '
        'over paths, Δ the paired difference to the deterministic baseline on the same pairs.',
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
        '| Method | λ | T | K | Paths | Failed | Expected | Actual | Surprise | 95% CI '
        '| Δ vs deterministic [95% CI] | Inference ms (median) |',
        '|---|---|---|---|---|---|---|---|---|---|---|---|',
    ]
    for s in evaluation.summaries:
        lines.append(
            f'| {s.method} | {s.risk_weight:g} | {s.num_samples or "–"} | '
            f'{s.num_bootstraps or "–"} | {s.paths} | {s.failed_paths} | '
            f'{_fmt(s.mean_expected_cost)} | {_fmt(s.mean_actual_cost)} | '
            f'{_fmt(s.mean_surprise)} | {_ci(*s.ci95)} | {_difference(s)} | '
            f'{_fmt(s.inference_ms, 1)} |'
        )
    lines += ['', '## Frames', '']
    if frames.skipped:
        lines += ['| Frame | Stamp (ns) | Skipped because |', '|---|---|---|']
        lines += [f'| {s.index} | {s.stamp_ns} | {s.reason} |' for s in frames.skipped]
    else:
        lines.append(f'All {frames.total} frames were evaluated.')
    if plots:
        lines += ['', '## Plots', '']
        lines += [f'![{p.stem}]({p.name})' for p in plots]
    lines += ['', '## Machine and models', '']
    lines += [f'- {key}: {value}' for key, value in evaluation.machine.items()]
    lines += [f'- {key}: {value}' for key, value in evaluation.models.items()]
    return '\n'.join(lines) + '\n'


# paths.csv

CSV_FIELDS = (
    'frame',
    'stamp_ns',
    'method',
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


def _write_csv(evaluation: Evaluation, path: Path) -> None:
    with path.open('w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(CSV_FIELDS)
        for record in evaluation.records:
            r, s = record.result, record.setting
            writer.writerow(
                [
                    record.frame_index,
                    record.stamp_ns,
                    s.method,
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
            )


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
    by_t: dict[str, list[tuple[float, float, float, float]]] = defaultdict(list)
    by_k: dict[str, list[tuple[float, float, float, float]]] = defaultdict(list)
    time_t: dict[str, dict[int, float]] = defaultdict(dict)
    time_k: dict[str, dict[int, float]] = defaultdict(dict)
    for s in summaries:
        if s.method in ('ground_truth', 'deterministic'):
            continue
        t = f' T={s.num_samples}' if s.num_samples else ''
        k = f' K={s.num_bootstraps}' if s.num_bootstraps else ''
        by_lambda[f'{s.method}{t}{k}'].append(_surprise_point(s.risk_weight, s))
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
    lambda_plot = plots['surprise_vs_risk_weight']
    if lambda_plot is not None and deterministic:
        axes = lambda_plot.axes[0]
        axes.axhline(
            deterministic[0].mean_surprise,
            color=COLOURS['deterministic'],
            ls='--',
            label='deterministic',
        )
        axes.legend()
    return {name: figure for name, figure in plots.items() if figure is not None}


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


def write_report(evaluation: Evaluation, out_dir: Path) -> list[Path]:
    """Write report.json, report.md, paths.csv and the plots to ``out_dir``; return the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    plots: list[Path] = []
    figures = _sweep_plots(evaluation)
    qualitative = _qualitative(evaluation)
    if qualitative is not None:
        figures['qualitative'] = qualitative
    for name, figure in figures.items():
        path = out_dir / f'{name}.png'
        figure.savefig(path, dpi=110)
        plots.append(path)
    json_path = out_dir / 'report.json'
    json_path.write_text(json.dumps(report_json(evaluation), indent=2, allow_nan=False) + '\n')
    md_path = out_dir / 'report.md'
    md_path.write_text(report_markdown(evaluation, plots))
    csv_path = out_dir / 'paths.csv'
    _write_csv(evaluation, csv_path)
    return [json_path, md_path, csv_path, *plots]
