"""The cell ↔ pixel convention and the OccupancyGrid value rules."""

from __future__ import annotations

import math

import numpy as np
import pytest

from riskaware_nav.maps.grid import (
    GeometryError,
    MapGeometry,
    OffMapError,
    cell_centre,
    check_geometry,
    cost_to_occupancy,
    grid_to_image,
    image_to_grid,
    occupancy_to_cost,
    path_poses,
    point_to_pixel,
)

GEOMETRY = MapGeometry(height=3, width=4, resolution=0.5, origin_x=-1.0, origin_y=2.0)


def test_grid_row_zero_is_the_bottom_image_row() -> None:
    image = np.arange(12).reshape(3, 4)
    cells = image_to_grid(image)
    assert list(cells[:4]) == [8, 9, 10, 11]
    assert list(cells[-4:]) == [0, 1, 2, 3]
    np.testing.assert_array_equal(grid_to_image(cells, 3, 4), image)


def test_pixel_rc_is_cell_i_equals_c_j_equals_h_minus_1_minus_r() -> None:
    image = np.arange(12).reshape(3, 4)
    cells = image_to_grid(image)
    for r in range(3):
        for c in range(4):
            i, j = c, 3 - 1 - r
            assert cells[j * 4 + i] == image[r, c]


def test_cell_centres_and_points_round_trip() -> None:
    assert cell_centre(GEOMETRY, 2, 0) == (-0.75, 2.25)
    assert cell_centre(GEOMETRY, 0, 3) == (0.75, 3.25)
    for r in range(3):
        for c in range(4):
            assert point_to_pixel(GEOMETRY, *cell_centre(GEOMETRY, r, c)) == (r, c)


def test_cell_centres_of_index_arrays_equal_those_of_each_cell() -> None:
    rows, cols = np.array([0, 2, 1, 2]), np.array([3, 0, 1, 2])
    xs, ys = cell_centre(GEOMETRY, rows, cols)
    assert list(zip(xs, ys, strict=True)) == [
        cell_centre(GEOMETRY, int(r), int(c)) for r, c in zip(rows, cols, strict=True)
    ]


@pytest.mark.parametrize('point', [(-1.01, 2.1), (1.0, 2.1), (0.0, 1.99), (0.0, 3.5)])
def test_points_off_the_map_are_named(point: tuple[float, float]) -> None:
    with pytest.raises(OffMapError, match='outside the 4 × 3 map'):
        point_to_pixel(GEOMETRY, *point)


def test_occupancy_values_are_monotonic_with_lethal_and_unknown() -> None:
    cost = np.array([0.0, 1.0, 50.0, 100.0, 200.0, 1e9, math.inf, math.nan])
    values = cost_to_occupancy(cost, max_cost=100.0)
    assert list(values) == [0, 1, 50, 99, 99, 99, 100, -1]
    assert np.all(np.diff(values[:6].astype(int)) >= 0)


def test_occupancy_read_back_as_positive_costs() -> None:
    cost = occupancy_to_cost([0, 42, 99, 100, -1])
    assert list(cost[:3]) == [1.0, 43.0, 100.0]
    assert math.isinf(cost[3]) and math.isinf(cost[4])
    assert occupancy_to_cost([-1], allow_unknown=True, unknown_cost=7.0)[0] == 7.0
    with pytest.raises(ValueError, match=r'-1\.\.100'):
        occupancy_to_cost([101])


def test_path_poses_pass_through_the_cell_centres_facing_the_next_cell() -> None:
    path = np.array([[2, 0], [2, 1], [1, 1], [0, 1]])  # east, then north twice (rows go up)
    poses = path_poses(GEOMETRY, path)
    assert poses.shape == (4, 7)
    assert [tuple(p[:2]) for p in poses] == [
        cell_centre(GEOMETRY, int(r), int(c)) for r, c in path
    ]
    yaws = 2 * np.arctan2(poses[:, 5], poses[:, 6])
    np.testing.assert_allclose(yaws, [0.0, math.pi / 2, math.pi / 2, math.pi / 2])
    assert np.all(poses[:, 2:5] == 0)
    np.testing.assert_array_equal(path_poses(GEOMETRY, path[:1])[0, 3:], [0, 0, 0, 1])
    assert path_poses(GEOMETRY, path[:0]).shape == (0, 7)


@pytest.mark.parametrize(
    ('x', 'y'), [(math.inf, 0.0), (0.0, -math.inf), (math.nan, 0.0), (1e308, 1e308)]
)
def test_a_non_finite_or_far_point_is_off_the_map_not_an_overflow(x: float, y: float) -> None:
    with pytest.raises(OffMapError, match=r'\) m is (not finite|outside)'):
        point_to_pixel(MapGeometry(3, 4, 1e-300, 0.0, 0.0), x, y)


@pytest.mark.parametrize(
    ('geometry', 'reason'),
    [
        (MapGeometry(0, 4, 0.5, 0.0, 0.0), 'no cells'),
        (MapGeometry(3, 4, 0.0, 0.0, 0.0), r'resolution must be a finite number > 0 m/cell'),
        (MapGeometry(3, 4, math.nan, 0.0, 0.0), 'got nan'),
        (MapGeometry(3, 4, 0.5, math.inf, 0.0), r'origin must be finite, got \(inf, 0.0\) m'),
    ],
)
def test_an_unusable_geometry_is_refused(geometry: MapGeometry, reason: str) -> None:
    with pytest.raises(GeometryError, match=reason):
        check_geometry(geometry)
