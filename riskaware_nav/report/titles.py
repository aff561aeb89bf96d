"""The methods' column titles, and the headline setting of each: the one nearest the paper's."""

from __future__ import annotations

from collections import defaultdict
from typing import TYPE_CHECKING

from riskaware_nav.evaluation import METHODS, REFERENCE, STOCHASTIC
from riskaware_nav.semantics.names import RISK_MEASURES

if TYPE_CHECKING:
    from collections.abc import Sequence

    from riskaware_nav.evaluation import Evaluation, MethodSummary

__all__ = ['TITLES', 'headline', 'title']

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


def _nearest_reference(summaries: Sequence[MethodSummary]) -> MethodSummary:
    def distance(s: MethodSummary) -> tuple[float, int, int]:
        t = abs(s.num_samples - REFERENCE.num_samples) if s.num_samples else 0
        k = abs(s.num_bootstraps - REFERENCE.num_bootstraps) if s.num_bootstraps else 0
        return abs(s.risk_weight - REFERENCE.risk_weight), t, k

    return min(summaries, key=distance)


def headline(evaluation: Evaluation) -> list[MethodSummary]:
    """Return one summary per method: the setting nearest the paper's λ = 8, T = K = 5.

    Settings of the paper's cost map C = L + λ·V̂ come first: a risk measure's
    (``expected_cost``, ``cvar``) only for a method that has no other.
    """
    by_method: dict[str, list[MethodSummary]] = defaultdict(list)
    for summary in evaluation.summaries:
        by_method[summary.method].append(summary)
    return [
        _nearest_reference(
            [s for s in by_method[m] if s.setting.measure not in RISK_MEASURES] or by_method[m]
        )
        for m in METHODS
        if m in by_method
    ]


def title(summary: MethodSummary) -> str:
    """Return the column title of a summary, e.g. ``Dropout (λ=8 T=5)``, ``Dropout κ=0 (T=5)``."""
    s = summary.setting
    name = TITLES[s.method]
    if s.method == 'ground_truth' or (
        s.method == 'deterministic' and s.measure not in RISK_MEASURES
    ):
        return name
    if s.base:
        name = f'{name} of {TITLES[s.base]}'
    rest = s.label().split(' ', 1)[1]
    if s.method in STOCHASTIC and s.risk_weight == 0:
        return f'{name} κ=0 (' + rest.replace('λ=0', '').strip() + ')'
    return f'{name} ({rest})'
