"""A fused map's accuracy beside the per-frame accuracy over the same cells, by views per cell.

The projected per-frame accuracy counts every view of a cell, so cells seen by many frames weigh
more in it than in the fused accuracy, which counts each covered cell once: where those cells are
easier (or harder) than the rest, the two differ whatever fusion does. Each cell once
(:func:`cell_frame_accuracy`), and split by the number of views of a cell (:func:`by_views`),
the two compare like with like.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from riskaware_nav.semantics.classes import IGNORE_LABEL

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from riskaware_nav.evaluation.flight import FlightViews

__all__ = ['VIEW_STRATA', 'Stratum', 'by_views', 'cell_frame_accuracy']

VIEW_STRATA = (1, 2, 3, 4)
"""The strata: cells seen by 1, 2, 3, and 4 or more views."""


class Stratum(NamedTuple):
    """The covered labelled cells seen by ``views`` views (the last stratum: or more).

    ``share``: of the covered labelled cells; ``frame_accuracy``: the mean over its cells of
    their views' accuracy; ``accuracy``: the fused labels' (NaN where the stratum is empty).
    """

    views: int
    share: float
    frame_accuracy: float
    accuracy: float


def _cells(observed: FlightViews) -> tuple[NDArray[np.int32], NDArray[np.float64]]:
    """Per world cell its views (0 where unseen or unlabelled) and their share labelled right."""
    views, right = observed.view_counts()
    views[observed.flight.world_labels == IGNORE_LABEL] = 0
    return views, right / np.maximum(views, 1)


def cell_frame_accuracy(observed: FlightViews) -> float:
    """The projected per-frame accuracy with each covered labelled cell once (its views' mean)."""
    views, right = _cells(observed)
    return float(right[views > 0].mean()) if (views > 0).any() else math.nan


def by_views(observed: FlightViews, labels: NDArray[np.uint8]) -> list[Stratum]:
    """Per :data:`VIEW_STRATA` stratum: its share, per-frame and fused (``labels``) accuracy."""
    views, right = _cells(observed)
    views[labels == IGNORE_LABEL] = 0  # the fused map's own cells: as its accuracy counts them
    correct = labels == observed.flight.world_labels
    total = max(int(np.count_nonzero(views)), 1)
    strata = []
    for k, least in enumerate(VIEW_STRATA):
        cells = views >= least if k == len(VIEW_STRATA) - 1 else views == least
        n = int(np.count_nonzero(cells))
        strata.append(
            Stratum(
                least,
                n / total,
                float(right[cells].mean()) if n else math.nan,
                float(correct[cells].mean()) if n else math.nan,
            )
        )
    return strata
