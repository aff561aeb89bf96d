"""The names the core accepts for its methods, uncertainty measures and precisions.

Plain constants without torch: the nodes' parameter tables (:mod:`riskaware_nav.nodes.tables`)
import them, and a planner or mapping node should not load torch to check a parameter.
"""

from __future__ import annotations

__all__ = ['MEASURES', 'METHODS', 'PRECISION_NAMES', 'RISK_MEASURES']

METHODS = ('deterministic', 'dropout', 'bootstrap', 'combined')
"""How the segmenter estimates confidence (:class:`riskaware_nav.perception.sampler.Segmenter`)."""

MEASURES = (
    'cost_std',
    'entropy',
    'mutual_information',
    'cost_variance',
    'max_prob',
    'expected_cost',
    'cvar',
)
"""Uncertainty measures V̂; ``cost_std`` (the paper's) is the default everywhere
(:func:`riskaware_nav.perception.uncertainty.confidence_estimate`).

- ``cost_std``: mean over classes c of the population std over t of ``cost[c]·O(p, c, t)``.
- ``cost_variance``: the same with the variance instead of the std (cost units squared).
- ``entropy``: predictive entropy H[Ô(p, ·)] of the mean softmax (nats).
- ``mutual_information``: BALD, H[Ô(p, ·)] − mean over t of H[O(p, ·, t)] (nats).
- ``max_prob``: L(p)·(1 − max over c of Ô(p, c)), the cost weighted by one minus the top
  probability (cost units; non-zero from a single, deterministic pass).
- ``expected_cost`` and ``cvar`` (:data:`RISK_MEASURES`) change L as well: see there.
"""

RISK_MEASURES = ('expected_cost', 'cvar')
"""Measures that read the class cost as a random variable under Ô (issue 25), in cost units.

With them L(p) is the expected class cost E_Ô[cost] = Σ_c Ô(p, c)·cost(c), not the cost of
the argmax class, and V̂ is 0 (``expected_cost``: C = E_Ô[cost] for every λ) or
CVaR_α − E_Ô[cost] ≥ 0 (``cvar``: C = E + λ·(CVaR_α − E), so λ = 1 plans on CVaR_α, the mean of
the costliest α of the probability mass; α is ``cvar_alpha``). One pass or sampled alike
(:func:`riskaware_nav.maps.expected_cost`, :func:`riskaware_nav.maps.cvar_cost`).
"""

PRECISION_NAMES = ('float32', 'float16', 'bfloat16')
"""Autocast precisions of the segmenter (:data:`riskaware_nav.perception.sampler.PRECISIONS`)."""
