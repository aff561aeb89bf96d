"""The one cell ↔ pixel convention of the project, and OccupancyGrid value ↔ cost rules.

Core arrays are image-shaped (H × W, row 0 = the image's top row) and the planner's (row, col)
are pixel indices. ROS maps (nav_msgs/OccupancyGrid, riskaware_nav/RiskCostMap) store cells
row-major with grid row j = 0 at the image's *bottom*, so the map looks right in RViz with +y up:
pixel (row r, col c) of an H × W image is cell (i = c, j = H - 1 - r), whose centre in the map
frame is ``origin + ((c + 0.5) · res, (H - 1 - r + 0.5) · res)``.

OccupancyGrid values (the segmentation node's output, the planner's input from other stacks):
a finite cost C ≥ 0 is published as ``min(99, round(99 · C / max_cost))``, monotonic in C, with
``max_cost`` a parameter; +inf (not traversable) is 100; NaN (unknown) is -1. Read back, a value
v in 0..99 costs ``1 + v`` (planning needs positive costs), 100 is impassable, and -1 is
impassable unless unknown cells are allowed, then it costs ``unknown_cost``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, overload

import numpy as np
import numpy.typing as npt

LETHAL = 100
UNKNOWN = -1


class MapGeometry(NamedTuple):
    """Where an H × W image-shaped array lies in the map frame."""

    height: int
    width: int
    resolution: float
    origin_x: float
    origin_y: float


class OffMapError(ValueError):
    """A point outside the map."""


class GeometryError(ValueError):
    """A map geometry (size, resolution, origin) that no point can be placed on."""


def check_geometry(geometry: MapGeometry) -> MapGeometry:
    """Return ``geometry`` if it has cells, a finite positive resolution and a finite origin."""
    if not (geometry.height >= 1 and geometry.width >= 1):
        msg = f'map has no cells ({geometry.width} × {geometry.height})'
        raise GeometryError(msg)
    if not (math.isfinite(geometry.resolution) and geometry.resolution > 0):
        msg = f'map resolution must be a finite number > 0 m/cell, got {geometry.resolution}'
        raise GeometryError(msg)
    if not (math.isfinite(geometry.origin_x) and math.isfinite(geometry.origin_y)):
        msg = f'map origin must be finite, got ({geometry.origin_x}, {geometry.origin_y}) m'
        raise GeometryError(msg)
    return geometry


def image_to_grid(array: npt.NDArray[np.generic]) -> npt.NDArray[np.generic]:
    """Flatten an image-shaped H × W array into OccupancyGrid cell order."""
    return np.ascontiguousarray(array[::-1]).reshape(-1)


def grid_to_image(data: npt.ArrayLike, height: int, width: int) -> npt.NDArray[np.generic]:
    """Reshape OccupancyGrid-ordered cells into an image-shaped H × W array."""
    cells = np.asarray(data)
    if cells.size != height * width:
        raise ValueError(f'map has {cells.size} cells, expected {width} × {height}')
    return np.ascontiguousarray(cells.reshape(height, width)[::-1])


@overload
def cell_centre(geometry: MapGeometry, row: int, col: int) -> tuple[float, float]: ...


@overload
def cell_centre(
    geometry: MapGeometry, row: npt.NDArray[np.int64], col: npt.NDArray[np.int64]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]: ...


def cell_centre(geometry: MapGeometry, row: Any, col: Any) -> tuple[Any, Any]:
    """Map-frame (x, y) of the centre of pixel (row, col): floats, or arrays for index arrays."""
    res = geometry.resolution
    return (
        geometry.origin_x + (col + 0.5) * res,
        geometry.origin_y + (geometry.height - 1 - row + 0.5) * res,
    )


def path_poses(geometry: MapGeometry, path: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
    """N×7 poses (x, y, z, qx, qy, qz, qw) through the centres of an N×2 path's pixels.

    Each pose faces the next one; the last keeps the heading of the one before (a single pose
    faces +x).
    """
    xs, ys = cell_centre(geometry, path[:, 0], path[:, 1])
    yaw = np.arctan2(np.diff(ys), np.diff(xs))
    yaw = np.append(yaw, yaw[-1:] if len(yaw) else [0.0])
    poses = np.zeros((len(path), 7))
    poses[:, 0], poses[:, 1] = xs, ys
    poses[:, 5], poses[:, 6] = np.sin(yaw / 2), np.cos(yaw / 2)
    return poses


def point_to_pixel(geometry: MapGeometry, x: float, y: float) -> tuple[int, int]:
    """Pixel (row, col) that contains map-frame point (x, y); OffMapError outside the map.

    A non-finite point is off every map.
    """
    if not (math.isfinite(x) and math.isfinite(y)):
        raise OffMapError(f'point ({x}, {y}) m is not finite')
    col = (x - geometry.origin_x) / geometry.resolution
    j = (y - geometry.origin_y) / geometry.resolution
    if not (0 <= col < geometry.width and 0 <= j < geometry.height):
        raise OffMapError(
            f'point ({x:.3f}, {y:.3f}) m is outside the {geometry.width} × {geometry.height} '
            f'map at origin ({geometry.origin_x:.3f}, {geometry.origin_y:.3f}) m, '
            f'resolution {geometry.resolution:g} m'
        )
    return geometry.height - 1 - math.floor(j), math.floor(col)


def cost_to_occupancy(cost: npt.NDArray[np.floating], max_cost: float) -> npt.NDArray[np.int8]:
    """OccupancyGrid values of an image-shaped cost map, in image shape (see module doc)."""
    if not max_cost > 0:
        raise ValueError(f'max_cost must be positive, got {max_cost}')
    values = np.full(cost.shape, UNKNOWN, dtype=np.int8)
    finite = np.isfinite(cost)
    scaled = np.rint(99.0 * np.clip(cost[finite], 0.0, max_cost) / max_cost)
    values[finite] = scaled.astype(np.int8)
    values[np.isposinf(cost)] = LETHAL
    return values


def occupancy_to_cost(
    values: npt.ArrayLike, *, allow_unknown: bool = False, unknown_cost: float = 50.0
) -> npt.NDArray[np.float64]:
    """Planning costs of OccupancyGrid values (see module doc), in the same shape."""
    v = np.asarray(values).astype(np.int16)
    if np.any((v < UNKNOWN) | (v > LETHAL)):
        raise ValueError('OccupancyGrid values must lie in -1..100')
    cost = 1.0 + v.astype(np.float64)
    cost[v == LETHAL] = math.inf
    cost[v == UNKNOWN] = unknown_cost if allow_unknown else math.inf
    return cost
