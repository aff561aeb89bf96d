"""The report's matplotlib figures: sweeps, reliability, the qualitative panel and fused maps."""

from __future__ import annotations

import math
from collections import defaultdict
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure

from riskaware_nav.evaluation import perception_name
from riskaware_nav.report.titles import TITLES, headline
from riskaware_nav.semantics.classes import colorize

if TYPE_CHECKING:
    from collections.abc import Mapping

    from numpy.typing import NDArray

    from riskaware_nav.evaluation import Calibration, Evaluation, FlightEvaluation, MethodSummary

__all__ = ['COLOURS', 'fused_maps', 'qualitative', 'reliability_figure', 'sweep_plots']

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


def sweep_plots(evaluation: Evaluation) -> dict[str, Figure]:
    """Surprise and actual cost vs λ, surprise and runtime vs T and K, and reliability, by name."""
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
    return reliability_figure({p.name: p.calibration for p in shown})


def reliability_figure(curves: Mapping[str, Calibration], title: str = 'Reliability') -> Figure:
    """A reliability diagram: accuracy vs mean confidence per bin, one line per named curve."""
    figure = Figure(figsize=(5, 5), layout='constrained')
    axes = figure.add_subplot()
    axes.plot([0, 1], [0, 1], 'k--', lw=1, label='perfect calibration')
    for name, c in curves.items():
        filled = c.counts > 0
        axes.plot(
            c.confidence[filled],
            c.accuracy[filled],
            marker='o',
            label=f'{name} (ECE {c.ece:.3f})',
        )
    bins = next(iter(curves.values())).bins if curves else 0
    axes.set_title(f'{title} ({bins} bins)')
    axes.set_xlabel('confidence (top mean softmax probability)')
    axes.set_ylabel('pixel accuracy')
    axes.set_xlim(0, 1)
    axes.set_ylim(0, 1)
    axes.grid(alpha=0.3)
    axes.legend(fontsize='small')
    return figure


def qualitative(evaluation: Evaluation) -> Figure | None:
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


def fused_maps(evaluation: FlightEvaluation, uncertainty: bool) -> Figure:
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
