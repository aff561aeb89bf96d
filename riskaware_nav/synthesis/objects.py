"""Painters of the things on the ground: boats, trees, vehicles, people, animals, obstacles.

Each painter is a function of a :class:`~riskaware_nav.synthesis.canvas.Canvas` and draws with
its random generator, in its style, at its scale, where the canvas has room. The group painters
(``trees``, ``traffic``, ``crowds``, ``bikes``, ``herd``, ``obstacles``) draw how many of a thing
a scene has; the recipes (:mod:`riskaware_nav.synthesis.recipes`) give them their counts.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from riskaware_nav.synthesis.canvas import (
    ANIMAL,
    BACKGROUND,
    BIKE,
    BOAT,
    CAR,
    DRONE,
    OBSTACLE,
    PERSON,
    ROAD,
    VEGETATION,
    WATER,
    Canvas,
    box,
)

__all__ = [
    'animal',
    'bike',
    'bikes',
    'boat',
    'crowds',
    'drone',
    'herd',
    'obstacles',
    'parking',
    'person',
    'traffic',
    'tree',
    'trees',
    'vehicle',
]


def boat(canvas: Canvas) -> None:
    """A hull with deck and cabin, and its wake."""
    centre = canvas.random_point(WATER)
    if centre is None:
        return
    length = canvas.rng.uniform(10, 34) * canvas.scale
    angle = canvas.rng.uniform(0, 2 * math.pi)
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
    if not canvas.free(hull, WATER):
        return
    foam = np.array([0.8, 0.85, 0.85], np.float32)
    for side in (-1, 1):
        wake = np.array(
            [centre - 0.5 * length * u, centre - 1.5 * length * u + side * 0.6 * w * v]
        )
        canvas.line(wake, 0.1 * w, foam, None)
    canvas.cast(hull, 0.12 * length)
    canvas.apply_shadows()
    canvas.poly(
        hull, canvas.pick(((0.92, 0.92, 0.9), (0.7, 0.15, 0.12), (0.15, 0.25, 0.45))), BOAT
    )
    cabin = box(centre - 0.05 * length * u, 0.35 * length, 0.6 * w, angle)
    canvas.poly(cabin, canvas.pick(((0.85, 0.85, 0.85), (0.35, 0.3, 0.25))), BOAT)
    canvas.claim(hull)


def tree(canvas: Canvas, centre: NDArray[np.float64]) -> None:
    """A round canopy lit from the sun's side."""
    rng = canvas.rng
    radius = rng.uniform(4, 12) * canvas.scale
    colour = canvas.pick(canvas.style.grass) * rng.uniform(0.55, 0.8)
    ring = centre + radius * np.stack(
        [np.cos(np.linspace(0, 6.28, 12)), np.sin(np.linspace(0, 6.28, 12))], 1
    )
    canvas.cast(ring, 2.0 * radius)
    canvas.apply_shadows()
    canvas.ellipse(centre, (radius, radius), 0.0, colour, VEGETATION)
    for lump in rng.normal(0, 0.45 * radius, (3, 2)):
        shade = colour * rng.uniform(0.85, 1.15)
        canvas.ellipse(centre + lump, (0.5 * radius, 0.5 * radius), 0.0, shade, VEGETATION)
    toward = -canvas.sun / (np.linalg.norm(canvas.sun) + 1e-9)
    canvas.ellipse(
        centre + 0.3 * radius * toward,
        (0.55 * radius, 0.55 * radius),
        0.0,
        colour * 1.3,
        VEGETATION,
    )


def trees(canvas: Canvas, count: tuple[int, int]) -> None:
    """Trees on vegetation or bare ground: ``count`` = [low, high) tries."""
    for _ in range(canvas.rng.integers(*count)):
        point = canvas.random_point(VEGETATION, BACKGROUND)
        if point is not None:
            tree(canvas, point)


def vehicle(canvas: Canvas, centre: NDArray[np.float64], angle: float, length: float) -> None:
    """A car (or, in the shifted domain sometimes, a pick-up) seen from above."""
    width = 0.46 * length
    body = box(centre, length, width, angle)
    if not canvas.free(body, ROAD, BACKGROUND, VEGETATION):
        return
    canvas.claim(body)
    canvas.cast(body, 0.35 * length)
    canvas.apply_shadows()
    colour = canvas.pick(canvas.style.cars, 0.05)
    u = np.array([math.cos(angle), math.sin(angle)])
    canvas.poly(body, colour, CAR)
    glass = np.array([0.12, 0.14, 0.17], np.float32)
    pickup = canvas.style.metal_roofs > 0 and canvas.rng.random() < 0.4
    canvas.poly(box(centre + 0.2 * length * u, 0.16 * length, 0.85 * width, angle), glass, CAR)
    if pickup:  # open load bed behind the cab
        canvas.poly(
            box(centre - 0.22 * length * u, 0.42 * length, 0.8 * width, angle),
            colour * 0.6,
            CAR,
        )
    else:
        canvas.poly(box(centre - 0.28 * length * u, 0.1 * length, 0.8 * width, angle), glass, CAR)
        canvas.poly(
            box(centre - 0.04 * length * u, 0.3 * length, 0.78 * width, angle),
            np.clip(colour * 1.08, 0, 1),
            CAR,
        )


def traffic(canvas: Canvas, count: tuple[int, int]) -> None:
    """Cars along the roads, in their lanes: ``count`` = [low, high) of them."""
    rng = canvas.rng
    for _ in range(rng.integers(*count)):
        if not canvas.roads:
            return
        point, heading, normal, width = canvas.on_road()
        heading += math.pi if rng.random() < 0.5 else 0.0
        lane = rng.choice([-0.25, 0.25]) * width
        vehicle(canvas, point + lane * normal, heading, rng.uniform(16, 24) * canvas.scale)


def parking(canvas: Canvas) -> None:
    """A row of parked cars next to a building or on a plaza."""
    rng = canvas.rng
    start = canvas.random_point(BACKGROUND)
    if start is None:
        return
    angle = rng.uniform(0, math.pi)
    u = np.array([math.cos(angle), math.sin(angle)])
    v = np.array([-u[1], u[0]])
    length = rng.uniform(16, 22) * canvas.scale
    for k in range(rng.integers(2, 9)):
        if rng.random() < 0.8:
            vehicle(
                canvas,
                start + k * 0.62 * length * u,
                angle + math.pi / 2 + 0.05 * rng.standard_normal(),
                length,
            )
    canvas.line(
        np.array([start - 0.3 * length * u, start + 5 * length * u]) + 0.55 * length * v,
        1.0,
        np.full(3, 0.85, np.float32),
        None,
    )


def person(canvas: Canvas, centre: NDArray[np.float64]) -> None:
    """A pedestrian from above: shoulders, head and a long shadow."""
    rng = canvas.rng
    r = rng.uniform(2.2, 3.4) * canvas.scale
    angle = rng.uniform(0, math.pi)
    shadow_ring = box(centre, 2.0 * r, 1.2 * r, angle)
    if not canvas.free(shadow_ring, ROAD, BACKGROUND, VEGETATION):
        return
    canvas.cast(shadow_ring, 3.5 * r)
    canvas.apply_shadows()
    clothes = np.clip(rng.uniform(0.05, 0.95, 3), 0, 1).astype(np.float32)
    canvas.ellipse(centre, (1.1 * r, 0.7 * r), angle, clothes, PERSON)
    canvas.ellipse(
        centre,
        (0.5 * r, 0.5 * r),
        0.0,
        canvas.pick(((0.1, 0.08, 0.06), (0.55, 0.4, 0.3))),
        PERSON,
    )


def crowds(canvas: Canvas, count: tuple[int, int]) -> None:
    """Groups of one to three people on bare ground or roads: ``count`` = [low, high) tries."""
    rng = canvas.rng
    for _ in range(rng.integers(*count)):
        point = canvas.random_point(BACKGROUND, ROAD)
        if point is not None:
            for _ in range(rng.integers(1, 4)):
                person(canvas, point + rng.normal(0, 4 * canvas.scale, 2))


def bike(canvas: Canvas, centre: NDArray[np.float64], angle: float) -> None:
    """A bicycle or motorbike, often with its rider."""
    length = canvas.rng.uniform(9, 14) * canvas.scale
    u = np.array([math.cos(angle), math.sin(angle)])
    frame = box(centre, length, 0.3 * length, angle)
    if not canvas.free(frame, ROAD, BACKGROUND):
        return
    canvas.claim(frame)
    canvas.cast(frame, 0.3 * length)
    canvas.apply_shadows()
    dark = canvas.pick(((0.08, 0.08, 0.09), (0.5, 0.1, 0.08), (0.2, 0.2, 0.25)))
    for end in (-1, 1):
        canvas.ellipse(
            centre + end * 0.35 * length * u, (0.18 * length, 0.07 * length), angle, dark, BIKE
        )
    canvas.line(
        np.array([centre - 0.35 * length * u, centre + 0.35 * length * u]),
        0.12 * length,
        dark * 1.5,
        BIKE,
    )
    if canvas.rng.random() < 0.7:
        canvas.ellipse(
            centre,
            (0.18 * length, 0.22 * length),
            angle,
            canvas.pick(((0.3, 0.3, 0.6), (0.6, 0.2, 0.2))),
            PERSON,
        )


def bikes(canvas: Canvas, count: tuple[int, int]) -> None:
    """Bikes at the edges of the roads: ``count`` = [low, high) tries."""
    for _ in range(canvas.rng.integers(*count)):
        if canvas.roads:
            point, heading, normal, width = canvas.on_road()
            bike(canvas, point + 0.38 * width * normal, heading)


def animal(canvas: Canvas, centre: NDArray[np.float64], kind: str) -> None:
    """A cow, sheep or dog seen from above."""
    rng = canvas.rng
    size = {'cow': 11.0, 'sheep': 6.0, 'dog': 5.0}[kind] * canvas.scale * rng.uniform(0.85, 1.2)
    angle = rng.uniform(0, 2 * math.pi)
    u = np.array([math.cos(angle), math.sin(angle)])
    body = box(centre, size, 0.5 * size, angle)
    if not canvas.free(body, VEGETATION, BACKGROUND):
        return
    canvas.claim(body)
    canvas.cast(body, 0.4 * size)
    canvas.apply_shadows()
    palettes = {
        'cow': ((0.35, 0.22, 0.12), (0.1, 0.1, 0.1), (0.85, 0.82, 0.78)),
        'sheep': ((0.88, 0.86, 0.8), (0.8, 0.76, 0.68)),
        'dog': ((0.45, 0.3, 0.15), (0.15, 0.12, 0.1), (0.8, 0.7, 0.5)),
    }
    colour = canvas.pick(palettes[kind])
    canvas.ellipse(centre, (0.5 * size, 0.25 * size), angle, colour, ANIMAL)
    canvas.ellipse(
        centre + 0.55 * size * u, (0.15 * size, 0.11 * size), angle, colour * 0.8, ANIMAL
    )
    if kind == 'cow' and rng.random() < 0.5:
        canvas.ellipse(
            centre - 0.1 * size * u,
            (0.15 * size, 0.12 * size),
            angle,
            np.full(3, 0.9, np.float32),
            ANIMAL,
        )


def herd(canvas: Canvas, kinds: tuple[str, ...]) -> None:
    """One to eleven animals of one of ``kinds`` (see :func:`animal`) on vegetation."""
    rng = canvas.rng
    centre = canvas.random_point(VEGETATION)
    kind = kinds[0] if len(kinds) == 1 else str(rng.choice(kinds))
    if centre is not None:
        for _ in range(rng.integers(1, 12)):
            animal(canvas, centre + rng.normal(0, 18 * canvas.scale, 2), kind)


def obstacles(canvas: Canvas, count: tuple[int, int]) -> None:
    """Poles, bollards and barriers, ``count`` = [low, high) of them, and sometimes a fence."""
    rng = canvas.rng
    grey = np.array([0.35, 0.35, 0.36], np.float32)
    for _ in range(rng.integers(*count)):
        if canvas.roads and rng.random() < 0.6:
            point, angle, normal, width = canvas.on_road()
            spot = point + rng.choice([-1, 1]) * (0.5 * width + 2.5 * canvas.scale) * normal
        else:
            free = canvas.random_point(BACKGROUND)
            if free is None:
                continue
            spot, angle = free, rng.uniform(0, math.pi)
        kind = rng.choice(['pole', 'barrier', 'bollards'])
        if kind == 'pole':
            r = rng.uniform(0.9, 1.6) * canvas.scale
            canvas.line(
                np.array([spot, spot + 14 * r * canvas.sun]),
                r,
                np.zeros(3, np.float32) + 0.1,
                None,
            )
            canvas.ellipse(spot, (r, r), 0.0, grey, OBSTACLE)
        elif kind == 'barrier':
            bar = box(spot, rng.uniform(8, 16) * canvas.scale, 1.6 * canvas.scale, angle)
            canvas.cast(bar, 2.0 * canvas.scale)
            canvas.apply_shadows()
            canvas.poly(
                bar,
                canvas.pick(((0.85, 0.2, 0.15), (0.9, 0.9, 0.88), (0.9, 0.6, 0.1))),
                OBSTACLE,
            )
        else:
            u = np.array([math.cos(angle), math.sin(angle)])
            for k in range(4):
                canvas.ellipse(
                    spot + k * 3.5 * canvas.scale * u,
                    (0.9 * canvas.scale, 0.9 * canvas.scale),
                    0.0,
                    grey * 1.4,
                    OBSTACLE,
                )
    if rng.random() < 0.3:  # a fence along part of a field edge
        edges = cv2.Canny((canvas.label == VEGETATION).astype(np.uint8) * 255, 50, 150)
        x0, y0 = rng.uniform(0, 0.7) * canvas.w, rng.uniform(0, 0.7) * canvas.h
        window = np.zeros_like(edges)
        window[int(y0) : int(y0 + 0.3 * canvas.h), int(x0) : int(x0 + 0.3 * canvas.w)] = 1
        fence = cv2.dilate(edges * window, np.ones((2, 2), np.uint8))
        if fence.any():
            canvas.fill(
                fence > 0,
                np.broadcast_to(
                    canvas.pick(((0.4, 0.3, 0.2), (0.5, 0.5, 0.5))), canvas.image.shape
                ),
                OBSTACLE,
            )


def drone(canvas: Canvas) -> None:
    """Another drone flying below the camera."""
    rng = canvas.rng
    centre = np.array([rng.uniform(0.1, 0.9) * canvas.w, rng.uniform(0.1, 0.9) * canvas.h])
    arm = rng.uniform(6, 12) * canvas.scale
    angle = rng.uniform(0, math.pi / 2)
    body = (
        np.array([0.15, 0.15, 0.17], np.float32)
        if rng.random() < 0.5
        else np.full(3, 0.85, np.float32)
    )
    for k in range(4):
        a = angle + k * math.pi / 2
        tip = centre + arm * np.array([math.cos(a), math.sin(a)])
        canvas.line(np.array([centre, tip]), 0.25 * arm, body, DRONE)
        canvas.ellipse(tip, (0.45 * arm, 0.45 * arm), 0.0, np.clip(body + 0.3, 0, 1), DRONE)
    canvas.poly(box(centre, 0.5 * arm, 0.5 * arm, angle), body, DRONE)
