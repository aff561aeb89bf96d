"""The risk-aware cost map of the paper's Eq. (1)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Iterable

    import numpy.typing as npt

__all__ = ['CostMapError', 'risk_aware_cost']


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
