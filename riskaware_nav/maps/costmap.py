"""Cost maps: the paper's Eq. (1), and risk functionals of the class cost under the softmax.

:func:`risk_aware_cost` is C = L + λ·V̂. :func:`expected_cost` and :func:`cvar_cost` read the
class cost as a random variable: class c with the mean softmax probability Ô(p, c) (issue 25).
Both are in cost units (those of the class costs, Table I).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Iterable

    import numpy.typing as npt

__all__ = ['CostMapError', 'cvar_cost', 'expected_cost', 'risk_aware_cost']


class CostMapError(ValueError):
    """Inputs that do not make a cost map."""


def risk_aware_cost(
    class_cost: npt.ArrayLike,
    uncertainty: npt.ArrayLike,
    risk_weight: float,
    *,
    labels: npt.ArrayLike | None = None,
    non_traversable: Iterable[int] = (),
) -> npt.NDArray[np.float32]:
    """Return C(p) = L(p) + λ·V̂(p) (Eq. 1), float32, +inf on non-traversable cells.

    Args:
        class_cost: L, the cost of each cell's predicted class (H×W).
        uncertainty: V̂, the uncertainty of that cost (H×W).
        risk_weight: λ ≥ 0; 0 is the risk-neutral planner.
        labels: the predicted class of each cell (H×W); needed with ``non_traversable``.
        non_traversable: classes that get infinite cost ("in the real world ... assigned
            infinite cost", Table I).

    Raises:
        CostMapError: negative or non-finite λ, shapes that differ, NaN in L, NaN or inf in
            V̂, or ``non_traversable`` without ``labels``.

    """
    if not np.isfinite(risk_weight) or risk_weight < 0:
        raise CostMapError(f'risk_weight must be finite and >= 0, got {risk_weight}')
    cost = np.asarray(class_cost, dtype=np.float32)
    spread = np.asarray(uncertainty, dtype=np.float32)
    if cost.shape != spread.shape or cost.ndim != 2:
        raise CostMapError(
            f'class_cost {cost.shape} and uncertainty {spread.shape} must be the same H×W shape'
        )
    if np.isnan(cost).any():
        raise CostMapError('class_cost contains NaN')
    if not np.isfinite(spread).all():
        raise CostMapError('uncertainty contains NaN or infinite values')
    risk = cost + np.float32(risk_weight) * spread
    blocked = sorted(set(non_traversable))
    if blocked:
        if labels is None:
            raise CostMapError('non_traversable classes need the labels')
        label_map = np.asarray(labels)
        if label_map.shape != cost.shape:
            raise CostMapError(f'labels {label_map.shape} must have the shape {cost.shape}')
        risk[np.isin(label_map, blocked)] = np.inf
    return risk


def _checked_probs(
    probs: npt.ArrayLike, class_costs: npt.ArrayLike
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """C×H×W probabilities and C finite non-negative costs, as float64."""
    p = np.asarray(probs, dtype=np.float64)
    costs = np.asarray(class_costs, dtype=np.float64)
    if p.ndim != 3 or costs.shape != p.shape[:1]:
        raise CostMapError(
            f'need C×H×W probabilities and C class costs, got {p.shape} and {costs.shape}'
        )
    if not np.isfinite(costs).all() or (costs < 0).any():
        raise CostMapError(f'class costs must be finite and >= 0, got {costs.tolist()}')
    if not np.isfinite(p).all():
        raise CostMapError('probabilities contain NaN or infinite values')
    if (p < 0).any() or (np.abs(p.sum(axis=0) - 1) > 1e-3).any():
        raise CostMapError("probabilities must be >= 0 and sum to 1 over each cell's classes")
    return p, costs


def expected_cost(probs: npt.ArrayLike, class_costs: npt.ArrayLike) -> npt.NDArray[np.float32]:
    r"""Return E_p[L](p) = Σ_c Ô(p, c)·cost(c), the expected class cost per cell (H×W float32).

    probs: the C×H×W mean softmax Ô (each cell's probabilities sum to 1); class_costs: the C
    finite costs. In cost units; 1-pass or sampled alike (Ô of T passes or K members).

    Raises:
        CostMapError: shapes that do not fit, NaN/inf or negative values, or probabilities
            that do not sum to 1 (within 1e-3).

    """
    p, costs = _checked_probs(probs, class_costs)
    return np.asarray(np.einsum('c,chw->hw', costs, p), dtype=np.float32)


def cvar_cost(
    probs: npt.ArrayLike, class_costs: npt.ArrayLike, alpha: float
) -> npt.NDArray[np.float32]:
    r"""Return CVaR_α of the class cost per cell: the mean of its worst α of probability mass.

    With the classes sorted by cost, highest first, c_(1), c_(2), …, and P_k = Σ_{i ≤ k} Ô(p,
    c_(i)):

    .. math::

        \mathrm{CVaR}_\alpha(p) = \frac1\alpha \sum_k \mathrm{cost}(c_{(k)})\,
            \bigl(\min(P_k, \alpha) - \min(P_{k-1}, \alpha)\bigr).

    α ∈ (0, 1]: α = 1 is :func:`expected_cost`; α → 0 the costliest class of non-zero
    probability. Always ≥ E_p[L]. In cost units (H×W float32).

    Raises:
        CostMapError: α outside (0, 1], or probabilities :func:`expected_cost` refuses.

    """
    if not (isinstance(alpha, (int, float)) and 0 < alpha <= 1):
        raise CostMapError(f'alpha must be in (0, 1], got {alpha!r}')
    p, costs = _checked_probs(probs, class_costs)
    order = np.argsort(-costs, kind='stable')
    mass = np.minimum(np.cumsum(p[order], axis=0), alpha)
    tail = np.diff(mass, axis=0, prepend=0.0)
    return np.asarray(np.einsum('c,chw->hw', costs[order], tail) / alpha, dtype=np.float32)
