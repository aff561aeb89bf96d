"""Fusion of projected frames into one persistent map, per rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from riskaware_nav.classes import IGNORE_LABEL
from riskaware_nav.fusion import FusedMap, FusionError
from riskaware_nav.grid import MapGeometry
from riskaware_nav.projection import Projection, Window

AREA = MapGeometry(4, 4, 1.0, 0.0, 0.0)
COSTS = np.array([20.0, 5.0, math.inf], np.float32)  # class 2 is not traversable


CORNER = Window(0, 0, 2, 2)


def frame(label: int, uncertainty: float, window: Window = CORNER) -> Projection:
    shape = (window.rows, window.cols)
    layers = (label, [20.0, 5.0, 7.0][label], uncertainty, 1.0)  # the last: seen
    return Projection(window, np.tile(np.float32(layers), (*shape, 1)))


def test_cells_never_seen_are_unknown_and_cost_the_unknown_cost() -> None:
    fused = FusedMap(AREA, 'latest', COSTS)
    fused.fuse(frame(0, 1.0))
    assert fused.coverage() == pytest.approx(4 / 16)
    assert fused.labels[3, 3] == IGNORE_LABEL and math.isnan(fused.uncertainty[3, 3])
    assert np.isposinf(fused.cost(8.0)[3, 3])
    assert fused.cost(8.0, unknown_cost=500.0)[3, 3] == 500.0
    assert fused.cost(8.0)[0, 0] == pytest.approx(28.0)


def test_latest_keeps_the_newest_frame() -> None:
    fused = FusedMap(AREA, 'latest', COSTS)
    fused.fuse(frame(0, 1.0))
    fused.fuse(frame(1, 9.0))
    assert fused.labels[0, 0] == 1 and fused.uncertainty[0, 0] == 9.0


def test_min_uncertainty_keeps_the_most_certain_frame() -> None:
    fused = FusedMap(AREA, 'min_uncertainty', COSTS)
    fused.fuse(frame(0, 1.0))
    fused.fuse(frame(1, 9.0))
    fused.fuse(frame(1, 2.0, Window(1, 1, 2, 2)))
    assert fused.labels[0, 0] == 0 and fused.uncertainty[0, 0] == 1.0
    assert fused.labels[2, 2] == 1  # only the last frame saw it


def test_bayesian_weighs_votes_by_confidence_and_widens_uncertainty_on_disagreement() -> None:
    fused = FusedMap(AREA, 'bayesian', COSTS)
    fused.fuse(frame(0, 0.0))  # w = 1
    fused.fuse(frame(1, 3.0))  # w = 0.1
    fused.fuse(frame(1, 3.0))  # w = 0.1: class 0 still wins, 1 against 0.2
    assert fused.labels[0, 0] == 0 and fused.class_cost[0, 0] == 20.0
    w = np.array([1.0, 0.1, 0.1])
    mean = (w @ [20.0, 5.0, 5.0]) / w.sum()
    variance = (w @ [400.0, 34.0, 34.0]) / w.sum() - mean**2
    assert fused.uncertainty[0, 0] == pytest.approx(math.sqrt(variance), rel=1e-5)
    for _ in range(10):
        fused.fuse(frame(1, 3.0))
    assert fused.labels[0, 0] == 1 and fused.class_cost[0, 0] == 5.0


def test_a_class_not_to_be_traversed_costs_infinity_in_every_rule() -> None:
    for rule in ('latest', 'min_uncertainty', 'bayesian'):
        fused = FusedMap(AREA, rule, COSTS)
        fused.fuse(frame(2, 1.0))
        assert np.isposinf(fused.cost(8.0)[0, 0]), rule


def test_invalid_cells_and_bad_layers_leave_the_map_alone() -> None:
    fused = FusedMap(AREA, 'latest', COSTS)
    projection = frame(0, 1.0)
    projection.stack[0, 0, -1] = 0.0  # not seen
    projection.layers[2][0, 1] = np.nan
    assert fused.fuse(projection) == 2
    assert fused.labels[0, 0] == IGNORE_LABEL and fused.labels[0, 1] == IGNORE_LABEL


def test_memory_is_fixed_by_the_area() -> None:
    assert FusedMap(AREA, 'latest', COSTS).nbytes == 16 * 9
    assert FusedMap(AREA, 'bayesian', COSTS).nbytes == 16 * (9 + 4 * 16)  # 3 + 3 padded


def test_an_unknown_rule_is_refused() -> None:
    with pytest.raises(FusionError, match="unknown fusion rule 'mean'"):
        FusedMap(AREA, 'mean', COSTS)
