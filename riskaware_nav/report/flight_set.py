"""The fused-map table over a set of flights (``riskaware-nav flight-experiments``)."""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pathlib import Path

    from riskaware_nav.evaluation.flight_set import FlightSetResult

__all__ = ['STRATA_VARIANTS', 'flight_set_json', 'flight_set_markdown', 'write_flight_set_report']

STRATA_VARIANTS = ('latest', 'log_probability', 'log_probability view_geometry')
"""The variants whose accuracy by views per cell the markdown shows (the JSON has all)."""


def _number(value: float) -> float | None:
    """JSON has no NaN: None instead."""
    return None if math.isnan(value) else value


def flight_set_json(result: FlightSetResult, run: dict[str, Any] | None = None) -> dict[str, Any]:
    """The choices, per-flight rows and pooled rows as JSON-ready data; ``run``: the machine."""
    s = result.setting
    return {
        'run': run or {},
        'settings': {
            'method': s.method,
            'num_samples': s.num_samples,
            'num_bootstraps': s.num_bootstraps,
            'pairs': result.pairs,
            'seed': result.seed,
            'ci': 'two-level bootstrap: flights, then paths within a flight',
        },
        'chosen_on_held_out': {
            name: {
                'view_weight': c.view_weight,
                'risk_weight': c.risk_weight,
                'held_out_actual_to_optimal': c.score,
                'view_geometry': c.view_geometry,
            }
            for name, c in result.choices.items()
        },
        'held_out_view_geometry': [
            {'variant': v, 'view_geometry': g, 'fused_accuracy': a}
            for v, g, a in result.geometry_search
        ],
        'held_out_search': [
            {'variant': v, 'view_weight': t, 'risk_weight': w, 'actual_to_optimal': _number(r)}
            for v, t, w, r in result.search
        ],
        'warnings': result.warnings,
        'flights': [
            {
                **{k: _number(v) if isinstance(v, float) else v for k, v in r._asdict().items()},
                'by_views': [
                    {k: _number(v) if isinstance(v, float) else v for k, v in s._asdict().items()}
                    for s in r.by_views
                ],
            }
            for r in result.rows
        ],
        'pooled': [
            {
                'variant': p.variant,
                **{
                    key: dict(
                        zip(('mean', 'low', 'high'), map(_number, getattr(p, key)), strict=True)
                    )
                    for key in (
                        'accuracy_gain',
                        'frame_gain',
                        'cell_frame_gain',
                        'to_optimal',
                        'underestimated',
                        'delta',
                    )
                },
            }
            for p in result.pooled
        ],
    }


def _f(value: float, digits: int = 3) -> str:
    return '–' if math.isnan(value) else f'{value:.{digits}f}'


def _ci(triple: tuple[float, float, float], digits: int = 2, sign: str = '') -> str:
    mean, low, high = triple
    if math.isnan(mean):
        return '–'
    return f'{mean:{sign}.{digits}f} [{low:{sign}.{digits}f}, {high:{sign}.{digits}f}]'


def flight_set_markdown(result: FlightSetResult) -> str:
    """``report.md``: the held-out choices, the per-flight table and the pooled rows."""
    s = result.setting
    tried: dict[str, list[str]] = {}
    for name, setting, accuracy in result.geometry_search:
        tried.setdefault(name, []).append(f'{"on" if setting else "off"} {accuracy:.4f}')
    choices = '; '.join(
        f'{name}: τ = {c.view_weight:g}, λ = {c.risk_weight:g} (held-out actual ÷ optimum '
        f'{c.score:.2f})'
        + (
            f', view_geometry {"on" if c.view_geometry else "off"} (held-out fused accuracy '
            f'{", ".join(tried[name])})'
            if name in tried
            else ''
        )
        for name, c in result.choices.items()
    )
    lines = [
        f'# Fused maps over {len({r.flight for r in result.rows})} scored flights: {s.label()}',
        '',
        f'{result.pairs} long start/goal pairs per flight (seed {result.seed}), the same for '
        'every variant of a flight, planned on its fused C (unknown cells impassable); '
        'expected E = Σ the planned-on mean cost (L, or E_post[L]), actual A = Σ the '
        "world's ground-truth class cost. Chosen on held-out flights only: view_geometry "
        '(higher mean fused accuracy), then τ and λ (least mean actual ÷ optimum): '
        f'{choices}.',
        '',
    ]
    if result.warnings:
        lines += [f'**Warning: fewer pairs than asked on {len(result.warnings)} flights.**', '']
        lines += [f'- {w}' for w in result.warnings] + ['']
    lines += [
        '| flight | variant | per-frame acc. (projected; each cell once) | fused acc. | '
        'coverage | pairs | '
        'actual | expected | actual ÷ optimum | ÷ covered optimum | underestimated | '
        'path bias | map bias | Δ actual vs latest [95 % CI over paths] | A − E from |',
        '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|',
    ]
    for r in result.rows:
        delta = (
            '–'
            if r.variant in ('latest', 'frames_truth')
            else f'{r.delta:+.0f} [{r.delta_low:+.0f}, {r.delta_high:+.0f}]'
        )
        pairs = f'{r.pairs}' + (
            '' if r.pairs == r.requested_pairs else f' of {r.requested_pairs} ⚠'
        )
        lines.append(
            f'| {r.flight} | {r.variant} | {_f(r.frame_accuracy)} '
            f'({_f(r.projected_frame_accuracy)}; {_f(r.cell_frame_accuracy)}) | '
            f'{_f(r.accuracy)} | {_f(r.coverage, 2)} | '
            f'{pairs} | {r.actual:.0f} | '
            f'{r.expected:.0f} | {_f(r.to_optimal, 2)} | {_f(r.to_covered, 2)} | '
            f'{100 * r.underestimated:.0f} % | {r.path_bias:+.2f} | {r.map_bias:+.2f} | {delta} | '
            f'{r.surprises} |'
        )
    lines += [
        '',
        'Pooled over the scored flights (each flight counts once; 95 % CI: a two-level bootstrap, '
        'flights then paths within a flight; the accuracy gain over flights only):',
        '',
        '| variant | fused acc. − latest | fused − per-frame acc. (projected) | '
        'fused − per-frame acc. (each cell once) | actual ÷ optimum | underestimated paths | '
        'Δ actual vs latest |',
        '|---|---|---|---|---|---|---|',
    ]
    for p in result.pooled:
        lines.append(
            f'| {p.variant} | {_ci(p.accuracy_gain, 3, "+")} | {_ci(p.frame_gain, 3, "+")} | '
            f'{_ci(p.cell_frame_gain, 3, "+")} | {_ci(p.to_optimal)} | '
            f'{_ci(p.underestimated)} | {_ci(p.delta, 0, "+")} |'
        )
    lines += [
        '',
        'Accuracy by the views of a cell (share of the covered cells: per-frame accuracy, each '
        'cell once → fused accuracy):',
        '',
        '| flight | variant | '
        + ' | '.join(
            f'{s.views} view{"s" if s.views > 1 else ""}'
            + (' or more' if k == len(result.rows[0].by_views) - 1 else '')
            for k, s in enumerate(result.rows[0].by_views)
        )
        + ' |',
        '|---|---|' + '---|' * len(result.rows[0].by_views),
    ]
    lines += [
        f'| {r.flight} | {r.variant} | '
        + ' | '.join(
            f'{100 * s.share:.0f} %: {_f(s.frame_accuracy)} → {_f(s.accuracy)}' for s in r.by_views
        )
        + ' |'
        for r in result.rows
        if r.variant in STRATA_VARIANTS
    ]
    lines += [
        '',
        "`frames_truth`: the frames' own ground-truth labels fused (`latest`, λ = 0): what "
        'projection and resampling alone cost. `…, flipped`: a variant that tried '
        'view_geometry, at its τ and λ with view_geometry the other way (not a choice: what '
        'view_geometry alone changes). Per-frame accuracy projected: every view of a '
        'cell counts (cells seen by many frames weigh more); each cell once: the mean of its '
        "views' accuracy, weighted like the fused accuracy. ÷ covered optimum: over the "
        'optimal path that stays inside the covered cells. Path bias Σ(E − A)/ΣA along the '
        'paths; map bias the same over all covered cells: a path bias far below the map bias '
        'is the planner '
        "choosing the cells whose cost the map underestimates (the optimizer's curse). A − E "
        'from: the two world class → fused class pairs of the path cells holding most of '
        'Σ(A − E) along the paths.',
    ]
    return '\n'.join(lines) + '\n'


def write_flight_set_report(
    result: FlightSetResult, out: Path, run: dict[str, Any] | None = None
) -> tuple[Path, Path]:
    """Write ``flight_set.json`` and ``flight_set.md`` into ``out``; return their paths.

    ``run``: how it ran (machine, minutes), in the JSON and at the end of the markdown.
    """
    out.mkdir(parents=True, exist_ok=True)
    data, text = out / 'flight_set.json', out / 'flight_set.md'
    data.write_text(json.dumps(flight_set_json(result, run), indent=2) + '\n')
    machine = [f'- {key}: {value}' for key, value in (run or {}).items()]
    text.write_text(
        flight_set_markdown(result)
        + ('\n## Run\n\n' + '\n'.join(machine) + '\n' if machine else '')
    )
    return data, text
