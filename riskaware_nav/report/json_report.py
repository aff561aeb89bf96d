"""``report.json``: an evaluation, or a flight's fused-map evaluation, as JSON-ready data."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES

if TYPE_CHECKING:
    from riskaware_nav.evaluation import (
        Evaluation,
        FlightEvaluation,
        FrameAccount,
        MethodSummary,
        Perception,
    )

__all__ = ['flight_report_json', 'report_json']


def _number(value: float) -> float | None:
    return None if math.isnan(value) else value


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
        'cvar_alpha': setting.cvar_alpha or None,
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
        'trimmed_mean_surprise': _number(summary.trimmed_surprise),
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
