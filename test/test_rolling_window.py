"""A fused map whose window follows the UAV (a rolling window): shifts, memory, a long flight."""

from __future__ import annotations

import gc
import math
import tracemalloc

import numpy as np
import pytest

from riskaware_nav.maps.fusion import FusedMap, FusionError, centred_area, quantise_probabilities
from riskaware_nav.maps.grid import MapGeometry
from riskaware_nav.maps.projection import (
    CameraModel,
    camera_pose,
    look_rotation,
    quaternion_of,
    view_ground,
)
from riskaware_nav.semantics.classes import IGNORE_LABEL

COSTS = np.array([20.0, 5.0, 90.0], np.float32)
CAMERA = CameraModel(20.0, 20.0, 9.5, 9.5, 20, 20)  # 20 × 20 pixels of 1 m from 20 m


def views(fused: FusedMap, x: float, y: float, seed: int) -> int:
    """Fuse one nadir view from 20 m over (x, y), of random class probabilities."""
    pose = camera_pose([x, y, 20.0], quaternion_of(look_rotation(math.pi / 2, 0.0)))
    rng = np.random.default_rng(seed)
    quanta = quantise_probabilities(rng.dirichlet(np.ones(3), (20, 20)))
    return fused.fuse(view_ground(CAMERA, pose, fused.area, max_range=1e3), quanta)


def ground_of(area: MapGeometry) -> tuple[np.ndarray, np.ndarray]:
    """The map-frame (x, y) of every cell centre, in whole cells (integers)."""
    rows, cols = np.mgrid[0 : area.height, 0 : area.width]
    x = np.rint(area.origin_x / area.resolution) + cols
    y = np.rint(area.origin_y / area.resolution) + area.height - 1 - rows
    return x.astype(np.int64), y.astype(np.int64)


def test_a_move_keeps_every_cell_at_its_ground_point_and_enters_unknown_ones() -> None:
    area = MapGeometry(30, 40, 1.0, 0.0, 0.0)
    fused = FusedMap(area, 'log_probability', COSTS)
    rng = np.random.default_rng(4)
    for step in range(12):
        views(
            fused,
            *rng.uniform(5.0, 35.0, 2) + np.array([fused.area.origin_x, fused.area.origin_y]),
            step,
        )
        before = {
            name: getattr(fused, name).copy() for name in ('labels', 'class_cost', 'uncertainty')
        }
        state = fused._state.copy()
        old = fused.area
        # Small moves, and one beyond the window (every cell leaves).
        x, y = (
            np.array([20.0, 15.0]) + rng.uniform(-12.0, 12.0, 2) if step != 7 else (500.0, -300.0)
        )
        assert fused.recentre(old.origin_x + x, old.origin_y + y)
        new = fused.area
        assert new._replace(origin_x=0.0, origin_y=0.0) == area
        assert new.origin_x <= old.origin_x + x < new.origin_x + new.width  # the UAV inside
        index = {
            (a, b): k
            for k, (a, b) in enumerate(zip(*(g.ravel() for g in ground_of(old)), strict=True))
        }
        source = np.array(
            [
                index.get((a, b), -1)
                for a, b in zip(*(g.ravel() for g in ground_of(new)), strict=True)
            ]
        )
        entered = source < 0
        assert 0 < entered.sum() < entered.size or (step == 7 and entered.all())
        for name, values in before.items():
            expected = values.ravel()[np.maximum(source, 0)]
            expected[entered] = IGNORE_LABEL if name == 'labels' else np.nan
            np.testing.assert_array_equal(getattr(fused, name).ravel(), expected, err_msg=name)
        moved = state.reshape(-1, state.shape[2])[np.maximum(source, 0)]
        moved[entered] = 0.0
        np.testing.assert_array_equal(fused._state.reshape(moved.shape), moved)


def test_the_window_moves_only_beyond_the_slack_and_centres_the_uav() -> None:
    fused = FusedMap(MapGeometry(10, 10, 0.5, 0.0, 0.0), 'latest', COSTS)
    assert not fused.recentre(2.9, 2.6, slack=0.5)  # centre cell: (2.5..3, 2.5..3)
    assert fused.recentre(10.2, -4.1, slack=0.5)
    assert fused.area.origin_x == 7.5 and fused.area.origin_y == -7.0
    assert centred_area(fused.area, 10.2, -4.1) == fused.area
    with pytest.raises(FusionError, match=r'follows a finite position, got \(nan, 0.0\) m'):
        fused.recentre(math.nan, 0.0)


def test_a_long_straight_flight_keeps_what_a_large_fixed_map_holds_in_the_window() -> None:
    big = FusedMap(MapGeometry(80, 400, 1.0, -20.0, -40.0), 'log_probability', COSTS)
    rolling = FusedMap(
        centred_area(MapGeometry(60, 60, 1.0, 0.0, 0.0), 0.0, 0.0), 'log_probability', COSTS
    )
    nbytes, data = rolling.nbytes, rolling.labels.ctypes.data
    tracemalloc.start()
    for step in range(300):
        x, y = 1.1 * step, 3.0 * math.sin(step / 20)
        rolling.recentre(x, y)
        assert views(rolling, x, y, step) == views(big, x, y, step) > 300
        if step == 10:
            gc.collect()
            grown = tracemalloc.get_traced_memory()[0]
    gc.collect()
    held = tracemalloc.get_traced_memory()[0] - grown
    tracemalloc.stop()
    assert rolling.nbytes == nbytes and rolling.labels.ctypes.data == data
    assert held < 100_000  # bytes: the map's memory stays put over the flight
    r0 = round(big.area.origin_y + big.area.height - rolling.area.origin_y - rolling.area.height)
    c0 = round(rolling.area.origin_x - big.area.origin_x)
    window = np.s_[r0 : r0 + 60, c0 : c0 + 60]
    np.testing.assert_array_equal(rolling.labels, big.labels[window])
    np.testing.assert_array_equal(rolling.uncertainty, big.uncertainty[window])
    assert 0.15 < rolling.coverage() < 1.0
