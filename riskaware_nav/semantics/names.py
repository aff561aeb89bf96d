"""The names the core accepts for its methods, uncertainty measures and precisions.

Plain constants without torch: the nodes' parameter tables (:mod:`riskaware_nav.nodes.tables`)
import them, and a planner or mapping node should not load torch to check a parameter.
"""

from __future__ import annotations

__all__ = ['MEASURES', 'METHODS', 'PRECISION_NAMES']

METHODS = ('deterministic', 'dropout', 'bootstrap', 'combined')
"""How the segmenter estimates confidence (:class:`riskaware_nav.perception.sampler.Segmenter`)."""

MEASURES = ('cost_std', 'entropy', 'mutual_information', 'cost_variance', 'max_prob')
"""Uncertainty measures V̂; ``cost_std`` (the paper's) is the default everywhere
(:func:`riskaware_nav.perception.uncertainty.confidence_estimate`).

- ``cost_std``: mean over classes c of the population std over t of ``cost[c]·O(p, c, t)``.
- ``cost_variance``: the same with the variance instead of the std (cost units squared).
- ``entropy``: predictive entropy H[Ô(p, ·)] of the mean softmax (nats).
- ``mutual_information``: BALD, H[Ô(p, ·)] − mean over t of H[O(p, ·, t)] (nats).
- ``max_prob``: L(p)·(1 − max over c of Ô(p, c)), the cost weighted by one minus the top
  probability (cost units; non-zero from a single, deterministic pass).
"""

PRECISION_NAMES = ('float32', 'float16', 'bfloat16')
"""Autocast precisions of the segmenter (:data:`riskaware_nav.perception.sampler.PRECISIONS`)."""
