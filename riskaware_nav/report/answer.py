"""The experiments' answer: λ and α chosen on validation frames, paired comparisons per domain.

Which cost map to choose and whether issue 25's goal is reached, as markdown and JSON.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from collections.abc import Sequence

    from riskaware_nav.evaluation import (
        Choice,
        Comparison,
        DomainAnswer,
        Evaluation,
        Goal,
        MethodSummary,
        Setting,
    )

__all__ = ['answer_json', 'answer_markdown', 'validation_markdown']


def _parameters(s: Setting) -> str:
    alpha = f'α={s.cvar_alpha:g} ' if s.measure == 'cvar' else ''
    return f'{alpha}λ={s.risk_weight:g}'


def validation_markdown(validation: Evaluation, choices: Sequence[Choice]) -> list[str]:
    """The validation sweep: each family's chosen member and its actual cost by parameter."""
    config = validation.config
    lines = [
        f'## λ and α chosen on validation frames only (`{validation.bag.name}`)',
        '',
        f'`{validation.bag.name}`: {validation.frames.evaluated} frames of a seed no scored bag '
        f'uses, {config.pairs} start/goal pairs per frame. Each family is swept on a coarse grid '
        'and the member with the lowest mean actual cost is chosen (ties: the smaller λ, then '
        'the larger α); the scored bags evaluate the chosen members. Units: V̂ of C = L + λ·V̂ '
        '(max_prob, dropout, bootstrap, combined) in cost units, so λ is unitless; '
        'E_Ô[L] (expected_cost) and E + λ·(CVaR_α − E) (cvar) in cost units, α the costliest '
        "share of a cell's probability mass.",
        '',
        '| Family | chosen | validation actual cost by parameter |',
        '|---|---|---|',
    ]
    for choice in choices:
        curve = ', '.join(f'{_parameters(s)}: {c:.0f}' for s, c in choice.validation_actual_cost)
        lines.append(f'| {choice.family} | {choice.setting.label()} | {curve} |')
    return [*lines, '']


def _delta(c: Comparison | None) -> str:
    if c is None:
        return '—'
    a = c.actual_cost
    mark = ' *' if a.high < 0 or a.low > 0 else ''
    return f'{a.mean:+.0f} [{a.low:+.0f}, {a.high:+.0f}]{mark}'


def _cost(s: MethodSummary | None) -> str:
    return '—' if s is None else f'{s.setting.label()} ({s.mean_actual_cost:.0f})'


def answer_markdown(domains: Sequence[DomainAnswer], goals: Sequence[Goal]) -> list[str]:
    """Per domain: the candidates by actual cost with their paired Δ; then the goal check."""
    lines = [
        '## The answer: which cost map to choose, per domain, by actual cost',
        '',
        'Candidates: the deterministic baseline, each family at its validation choice and the '
        'expected_cost maps, sorted by mean actual cost. Δ = paired mean difference of actual '
        'cost on the same start/goal pairs, 95% CI a cluster bootstrap over (bag, frame); '
        '* = the CI excludes 0. References: the one-pass max_prob at its chosen λ and the '
        'strongest placebo (lowest actual cost of the placebos evaluated).',
        '',
    ]
    for domain in domains:
        bags = ', '.join(f'`{b}`' for b in domain.bags)
        best = domain.choice
        lines += [
            f'### {domain.domain} ({bags})',
            '',
            f'max_prob: {_cost(domain.max_prob)}; placebo: {_cost(domain.placebo)}.',
            '',
        ]
        if best is not None:
            lines += [f'**Choose: {best.setting.label()}** (lowest mean actual cost here).', '']
        lines += [
            '| Cost map | Actual cost | Δ vs deterministic | Δ vs max_prob | Δ vs placebo '
            '| Surprise (mean / median) |',
            '|---|---|---|---|---|---|',
        ]
        for row in domain.rows:
            s = row.summary
            lines.append(
                f'| {row.setting.label()} | {s.mean_actual_cost:.0f} | '
                f'{_delta(s.vs_deterministic)} | {_delta(row.vs_max_prob)} | '
                f'{_delta(row.vs_placebo)} | {s.mean_surprise:.3f} / {s.median_surprise:.3f} |'
            )
        lines.append('')
    lines += [
        "## Issue 25's goal",
        '',
        'Gain = −Δ actual cost vs deterministic. Goal: pooled in-domain gain ≥ 2× the strongest '
        "placebo's, significantly cheaper than max_prob (paired, pooled in-domain) and a "
        'significant gain under the mild shift.',
        '',
        '| Cost map | gain | 2× placebo | cheaper than max_prob | mild-shift gain | reached |',
        '|---|---|---|---|---|---|',
    ]
    for goal in goals:
        mild = '—' if goal.mild_gain is None else 'yes' if goal.mild_gain else 'no'
        lines.append(
            f'| {goal.setting.label()} | {goal.gain:.0f} | {2 * goal.placebo_gain:.0f} | '
            f'{"yes" if goal.beats_max_prob else "no"} | {mild} | '
            f'{"**yes**" if goal.reached else "no"} |'
        )
    reached = [g.setting.label() for g in goals if g.reached]
    lines += [
        '',
        f'Reached by: {", ".join(reached)}.' if reached else 'No setting reaches the goal.',
        '',
    ]
    return lines


def _number(value: float) -> float | None:
    return None if math.isnan(value) else value


def _comparison(c: Comparison | None) -> dict[str, Any] | None:
    if c is None:
        return None
    a = c.actual_cost
    return {'mean': a.mean, 'ci95': [a.low, a.high], 'win_rate': c.win_rate, 'pairs': c.pairs}


def answer_json(
    choices: Sequence[Choice], domains: Sequence[DomainAnswer], goals: Sequence[Goal]
) -> dict[str, Any]:
    """The chosen parameters, each domain's candidates and the goal check, JSON-ready."""
    return {
        'validation_choices': [
            {
                'family': c.family,
                'setting': c.setting.label(),
                'risk_weight': c.setting.risk_weight,
                'cvar_alpha': c.setting.cvar_alpha or None,
                'validation_actual_cost': [
                    {
                        'risk_weight': s.risk_weight,
                        'cvar_alpha': s.cvar_alpha or None,
                        'mean_actual_cost': _number(cost),
                    }
                    for s, cost in c.validation_actual_cost
                ],
            }
            for c in choices
        ],
        'domains': [
            {
                'domain': d.domain,
                'bags': list(d.bags),
                'choice': None if d.choice is None else d.choice.setting.label(),
                'max_prob': None if d.max_prob is None else d.max_prob.setting.label(),
                'placebo': None if d.placebo is None else d.placebo.setting.label(),
                'candidates': [
                    {
                        'setting': r.setting.label(),
                        'mean_actual_cost': _number(r.summary.mean_actual_cost),
                        'mean_surprise': _number(r.summary.mean_surprise),
                        'vs_deterministic': _comparison(r.summary.vs_deterministic),
                        'vs_max_prob': _comparison(r.vs_max_prob),
                        'vs_placebo': _comparison(r.vs_placebo),
                    }
                    for r in d.rows
                ],
            }
            for d in domains
        ],
        'goal': [
            {
                'setting': g.setting.label(),
                'gain': _number(g.gain),
                'placebo_gain': _number(g.placebo_gain),
                'beats_max_prob': g.beats_max_prob,
                'mild_shift_gain': g.mild_gain,
                'reached': g.reached,
            }
            for g in goals
        ],
    }
