"""Painters of the ground plane: soil, vegetation, water, roads, buildings and silos.

Each painter is a function of a :class:`~riskaware_nav.synthesis.canvas.Canvas` and draws with
its random generator, in its style, at its scale. The layer painters (``roads``, ``buildings``,
``silos``) draw how many of a thing a scene has; the recipes
(:mod:`riskaware_nav.synthesis.recipes`) give them their counts and sizes.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from riskaware_nav.synthesis.canvas import (
    BACKGROUND,
    CONSTRUCTION,
    ROAD,
    VEGETATION,
    WATER,
    Canvas,
    box,
    cv_points,
    noise,
)
from riskaware_nav.synthesis.objects import boat

__all__ = [
    'building',
    'buildings',
    'crossing_path',
    'ground',
    'road',
    'roads',
    'silo',
    'silos',
    'vegetation',
    'water',
]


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


def ground(canvas: Canvas) -> None:
    """Bare ground: soil, pavement, sand, in blended patches."""
    first = canvas.texture(canvas.pick(canvas.style.ground), 60, 0.12)
    second = canvas.texture(canvas.pick(canvas.style.ground), 40, 0.1)
    blend = np.clip(0.5 + 2 * noise(canvas.rng, (canvas.h, canvas.w), 150 * canvas.scale, 2), 0, 1)
    canvas.image[:] = first * blend[..., None] + second * (1 - blend[..., None])


def vegetation(canvas: Canvas, cover: float) -> None:
    """Grass, fields and meadows covering about ``cover`` (± 0.1) of the canvas."""
    rng = canvas.rng
    cover = float(np.clip(cover + rng.normal(0, 0.1), 0.05, 0.85))
    field = noise(rng, (canvas.h, canvas.w), 130 * canvas.scale, 3)
    field += 0.12 * noise(rng, (canvas.h, canvas.w), 6 * canvas.scale, 2)  # ragged edges
    mask = field > np.quantile(field, 1 - cover)
    tex = canvas.texture(canvas.pick(canvas.style.grass), 30, 0.16)
    clumps = noise(rng, (canvas.h, canvas.w), 7 * canvas.style.texture * canvas.scale, 2)
    tex *= (1 + 0.18 * clumps)[..., None]
    if rng.random() < canvas.style.crop_rows:
        angle = rng.uniform(0, math.pi)
        period = rng.uniform(3, 6) * canvas.scale
        yy, xx = np.mgrid[0 : canvas.h, 0 : canvas.w].astype(np.float32)
        rows = np.sin((xx * math.cos(angle) + yy * math.sin(angle)) * (2 * math.pi / period))
        soil = canvas.pick(canvas.style.ground)
        mix = (0.35 * (rows > 0.3))[..., None]
        tex = tex * (1 - mix) + soil[None, None, :] * mix
    canvas.fill(mask, tex, VEGETATION)


def water(canvas: Canvas) -> None:
    """A river or lake with a sandy shore, and boats on it."""
    rng = canvas.rng
    wet = np.zeros((canvas.h, canvas.w), np.uint8)
    if rng.random() < 0.5:
        path = crossing_path(canvas)
        width = rng.uniform(60, 160) * canvas.scale
        cv2.polylines(wet, [cv_points(path)], False, 1, round(width), cv2.LINE_8, 4)
    else:
        lake = noise(rng, (canvas.h, canvas.w), 200 * canvas.scale, 2)
        wet[lake > np.quantile(lake, rng.uniform(0.55, 0.8))] = 1
    shore = cv2.dilate(wet, np.ones((3, 3), np.uint8), iterations=max(1, round(4 * canvas.scale)))
    canvas.fill(
        shore > 0, canvas.texture(canvas.pick(canvas.style.ground[-1:]), 20, 0.08), BACKGROUND
    )
    tex = canvas.texture(canvas.pick(canvas.style.water), 25, 0.08)
    canvas.fill(wet > 0, tex, BACKGROUND)
    canvas.label[wet > 0] = WATER
    for _ in range(rng.integers(1, 6)):
        boat(canvas)


def crossing_path(canvas: Canvas) -> NDArray[np.float64]:
    """A smooth curve from one side of the canvas to another."""
    rng = canvas.rng
    sides = rng.choice(4, 2, replace=False)

    def on_side(side: int) -> NDArray[np.float64]:
        t = rng.uniform(0.1, 0.9)
        return np.array(
            [
                (t * canvas.w, -20.0),
                (canvas.w + 20.0, t * canvas.h),
                (t * canvas.w, canvas.h + 20.0),
                (-20.0, t * canvas.h),
            ][side]
        )

    a, b = on_side(int(sides[0])), on_side(int(sides[1]))
    bend = rng.uniform(-0.25, 0.25, (2, 2)) * np.array([canvas.w, canvas.h])
    middle = [a + (b - a) * f + bend[i] for i, f in enumerate((0.33, 0.67))]
    return _smooth_path(np.array([a, *middle, b]))


def road(canvas: Canvas, width: float, marked: bool) -> None:
    """A road with sidewalks or verges, and lane markings when ``marked``."""
    rng = canvas.rng
    path = crossing_path(canvas)
    if rng.random() < 0.6:  # sidewalk or gravel verge
        canvas.line(path, width * 1.35, canvas.pick(canvas.style.ground, 0.03) * 1.08, BACKGROUND)
    mask = np.zeros((canvas.h, canvas.w), np.uint8)
    cv2.polylines(mask, [cv_points(path)], False, 1, max(1, round(width)), cv2.LINE_8, 4)
    canvas.fill(mask > 0, canvas.texture(canvas.pick(canvas.style.asphalt, 0.04), 25, 0.07), ROAD)
    canvas.roads.append((path, width))
    if not marked:
        return
    paint = np.array([0.85, 0.85, 0.82] if rng.random() < 0.7 else [0.85, 0.75, 0.3], np.float32)
    line_w = max(1.0, 0.08 * width)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    dash = rng.uniform(6, 12) * canvas.scale
    on = (arc // dash) % 2 == 0
    starts = np.flatnonzero(np.diff(on.astype(int), prepend=0) == 1)
    ends = np.flatnonzero(np.diff(on.astype(int), append=0) == -1)
    for s, e in zip(starts, ends, strict=True):
        if e > s:
            canvas.line(path[s : e + 1], line_w, paint, ROAD)
    normal = np.gradient(path, axis=0)[:, ::-1] * np.array([-1.0, 1.0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True) + 1e-9
    for side in (-1, 1):
        canvas.line(path + side * (0.5 * width - 1.5 * line_w) * normal, line_w, paint, ROAD)
    if rng.random() < 0.5:  # a zebra crossing
        i = int(rng.integers(len(path) // 5, 4 * len(path) // 5))
        tangent = path[min(i + 1, len(path) - 1)] - path[max(i - 1, 0)]
        angle = math.atan2(tangent[1], tangent[0])
        u = np.array([math.cos(angle), math.sin(angle)])
        for k in range(-3, 4):
            stripe = box(path[i] + k * 2.2 * line_w * u, 1.1 * line_w, 0.85 * width, angle)
            canvas.poly(stripe, paint, ROAD)


def roads(
    canvas: Canvas,
    count: tuple[int, int],
    width: tuple[float, float],
    main: tuple[float, float] | None = None,
) -> None:
    """Roads across the canvas, ``count`` = [low, high) of them, ``width`` wide at scale 1.

    The first is a main road ``main`` wide when ``main`` is given; the style says which are marked.
    """
    rng = canvas.rng
    for k in range(rng.integers(*count)):
        span = main if k == 0 and main is not None else width
        road(
            canvas,
            rng.uniform(*span) * canvas.scale,
            bool(rng.random() < canvas.style.marked_roads),
        )


def buildings(canvas: Canvas, count: tuple[int, int], size: tuple[float, float]) -> None:
    """Buildings ``size`` wide at scale 1, ``count`` = [low, high) of them where there is room."""
    for _ in range(canvas.rng.integers(*count)):
        building(canvas, canvas.rng.uniform(*size) * canvas.scale)


def building(canvas: Canvas, size: float) -> None:
    """A building with a gable, hip, flat or corrugated roof, and its shadow."""
    rng = canvas.rng
    centre = canvas.random_point(BACKGROUND, VEGETATION)
    if centre is None:
        return
    length, width = size * rng.uniform(1.0, 1.8), size
    angle = rng.uniform(0, math.pi)
    footprint = box(centre, length, width, angle)
    if not canvas.free(footprint, BACKGROUND, VEGETATION):
        return
    canvas.claim(box(centre, length + 0.2 * width, 1.2 * width, angle))  # with a yard
    canvas.cast(footprint, size * rng.uniform(0.3, 0.9))
    canvas.apply_shadows()
    colour = canvas.pick(canvas.style.roofs)
    u = np.array([math.cos(angle), math.sin(angle)])
    v = np.array([-u[1], u[0]])
    kind = rng.choice(['gable', 'hip', 'flat'], p=[0.45, 0.3, 0.25])
    metal = rng.random() < canvas.style.metal_roofs
    lit = 1.0 + 0.25 * float(np.sign(canvas.sun @ v))
    if kind == 'flat' and not metal:
        canvas.poly(footprint, colour * 0.8, CONSTRUCTION)
        inner = box(centre, length - 0.12 * width, 0.88 * width, angle)
        canvas.poly(inner, colour, CONSTRUCTION)
        for _ in range(rng.integers(0, 4)):
            spot = (
                centre + rng.uniform(-0.3, 0.3) * length * u + rng.uniform(-0.3, 0.3) * width * v
            )
            unit = box(spot, 0.12 * width, 0.1 * width, angle)
            canvas.cast(unit, 0.08 * width)
            canvas.apply_shadows()
            canvas.poly(unit, np.full(3, 0.75, np.float32), CONSTRUCTION)
        return
    half_a = box(centre + 0.25 * width * v, length, 0.5 * width, angle)
    half_b = box(centre - 0.25 * width * v, length, 0.5 * width, angle)
    canvas.poly(half_a, np.clip(colour * lit, 0, 1), CONSTRUCTION)
    canvas.poly(half_b, np.clip(colour * (2 - lit), 0, 1), CONSTRUCTION)
    if kind == 'hip' and not metal:
        for end in (-1, 1):
            tip = centre + end * 0.5 * length * u
            ridge = centre + end * (0.5 * length - 0.5 * width) * u
            face = np.array([tip + 0.5 * width * v, ridge, tip - 0.5 * width * v])
            shade = 1.0 + 0.2 * float(np.sign(canvas.sun @ (end * u)))
            canvas.poly(face, np.clip(colour * shade, 0, 1), CONSTRUCTION)
    ridge_line = np.array([centre - 0.45 * length * u, centre + 0.45 * length * u])
    canvas.line(ridge_line, max(1.0, 0.05 * width), colour * 0.6, CONSTRUCTION)
    if metal:
        for k in np.arange(-0.5 * length, 0.5 * length, max(2.0, 1.6 * canvas.scale)):
            groove = np.array(
                [centre + k * u + 0.48 * width * v, centre + k * u - 0.48 * width * v]
            )
            canvas.line(groove, 1.0, colour * 0.75, CONSTRUCTION)


def silo(canvas: Canvas) -> None:
    """A round grain silo with a conical roof."""
    centre = canvas.random_point(BACKGROUND, VEGETATION)
    if centre is None:
        return
    radius = canvas.rng.uniform(6, 12) * canvas.scale
    ring = centre + radius * np.stack(
        [np.cos(np.linspace(0, 6.28, 24)), np.sin(np.linspace(0, 6.28, 24))], 1
    )
    if not canvas.free(ring, BACKGROUND, VEGETATION):
        return
    canvas.claim(ring)
    canvas.cast(ring, 3 * radius)
    canvas.apply_shadows()
    metal = canvas.pick(((0.75, 0.76, 0.78),), 0.03)
    canvas.ellipse(centre, (radius, radius), 0.0, metal * 0.85, CONSTRUCTION)
    canvas.ellipse(
        centre + 0.25 * radius * canvas.sun / np.linalg.norm(canvas.sun),
        (0.6 * radius, 0.6 * radius),
        0.0,
        metal,
        CONSTRUCTION,
    )


def silos(canvas: Canvas, count: tuple[int, int]) -> None:
    """Grain silos, ``count`` = [low, high) of them where there is room, if roofs can be metal."""
    if canvas.style.metal_roofs <= 0:
        return
    for _ in range(canvas.rng.integers(*count)):
        silo(canvas)
