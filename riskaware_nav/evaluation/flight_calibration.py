"""A fused map's cost calibrated against the world: P(world class | fused class, V̂ bin).

Counted on held-out flights (:func:`fit_calibration`), it gives each covered cell the mean and
standard deviation of the world's class cost given what the map says there
(:func:`calibrated_planning`): a correction of a map's systematic errors, planned on as
C = E[L] + λ·std[L]. Evaluation only: it needs the world's truth.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from riskaware_nav.semantics.classes import IGNORE_LABEL

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from riskaware_nav.maps.fusion import FusedMap

__all__ = ['UNCERTAINTY_EDGES', 'calibrated_planning', 'fit_calibration']

UNCERTAINTY_EDGES = (1.0, 5.0, 20.0)
"""V̂ bins (cost units) of the calibrated variant: P(true class | fused class, V̂ bin)."""


def fit_calibration(
    maps: Sequence[tuple[FusedMap, NDArray[np.uint8]]], num_classes: int
) -> NDArray[np.float64]:
    """P(world class | fused class, V̂ bin), classes × bins × classes, from fused maps and truth.

    Counted over the covered labelled cells of held-out flights; one pseudo-count on the fused
    class itself, so a (class, bin) never seen keeps its own class.
    """
    bins = len(UNCERTAINTY_EDGES) + 1
    counts = np.zeros((num_classes, bins, num_classes), np.float64)
    counts[np.arange(num_classes), :, np.arange(num_classes)] = 1.0
    for fused, truth in maps:
        cells = fused.known() & (truth != IGNORE_LABEL)
        b = np.digitize(fused.uncertainty[cells], UNCERTAINTY_EDGES)
        np.add.at(counts, (fused.labels[cells], b, truth[cells]), 1.0)
    table: NDArray[np.float64] = counts / counts.sum(axis=2, keepdims=True)
    return table


def calibrated_planning(
    fused: FusedMap, table: NDArray[np.float64], risk_weight: float
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """C = E[L] + λ·std[L] under P(world class | fused class, V̂ bin); and E[L] (expected)."""
    costs = np.asarray(fused.class_costs, np.float64)
    mean = table @ costs
    std = np.sqrt(np.maximum(table @ costs**2 - mean**2, 0.0))
    known = fused.known()
    labels = np.where(known, fused.labels, 0)
    b = np.digitize(np.nan_to_num(fused.uncertainty), UNCERTAINTY_EDGES)
    expected = np.where(known, mean[labels, b], np.nan).astype(np.float32)
    cost = np.where(known, mean[labels, b] + risk_weight * std[labels, b], np.inf)
    return cost.astype(np.float32), expected
