"""Painting of synthetic aerial ground planes: terrain, roads, buildings and objects.

``Canvas`` holds a float RGB image, its class label and pending shadows; ``compose`` paints a
whole scene of one kind (town, suburb, park, farm, waterfront) in a ``Style``. The synthetic
data set generator (``riskaware_nav.synthesis.synth``) turns a canvas into a nadir or oblique
frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES

__all__ = ['SCENE_KINDS', 'Canvas', 'Colour', 'Floats', 'Style', 'compose', 'noise']

Floats = NDArray[np.float32]
Colour = tuple[float, float, float]

SCENE_KINDS = ('town', 'suburb', 'park', 'farm', 'waterfront')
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


def _smooth_path(points: NDArray[np.float64], step: float = 2.0) -> NDArray[np.float64]:
    """Catmull-Rom curve through ``points`` (N x 2, x/y), sampled about every ``step`` pixels."""
    padded = np.vstack([2 * points[0] - points[1], points, 2 * points[-1] - points[-2]])
    pieces = []
    for i in range(1, len(padded) - 2):
        p0, p1, p2, p3 = padded[i - 1 : i + 3]
        n = max(2, int(np.linalg.norm(p2 - p1) / step))
        t = np.linspace(0.0, 1.0, n, endpoint=False)[:, None]
        pieces.append(
            0.5
            * (
                2 * p1
                + (p2 - p0) * t
                + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t**2
                + (3 * p1 - p0 - 3 * p2 + p3) * t**3
            )
        )
    pieces.append(points[-1:])
    return np.vstack(pieces)


def _pts(points: NDArray[np.float64]) -> NDArray[np.int32]:
    """Points for cv2 drawing with 4 fractional bits."""
    return np.round(points * 16).astype(np.int32).reshape(-1, 1, 2)


def _box(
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
    """A ground plane being painted: image (float RGB), label, and shadows pending."""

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

    # -- primitives ------------------------------------------------------------------------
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
        cv2.fillPoly(self.image, [_pts(points)], colour.tolist(), cv2.LINE_8, 4)
        if cls is not None:
            cv2.fillPoly(self.label, [_pts(points)], cls, cv2.LINE_8, 4)

    def ellipse(
        self,
        centre: NDArray[np.float64],
        axes: tuple[float, float],
        angle: float,
        colour: NDArray[np.float32],
        cls: int | None,
    ) -> None:
        """Paint a filled ellipse; ``angle`` in radians."""
        x, y = (int(v) for v in _pts(centre).ravel())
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
        cv2.polylines(self.image, [_pts(points)], False, colour.tolist(), thickness, cv2.LINE_8, 4)
        if cls is not None:
            cv2.polylines(self.label, [_pts(points)], False, cls, thickness, cv2.LINE_8, 4)

    def cast(self, points: NDArray[np.float64], height: float) -> None:
        """Queue the shadow of a prism with this footprint and height."""
        offset = self.sun * height
        hull = cv2.convexHull(np.vstack([points, points + offset]).astype(np.float32))
        cv2.fillPoly(
            self.shadow, [_pts(hull.reshape(-1, 2).astype(np.float64))], 1.0, cv2.LINE_8, 4
        )

    def apply_shadows(self) -> None:
        """Darken the queued shadows (objects painted later stay lit)."""
        soft = cv2.GaussianBlur(self.shadow, (0, 0), 0.6 + 0.4 * self.scale)
        self.image *= (1 - self.shadow_strength * soft)[..., None]
        self.shadow[:] = 0

    def free(self, points: NDArray[np.float64], *labels: int) -> bool:
        """Whether the polygon lies inside the canvas on pixels of the given classes only."""
        xy = np.vstack([points, points.mean(axis=0, keepdims=True)])
        x, y = np.round(xy[:, 0]).astype(int), np.round(xy[:, 1]).astype(int)
        if x.min() < 0 or y.min() < 0 or x.max() >= self.w or y.max() >= self.h:
            return False
        return bool(np.isin(self.label[y, x], labels).all() and not self.occupied[y, x].any())

    def claim(self, points: NDArray[np.float64]) -> None:
        """Mark a footprint as taken so that later objects do not overlap it."""
        cv2.fillPoly(self.occupied, [_pts(points)], 1, cv2.LINE_8, 4)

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

    # -- layers ----------------------------------------------------------------------------
    def ground(self) -> None:
        """Bare ground: soil, pavement, sand, in blended patches."""
        first = self.texture(self.pick(self.style.ground), 60, 0.12)
        second = self.texture(self.pick(self.style.ground), 40, 0.1)
        blend = np.clip(0.5 + 2 * noise(self.rng, (self.h, self.w), 150 * self.scale, 2), 0, 1)
        self.image[:] = first * blend[..., None] + second * (1 - blend[..., None])

    def vegetation(self, cover: float) -> None:
        """Grass, fields and meadows covering about ``cover`` of the canvas."""
        field = noise(self.rng, (self.h, self.w), 130 * self.scale, 3)
        field += 0.12 * noise(self.rng, (self.h, self.w), 6 * self.scale, 2)  # ragged edges
        mask = field > np.quantile(field, 1 - cover)
        tex = self.texture(self.pick(self.style.grass), 30, 0.16)
        clumps = noise(self.rng, (self.h, self.w), 7 * self.style.texture * self.scale, 2)
        tex *= (1 + 0.18 * clumps)[..., None]
        if self.rng.random() < self.style.crop_rows:
            angle = self.rng.uniform(0, math.pi)
            period = self.rng.uniform(3, 6) * self.scale
            yy, xx = np.mgrid[0 : self.h, 0 : self.w].astype(np.float32)
            rows = np.sin((xx * math.cos(angle) + yy * math.sin(angle)) * (2 * math.pi / period))
            soil = self.pick(self.style.ground)
            mix = (0.35 * (rows > 0.3))[..., None]
            tex = tex * (1 - mix) + soil[None, None, :] * mix
        self.fill(mask, tex, VEGETATION)

    def water(self) -> None:
        """A river or lake with a sandy shore, and boats on it."""
        water = np.zeros((self.h, self.w), np.uint8)
        if self.rng.random() < 0.5:
            path = self.crossing_path()
            width = self.rng.uniform(60, 160) * self.scale
            cv2.polylines(water, [_pts(path)], False, 1, round(width), cv2.LINE_8, 4)
        else:
            lake = noise(self.rng, (self.h, self.w), 200 * self.scale, 2)
            water[lake > np.quantile(lake, self.rng.uniform(0.55, 0.8))] = 1
        shore = cv2.dilate(
            water, np.ones((3, 3), np.uint8), iterations=max(1, round(4 * self.scale))
        )
        self.fill(shore > 0, self.texture(self.pick(self.style.ground[-1:]), 20, 0.08), BACKGROUND)
        tex = self.texture(self.pick(self.style.water), 25, 0.08)
        self.fill(water > 0, tex, BACKGROUND)
        self.label[water > 0] = WATER
        for _ in range(self.rng.integers(1, 6)):
            self.boat()

    def boat(self) -> None:
        """A hull with deck and cabin, and its wake."""
        centre = self.random_point(WATER)
        if centre is None:
            return
        length = self.rng.uniform(10, 34) * self.scale
        angle = self.rng.uniform(0, 2 * math.pi)
        u = np.array([math.cos(angle), math.sin(angle)])
        v = np.array([-u[1], u[0]])
        w = 0.36 * length
        hull = np.array(
            [
                centre + 0.5 * length * u,
                centre + 0.25 * length * u + 0.5 * w * v,
                centre - 0.5 * length * u + 0.45 * w * v,
                centre - 0.5 * length * u - 0.45 * w * v,
                centre + 0.25 * length * u - 0.5 * w * v,
            ]
        )
        if not self.free(hull, WATER):
            return
        foam = np.array([0.8, 0.85, 0.85], np.float32)
        for side in (-1, 1):
            wake = np.array(
                [centre - 0.5 * length * u, centre - 1.5 * length * u + side * 0.6 * w * v]
            )
            self.line(wake, 0.1 * w, foam, None)
        self.cast(hull, 0.12 * length)
        self.apply_shadows()
        self.poly(
            hull, self.pick(((0.92, 0.92, 0.9), (0.7, 0.15, 0.12), (0.15, 0.25, 0.45))), BOAT
        )
        cabin = _box(centre - 0.05 * length * u, 0.35 * length, 0.6 * w, angle)
        self.poly(cabin, self.pick(((0.85, 0.85, 0.85), (0.35, 0.3, 0.25))), BOAT)
        self.claim(hull)

    def crossing_path(self) -> NDArray[np.float64]:
        """A smooth curve from one side of the canvas to another."""
        sides = self.rng.choice(4, 2, replace=False)

        def on_side(side: int) -> NDArray[np.float64]:
            t = self.rng.uniform(0.1, 0.9)
            return np.array(
                [
                    (t * self.w, -20.0),
                    (self.w + 20.0, t * self.h),
                    (t * self.w, self.h + 20.0),
                    (-20.0, t * self.h),
                ][side]
            )

        a, b = on_side(int(sides[0])), on_side(int(sides[1]))
        bend = self.rng.uniform(-0.25, 0.25, (2, 2)) * np.array([self.w, self.h])
        middle = [a + (b - a) * f + bend[i] for i, f in enumerate((0.33, 0.67))]
        return _smooth_path(np.array([a, *middle, b]))

    def road(self, width: float, marked: bool) -> None:
        """A road with sidewalks or verges, and lane markings when ``marked``."""
        path = self.crossing_path()
        if self.rng.random() < 0.6:  # sidewalk or gravel verge
            self.line(path, width * 1.35, self.pick(self.style.ground, 0.03) * 1.08, BACKGROUND)
        mask = np.zeros((self.h, self.w), np.uint8)
        cv2.polylines(mask, [_pts(path)], False, 1, max(1, round(width)), cv2.LINE_8, 4)
        self.fill(mask > 0, self.texture(self.pick(self.style.asphalt, 0.04), 25, 0.07), ROAD)
        self.roads.append((path, width))
        if not marked:
            return
        paint = np.array(
            [0.85, 0.85, 0.82] if self.rng.random() < 0.7 else [0.85, 0.75, 0.3], np.float32
        )
        line_w = max(1.0, 0.08 * width)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        dash = self.rng.uniform(6, 12) * self.scale
        on = (arc // dash) % 2 == 0
        starts = np.flatnonzero(np.diff(on.astype(int), prepend=0) == 1)
        ends = np.flatnonzero(np.diff(on.astype(int), append=0) == -1)
        for s, e in zip(starts, ends, strict=True):
            if e > s:
                self.line(path[s : e + 1], line_w, paint, ROAD)
        normal = np.gradient(path, axis=0)[:, ::-1] * np.array([-1.0, 1.0])
        normal /= np.linalg.norm(normal, axis=1, keepdims=True) + 1e-9
        for side in (-1, 1):
            self.line(path + side * (0.5 * width - 1.5 * line_w) * normal, line_w, paint, ROAD)
        if self.rng.random() < 0.5:  # a zebra crossing
            i = int(self.rng.integers(len(path) // 5, 4 * len(path) // 5))
            tangent = path[min(i + 1, len(path) - 1)] - path[max(i - 1, 0)]
            angle = math.atan2(tangent[1], tangent[0])
            u = np.array([math.cos(angle), math.sin(angle)])
            for k in range(-3, 4):
                stripe = _box(path[i] + k * 2.2 * line_w * u, 1.1 * line_w, 0.85 * width, angle)
                self.poly(stripe, paint, ROAD)

    def building(self, size: float) -> None:
        """A building with a gable, hip, flat or corrugated roof, and its shadow."""
        centre = self.random_point(BACKGROUND, VEGETATION)
        if centre is None:
            return
        length, width = size * self.rng.uniform(1.0, 1.8), size
        angle = self.rng.uniform(0, math.pi)
        footprint = _box(centre, length, width, angle)
        if not self.free(footprint, BACKGROUND, VEGETATION):
            return
        self.claim(_box(centre, length + 0.2 * width, 1.2 * width, angle))  # with a yard
        self.cast(footprint, size * self.rng.uniform(0.3, 0.9))
        self.apply_shadows()
        colour = self.pick(self.style.roofs)
        u = np.array([math.cos(angle), math.sin(angle)])
        v = np.array([-u[1], u[0]])
        kind = self.rng.choice(['gable', 'hip', 'flat'], p=[0.45, 0.3, 0.25])
        metal = self.rng.random() < self.style.metal_roofs
        lit = 1.0 + 0.25 * float(np.sign(self.sun @ v))
        if kind == 'flat' and not metal:
            self.poly(footprint, colour * 0.8, CONSTRUCTION)
            inner = _box(centre, length - 0.12 * width, 0.88 * width, angle)
            self.poly(inner, colour, CONSTRUCTION)
            for _ in range(self.rng.integers(0, 4)):
                spot = (
                    centre
                    + self.rng.uniform(-0.3, 0.3) * length * u
                    + self.rng.uniform(-0.3, 0.3) * width * v
                )
                unit = _box(spot, 0.12 * width, 0.1 * width, angle)
                self.cast(unit, 0.08 * width)
                self.apply_shadows()
                self.poly(unit, np.full(3, 0.75, np.float32), CONSTRUCTION)
            return
        half_a = _box(centre + 0.25 * width * v, length, 0.5 * width, angle)
        half_b = _box(centre - 0.25 * width * v, length, 0.5 * width, angle)
        self.poly(half_a, np.clip(colour * lit, 0, 1), CONSTRUCTION)
        self.poly(half_b, np.clip(colour * (2 - lit), 0, 1), CONSTRUCTION)
        if kind == 'hip' and not metal:
            for end in (-1, 1):
                tip = centre + end * 0.5 * length * u
                ridge = centre + end * (0.5 * length - 0.5 * width) * u
                face = np.array([tip + 0.5 * width * v, ridge, tip - 0.5 * width * v])
                shade = 1.0 + 0.2 * float(np.sign(self.sun @ (end * u)))
                self.poly(face, np.clip(colour * shade, 0, 1), CONSTRUCTION)
        ridge_line = np.array([centre - 0.45 * length * u, centre + 0.45 * length * u])
        self.line(ridge_line, max(1.0, 0.05 * width), colour * 0.6, CONSTRUCTION)
        if metal:
            for k in np.arange(-0.5 * length, 0.5 * length, max(2.0, 1.6 * self.scale)):
                groove = np.array(
                    [centre + k * u + 0.48 * width * v, centre + k * u - 0.48 * width * v]
                )
                self.line(groove, 1.0, colour * 0.75, CONSTRUCTION)

    def silo(self) -> None:
        """A round grain silo with a conical roof."""
        centre = self.random_point(BACKGROUND, VEGETATION)
        if centre is None:
            return
        radius = self.rng.uniform(6, 12) * self.scale
        ring = centre + radius * np.stack(
            [np.cos(np.linspace(0, 6.28, 24)), np.sin(np.linspace(0, 6.28, 24))], 1
        )
        if not self.free(ring, BACKGROUND, VEGETATION):
            return
        self.claim(ring)
        self.cast(ring, 3 * radius)
        self.apply_shadows()
        metal = self.pick(((0.75, 0.76, 0.78),), 0.03)
        self.ellipse(centre, (radius, radius), 0.0, metal * 0.85, CONSTRUCTION)
        self.ellipse(
            centre + 0.25 * radius * self.sun / np.linalg.norm(self.sun),
            (0.6 * radius, 0.6 * radius),
            0.0,
            metal,
            CONSTRUCTION,
        )

    def tree(self, centre: NDArray[np.float64]) -> None:
        """A round canopy lit from the sun's side."""
        radius = self.rng.uniform(4, 12) * self.scale
        colour = self.pick(self.style.grass) * self.rng.uniform(0.55, 0.8)
        ring = centre + radius * np.stack(
            [np.cos(np.linspace(0, 6.28, 12)), np.sin(np.linspace(0, 6.28, 12))], 1
        )
        self.cast(ring, 2.0 * radius)
        self.apply_shadows()
        self.ellipse(centre, (radius, radius), 0.0, colour, VEGETATION)
        for lump in self.rng.normal(0, 0.45 * radius, (3, 2)):
            shade = colour * self.rng.uniform(0.85, 1.15)
            self.ellipse(centre + lump, (0.5 * radius, 0.5 * radius), 0.0, shade, VEGETATION)
        toward = -self.sun / (np.linalg.norm(self.sun) + 1e-9)
        self.ellipse(
            centre + 0.3 * radius * toward,
            (0.55 * radius, 0.55 * radius),
            0.0,
            colour * 1.3,
            VEGETATION,
        )

    def vehicle(self, centre: NDArray[np.float64], angle: float, length: float) -> None:
        """A car (or, in the shifted domain sometimes, a pick-up) seen from above."""
        width = 0.46 * length
        body = _box(centre, length, width, angle)
        if not self.free(body, ROAD, BACKGROUND, VEGETATION):
            return
        self.claim(body)
        self.cast(body, 0.35 * length)
        self.apply_shadows()
        colour = self.pick(self.style.cars, 0.05)
        u = np.array([math.cos(angle), math.sin(angle)])
        self.poly(body, colour, CAR)
        glass = np.array([0.12, 0.14, 0.17], np.float32)
        pickup = self.style.metal_roofs > 0 and self.rng.random() < 0.4
        self.poly(_box(centre + 0.2 * length * u, 0.16 * length, 0.85 * width, angle), glass, CAR)
        if pickup:  # open load bed behind the cab
            self.poly(
                _box(centre - 0.22 * length * u, 0.42 * length, 0.8 * width, angle),
                colour * 0.6,
                CAR,
            )
        else:
            self.poly(
                _box(centre - 0.28 * length * u, 0.1 * length, 0.8 * width, angle), glass, CAR
            )
            self.poly(
                _box(centre - 0.04 * length * u, 0.3 * length, 0.78 * width, angle),
                np.clip(colour * 1.08, 0, 1),
                CAR,
            )

    def traffic(self, count: int) -> None:
        """Cars along the roads, in their lanes."""
        for _ in range(count):
            if not self.roads:
                return
            point, heading, normal, width = self.on_road()
            heading += math.pi if self.rng.random() < 0.5 else 0.0
            lane = self.rng.choice([-0.25, 0.25]) * width
            self.vehicle(point + lane * normal, heading, self.rng.uniform(16, 24) * self.scale)

    def parking(self) -> None:
        """A row of parked cars next to a building or on a plaza."""
        start = self.random_point(BACKGROUND)
        if start is None:
            return
        angle = self.rng.uniform(0, math.pi)
        u = np.array([math.cos(angle), math.sin(angle)])
        v = np.array([-u[1], u[0]])
        length = self.rng.uniform(16, 22) * self.scale
        for k in range(self.rng.integers(2, 9)):
            if self.rng.random() < 0.8:
                self.vehicle(
                    start + k * 0.62 * length * u,
                    angle + math.pi / 2 + 0.05 * self.rng.standard_normal(),
                    length,
                )
        self.line(
            np.array([start - 0.3 * length * u, start + 5 * length * u]) + 0.55 * length * v,
            1.0,
            np.full(3, 0.85, np.float32),
            None,
        )

    def person(self, centre: NDArray[np.float64]) -> None:
        """A pedestrian from above: shoulders, head and a long shadow."""
        r = self.rng.uniform(2.2, 3.4) * self.scale
        angle = self.rng.uniform(0, math.pi)
        shadow_ring = _box(centre, 2.0 * r, 1.2 * r, angle)
        if not self.free(shadow_ring, ROAD, BACKGROUND, VEGETATION):
            return
        self.cast(shadow_ring, 3.5 * r)
        self.apply_shadows()
        clothes = np.clip(self.rng.uniform(0.05, 0.95, 3), 0, 1).astype(np.float32)
        self.ellipse(centre, (1.1 * r, 0.7 * r), angle, clothes, PERSON)
        self.ellipse(
            centre,
            (0.5 * r, 0.5 * r),
            0.0,
            self.pick(((0.1, 0.08, 0.06), (0.55, 0.4, 0.3))),
            PERSON,
        )

    def bike(self, centre: NDArray[np.float64], angle: float) -> None:
        """A bicycle or motorbike, often with its rider."""
        length = self.rng.uniform(9, 14) * self.scale
        u = np.array([math.cos(angle), math.sin(angle)])
        frame = _box(centre, length, 0.3 * length, angle)
        if not self.free(frame, ROAD, BACKGROUND):
            return
        self.claim(frame)
        self.cast(frame, 0.3 * length)
        self.apply_shadows()
        dark = self.pick(((0.08, 0.08, 0.09), (0.5, 0.1, 0.08), (0.2, 0.2, 0.25)))
        for end in (-1, 1):
            self.ellipse(
                centre + end * 0.35 * length * u, (0.18 * length, 0.07 * length), angle, dark, BIKE
            )
        self.line(
            np.array([centre - 0.35 * length * u, centre + 0.35 * length * u]),
            0.12 * length,
            dark * 1.5,
            BIKE,
        )
        if self.rng.random() < 0.7:
            self.ellipse(
                centre,
                (0.18 * length, 0.22 * length),
                angle,
                self.pick(((0.3, 0.3, 0.6), (0.6, 0.2, 0.2))),
                PERSON,
            )

    def animal(self, centre: NDArray[np.float64], kind: str) -> None:
        """A cow, sheep or dog seen from above."""
        size = (
            {'cow': 11.0, 'sheep': 6.0, 'dog': 5.0}[kind]
            * self.scale
            * self.rng.uniform(0.85, 1.2)
        )
        angle = self.rng.uniform(0, 2 * math.pi)
        u = np.array([math.cos(angle), math.sin(angle)])
        body = _box(centre, size, 0.5 * size, angle)
        if not self.free(body, VEGETATION, BACKGROUND):
            return
        self.claim(body)
        self.cast(body, 0.4 * size)
        self.apply_shadows()
        palettes = {
            'cow': ((0.35, 0.22, 0.12), (0.1, 0.1, 0.1), (0.85, 0.82, 0.78)),
            'sheep': ((0.88, 0.86, 0.8), (0.8, 0.76, 0.68)),
            'dog': ((0.45, 0.3, 0.15), (0.15, 0.12, 0.1), (0.8, 0.7, 0.5)),
        }
        colour = self.pick(palettes[kind])
        self.ellipse(centre, (0.5 * size, 0.25 * size), angle, colour, ANIMAL)
        self.ellipse(
            centre + 0.55 * size * u, (0.15 * size, 0.11 * size), angle, colour * 0.8, ANIMAL
        )
        if kind == 'cow' and self.rng.random() < 0.5:
            self.ellipse(
                centre - 0.1 * size * u,
                (0.15 * size, 0.12 * size),
                angle,
                np.full(3, 0.9, np.float32),
                ANIMAL,
            )

    def obstacles(self, count: int) -> None:
        """Poles, bollards, barriers and fences."""
        grey = np.array([0.35, 0.35, 0.36], np.float32)
        for _ in range(count):
            if self.roads and self.rng.random() < 0.6:
                point, angle, normal, width = self.on_road()
                spot = point + self.rng.choice([-1, 1]) * (0.5 * width + 2.5 * self.scale) * normal
            else:
                free = self.random_point(BACKGROUND)
                if free is None:
                    continue
                spot, angle = free, self.rng.uniform(0, math.pi)
            kind = self.rng.choice(['pole', 'barrier', 'bollards'])
            if kind == 'pole':
                r = self.rng.uniform(0.9, 1.6) * self.scale
                self.line(
                    np.array([spot, spot + 14 * r * self.sun]),
                    r,
                    np.zeros(3, np.float32) + 0.1,
                    None,
                )
                self.ellipse(spot, (r, r), 0.0, grey, OBSTACLE)
            elif kind == 'barrier':
                bar = _box(spot, self.rng.uniform(8, 16) * self.scale, 1.6 * self.scale, angle)
                self.cast(bar, 2.0 * self.scale)
                self.apply_shadows()
                self.poly(
                    bar,
                    self.pick(((0.85, 0.2, 0.15), (0.9, 0.9, 0.88), (0.9, 0.6, 0.1))),
                    OBSTACLE,
                )
            else:
                u = np.array([math.cos(angle), math.sin(angle)])
                for k in range(4):
                    self.ellipse(
                        spot + k * 3.5 * self.scale * u,
                        (0.9 * self.scale, 0.9 * self.scale),
                        0.0,
                        grey * 1.4,
                        OBSTACLE,
                    )
        if self.rng.random() < 0.3:  # a fence along part of a field edge
            edges = cv2.Canny((self.label == VEGETATION).astype(np.uint8) * 255, 50, 150)
            x0, y0 = self.rng.uniform(0, 0.7) * self.w, self.rng.uniform(0, 0.7) * self.h
            window = np.zeros_like(edges)
            window[int(y0) : int(y0 + 0.3 * self.h), int(x0) : int(x0 + 0.3 * self.w)] = 1
            fence = cv2.dilate(edges * window, np.ones((2, 2), np.uint8))
            if fence.any():
                self.fill(
                    fence > 0,
                    np.broadcast_to(
                        self.pick(((0.4, 0.3, 0.2), (0.5, 0.5, 0.5))), self.image.shape
                    ),
                    OBSTACLE,
                )

    def drone(self) -> None:
        """Another drone flying below the camera."""
        centre = np.array(
            [self.rng.uniform(0.1, 0.9) * self.w, self.rng.uniform(0.1, 0.9) * self.h]
        )
        arm = self.rng.uniform(6, 12) * self.scale
        angle = self.rng.uniform(0, math.pi / 2)
        body = (
            np.array([0.15, 0.15, 0.17], np.float32)
            if self.rng.random() < 0.5
            else np.full(3, 0.85, np.float32)
        )
        for k in range(4):
            a = angle + k * math.pi / 2
            tip = centre + arm * np.array([math.cos(a), math.sin(a)])
            self.line(np.array([centre, tip]), 0.25 * arm, body, DRONE)
            self.ellipse(tip, (0.45 * arm, 0.45 * arm), 0.0, np.clip(body + 0.3, 0, 1), DRONE)
        self.poly(_box(centre, 0.5 * arm, 0.5 * arm, angle), body, DRONE)


def compose(canvas: Canvas, kind: str) -> None:
    """Paint the layers of a scene of the given kind, ground first."""
    rng, s = canvas.rng, canvas.scale
    canvas.ground()
    cover = {'town': 0.15, 'suburb': 0.4, 'park': 0.6, 'farm': 0.65, 'waterfront': 0.3}[kind]
    canvas.vegetation(float(np.clip(cover + rng.normal(0, 0.1), 0.05, 0.85)))
    if kind == 'waterfront' or (kind in ('park', 'farm') and rng.random() < 0.2):
        canvas.water()
    n_roads = {
        'town': (2, 5),
        'suburb': (1, 4),
        'park': (1, 3),
        'farm': (0, 3),
        'waterfront': (1, 3),
    }[kind]
    for k in range(rng.integers(*n_roads)):
        main = k == 0 and kind in ('town', 'suburb')
        width = rng.uniform(35, 70) * s if main else rng.uniform(16, 30) * s
        canvas.road(width, bool(rng.random() < canvas.style.marked_roads))
    n_buildings = {
        'town': (10, 28),
        'suburb': (5, 14),
        'park': (0, 3),
        'farm': (1, 6),
        'waterfront': (2, 9),
    }[kind]
    for _ in range(rng.integers(*n_buildings)):
        canvas.building(rng.uniform(35, 90) * s if kind == 'town' else rng.uniform(28, 60) * s)
    if canvas.style.metal_roofs > 0 and kind == 'farm':
        for _ in range(rng.integers(0, 4)):
            canvas.silo()
    for _ in range(rng.integers(*{'town': (2, 12), 'park': (15, 40)}.get(kind, (5, 25)))):
        point = canvas.random_point(VEGETATION, BACKGROUND)
        if point is not None:
            canvas.tree(point)
    canvas.traffic(int(rng.integers(*{'town': (6, 22), 'farm': (0, 4)}.get(kind, (2, 10)))))
    if kind in ('town', 'suburb', 'waterfront') and rng.random() < 0.6:
        canvas.parking()
    crowd = {'town': (3, 25), 'park': (2, 15), 'waterfront': (2, 12)}.get(kind, (0, 6))
    for _ in range(rng.integers(*crowd)):
        point = canvas.random_point(BACKGROUND, ROAD)
        if point is not None:
            for _ in range(rng.integers(1, 4)):
                canvas.person(point + rng.normal(0, 4 * s, 2))
    for _ in range(rng.integers(0, 5 if kind in ('town', 'park') else 2)):
        if canvas.roads:
            point, heading, normal, width = canvas.on_road()
            canvas.bike(point + 0.38 * width * normal, heading)
    if kind in ('farm', 'park') and rng.random() < 0.6:
        herd = canvas.random_point(VEGETATION)
        animal = str(rng.choice(['cow', 'sheep'])) if kind == 'farm' else 'dog'
        if herd is not None:
            for _ in range(rng.integers(1, 12)):
                canvas.animal(herd + rng.normal(0, 18 * s, 2), animal)
    canvas.obstacles(int(rng.integers(0, 10 if kind == 'town' else 4)))
    if rng.random() < 0.04:
        canvas.drone()
    canvas.label[canvas.label == WATER] = BACKGROUND
