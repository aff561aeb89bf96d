"""The canvas that scenes are painted on: drawing primitives and bookkeeping.

``Canvas`` holds a float RGB image, its class label, pending shadows, the footprints taken and
the roads painted so far; a ``Style`` says how a domain looks. The painters
(:mod:`riskaware_nav.synthesis.painters`) draw on it, the recipes
(:mod:`riskaware_nav.synthesis.recipes`) say what a scene of each kind holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES

__all__ = [
    'ANIMAL',
    'BACKGROUND',
    'BIKE',
    'BOAT',
    'CAR',
    'CONSTRUCTION',
    'DRONE',
    'OBSTACLE',
    'PERSON',
    'ROAD',
    'SKY',
    'VEGETATION',
    'WATER',
    'Canvas',
    'Colour',
    'Floats',
    'Style',
    'box',
    'cv_points',
    'noise',
]

Floats = NDArray[np.float32]
Colour = tuple[float, float, float]

WATER = 254  # label of open water while a scene is composed; background in the result

(
    BACKGROUND,
    PERSON,
    BIKE,
    CAR,
    DRONE,
    BOAT,
    ANIMAL,
    OBSTACLE,
    CONSTRUCTION,
    VEGETATION,
    ROAD,
    SKY,
) = range(len(AEROSCAPES_CLASSES))


@dataclass(frozen=True)
class Style:
    """How one domain looks: altitude, palettes, lighting and sensor."""

    altitude: tuple[float, float]  # object scale; larger is lower flight
    oblique: float  # probability of an oblique frame
    sky: float  # probability that an oblique frame shows the horizon
    scenes: tuple[float, float, float, float, float]  # town, suburb, park, farm, waterfront
    ground: tuple[Colour, ...]
    grass: tuple[Colour, ...]
    asphalt: tuple[Colour, ...]
    roofs: tuple[Colour, ...]
    cars: tuple[Colour, ...]
    water: tuple[Colour, ...]
    marked_roads: float  # probability that a road has painted lines
    crop_rows: float  # probability that a field shows crop rows
    metal_roofs: float  # probability that a building has a corrugated roof
    texture: float  # texture feature size factor
    sun: tuple[float, float]  # shadow length per unit height
    shadow: tuple[float, float]  # shadow darkness
    cast: tuple[Colour, Colour]  # range of the per-channel light colour
    gamma: tuple[float, float]
    saturation: tuple[float, float]
    blur: tuple[float, float]  # Gaussian sigma at 360 x 480
    noise: tuple[float, float]  # sensor noise sigma, 0-1 scale
    jpeg: tuple[int, int]
    labelled: tuple[int, ...] | None  # classes kept; the others become IGNORE_LABEL


def noise(
    rng: np.random.Generator, shape: tuple[int, int], cell: float, octaves: int = 3
) -> Floats:
    """Fractal value noise of unit-ish amplitude whose coarsest features span ``cell`` pixels."""
    h, w = shape
    out = np.zeros((h, w), np.float32)
    amplitude, total = 1.0, 0.0
    for _ in range(octaves):
        grid = rng.standard_normal((int(h / cell) + 2, int(w / cell) + 2)).astype(np.float32)
        out += amplitude * cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC)
        total += amplitude
        amplitude *= 0.5
        cell = max(cell / 2.0, 1.0)
    return out / total


def cv_points(points: NDArray[np.float64]) -> NDArray[np.int32]:
    """Points for cv2 drawing with 4 fractional bits."""
    return np.round(points * 16).astype(np.int32).reshape(-1, 1, 2)


def box(
    centre: NDArray[np.float64], length: float, width: float, angle: float
) -> NDArray[np.float64]:
    """Corners of a rectangle whose long axis has direction ``angle`` (radians)."""
    u = np.array([math.cos(angle), math.sin(angle)])
    v = np.array([-u[1], u[0]])
    half_l, half_w = 0.5 * length * u, 0.5 * width * v
    return np.array(
        [
            centre + half_l + half_w,
            centre + half_l - half_w,
            centre - half_l - half_w,
            centre - half_l + half_w,
        ]
    )


class Canvas:
    """A ground plane being painted: RGB image, label, pending shadows, footprints and roads."""

    def __init__(
        self, rng: np.random.Generator, style: Style, shape: tuple[int, int], scale: float
    ):
        self.rng, self.style, self.scale = rng, style, scale
        self.h, self.w = shape
        self.image = np.zeros((self.h, self.w, 3), np.float32)
        self.label = np.full((self.h, self.w), BACKGROUND, np.uint8)
        self.shadow = np.zeros((self.h, self.w), np.float32)
        self.occupied = np.zeros((self.h, self.w), np.uint8)
        angle = rng.uniform(0, 2 * math.pi)
        self.sun = rng.uniform(*style.sun) * np.array([math.cos(angle), math.sin(angle)])
        self.shadow_strength = rng.uniform(*style.shadow)
        self.roads: list[tuple[NDArray[np.float64], float]] = []

    # -- drawing ---------------------------------------------------------------------------
    def pick(self, colours: tuple[Colour, ...], jitter: float = 0.06) -> NDArray[np.float32]:
        """One palette colour, jittered."""
        base = np.array(colours[self.rng.integers(len(colours))], np.float32)
        return np.clip(base * (1 + self.rng.uniform(-jitter, jitter, 3)), 0, 1).astype(np.float32)

    def texture(self, colour: NDArray[np.float32], cell: float, amount: float) -> Floats:
        """A full-canvas texture around ``colour``: coarse and fine luminance, some hue drift."""
        cell *= self.style.texture * self.scale
        lum = amount * noise(self.rng, (self.h, self.w), cell) + 0.8 * amount * noise(
            self.rng, (self.h, self.w), max(cell / 10, 1.5), octaves=2
        )
        hue = 0.02 * noise(self.rng, (self.h, self.w), cell * 2, octaves=1)
        tex: Floats = colour[None, None, :] * (1 + lum[..., None])
        tex[..., 0] += hue
        tex[..., 2] -= hue
        return tex

    def fill(self, mask: NDArray[np.bool_], tex: Floats, cls: int | None) -> None:
        """Paint a region from a full-canvas texture."""
        self.image[mask] = tex[mask]
        if cls is not None:
            self.label[mask] = cls

    def poly(
        self, points: NDArray[np.float64], colour: NDArray[np.float32], cls: int | None
    ) -> None:
        """Paint a filled polygon."""
        cv2.fillPoly(self.image, [cv_points(points)], colour.tolist(), cv2.LINE_8, 4)
        if cls is not None:
            cv2.fillPoly(self.label, [cv_points(points)], cls, cv2.LINE_8, 4)

    def ellipse(
        self,
        centre: NDArray[np.float64],
        axes: tuple[float, float],
        angle: float,
        colour: NDArray[np.float32],
        cls: int | None,
    ) -> None:
        """Paint a filled ellipse; ``angle`` in radians."""
        x, y = (int(v) for v in cv_points(centre).ravel())
        size = (max(16, round(axes[0] * 16)), max(16, round(axes[1] * 16)))
        degrees = math.degrees(angle)
        cv2.ellipse(self.image, (x, y), size, degrees, 0, 360, colour.tolist(), -1, cv2.LINE_8, 4)
        if cls is not None:
            cv2.ellipse(self.label, (x, y), size, degrees, 0, 360, cls, -1, cv2.LINE_8, 4)

    def line(
        self,
        points: NDArray[np.float64],
        width: float,
        colour: NDArray[np.float32],
        cls: int | None,
    ) -> None:
        """Paint a polyline of the given width."""
        thickness = max(1, round(width))
        cv2.polylines(
            self.image, [cv_points(points)], False, colour.tolist(), thickness, cv2.LINE_8, 4
        )
        if cls is not None:
            cv2.polylines(self.label, [cv_points(points)], False, cls, thickness, cv2.LINE_8, 4)

    def cast(self, points: NDArray[np.float64], height: float) -> None:
        """Queue the shadow of a prism with this footprint and height."""
        offset = self.sun * height
        hull = cv2.convexHull(np.vstack([points, points + offset]).astype(np.float32))
        cv2.fillPoly(
            self.shadow, [cv_points(hull.reshape(-1, 2).astype(np.float64))], 1.0, cv2.LINE_8, 4
        )

    def apply_shadows(self) -> None:
        """Darken the queued shadows (objects painted later stay lit)."""
        soft = cv2.GaussianBlur(self.shadow, (0, 0), 0.6 + 0.4 * self.scale)
        self.image *= (1 - self.shadow_strength * soft)[..., None]
        self.shadow[:] = 0

    # -- bookkeeping -----------------------------------------------------------------------
    def free(self, points: NDArray[np.float64], *labels: int) -> bool:
        """Whether the polygon lies inside the canvas on pixels of the given classes only."""
        xy = np.vstack([points, points.mean(axis=0, keepdims=True)])
        x, y = np.round(xy[:, 0]).astype(int), np.round(xy[:, 1]).astype(int)
        if x.min() < 0 or y.min() < 0 or x.max() >= self.w or y.max() >= self.h:
            return False
        return bool(np.isin(self.label[y, x], labels).all() and not self.occupied[y, x].any())

    def claim(self, points: NDArray[np.float64]) -> None:
        """Mark a footprint as taken so that later objects do not overlap it."""
        cv2.fillPoly(self.occupied, [cv_points(points)], 1, cv2.LINE_8, 4)

    def random_point(self, *labels: int, tries: int = 30) -> NDArray[np.float64] | None:
        """A random pixel of one of the given classes, if one is found."""
        for _ in range(tries):
            x, y = self.rng.uniform(0, self.w), self.rng.uniform(0, self.h)
            if self.label[int(y), int(x)] in labels and not self.occupied[int(y), int(x)]:
                return np.array([x, y])
        return None

    def on_road(self) -> tuple[NDArray[np.float64], float, NDArray[np.float64], float]:
        """A random point on a random road: position, heading, unit normal and road width."""
        path, width = self.roads[self.rng.integers(len(self.roads))]
        i = int(self.rng.integers(1, len(path) - 1))
        tangent = path[i + 1] - path[i - 1]
        normal = np.array([-tangent[1], tangent[0]]) / (np.linalg.norm(tangent) + 1e-9)
        return path[i], math.atan2(tangent[1], tangent[0]), normal, width
