"""What a scene of each kind holds: its layers, as data, and ``compose`` that paints them.

A recipe is the list of a kind's layers, ground first: a painter of
:mod:`riskaware_nav.synthesis.terrain` or :mod:`riskaware_nav.synthesis.objects` with its
parameters, and the chance that the layer is painted at all. Counts are half-open ranges
``(low, high)`` as ``numpy.random.Generator.integers`` draws them; sizes are pixels at scale 1.
The synthetic data set (:mod:`riskaware_nav.synthesis.synth`) and the flight world
(:mod:`riskaware_nav.synthesis.flight`) compose canvases with them.
"""

from __future__ import annotations

from functools import partial
from typing import TYPE_CHECKING, NamedTuple

from riskaware_nav.synthesis.canvas import BACKGROUND, WATER
from riskaware_nav.synthesis.objects import (
    bikes,
    crowds,
    drone,
    herd,
    obstacles,
    parking,
    traffic,
    trees,
)
from riskaware_nav.synthesis.terrain import buildings, ground, roads, silos, vegetation, water

if TYPE_CHECKING:
    from collections.abc import Callable

    from riskaware_nav.synthesis.canvas import Canvas

__all__ = ['RECIPES', 'SCENE_KINDS', 'Layer', 'compose']


class Layer(NamedTuple):
    """One layer of a scene: a painter with its parameters, and the chance that it is painted."""

    paint: Callable[[Canvas], None]
    chance: float = 1.0  # below 1, a draw of the canvas's generator decides


RECIPES: dict[str, tuple[Layer, ...]] = {
    'town': (
        Layer(ground),
        Layer(partial(vegetation, cover=0.15)),
        Layer(partial(roads, count=(2, 5), width=(16, 30), main=(35, 70))),
        Layer(partial(buildings, count=(10, 28), size=(35, 90))),
        Layer(partial(trees, count=(2, 12))),
        Layer(partial(traffic, count=(6, 22))),
        Layer(parking, chance=0.6),
        Layer(partial(crowds, count=(3, 25))),
        Layer(partial(bikes, count=(0, 5))),
        Layer(partial(obstacles, count=(0, 10))),
        Layer(drone, chance=0.04),
    ),
    'suburb': (
        Layer(ground),
        Layer(partial(vegetation, cover=0.4)),
        Layer(partial(roads, count=(1, 4), width=(16, 30), main=(35, 70))),
        Layer(partial(buildings, count=(5, 14), size=(28, 60))),
        Layer(partial(trees, count=(5, 25))),
        Layer(partial(traffic, count=(2, 10))),
        Layer(parking, chance=0.6),
        Layer(partial(crowds, count=(0, 6))),
        Layer(partial(bikes, count=(0, 2))),
        Layer(partial(obstacles, count=(0, 4))),
        Layer(drone, chance=0.04),
    ),
    'park': (
        Layer(ground),
        Layer(partial(vegetation, cover=0.6)),
        Layer(water, chance=0.2),
        Layer(partial(roads, count=(1, 3), width=(16, 30))),
        Layer(partial(buildings, count=(0, 3), size=(28, 60))),
        Layer(partial(trees, count=(15, 40))),
        Layer(partial(traffic, count=(2, 10))),
        Layer(partial(crowds, count=(2, 15))),
        Layer(partial(bikes, count=(0, 5))),
        Layer(partial(herd, kinds=('dog',)), chance=0.6),
        Layer(partial(obstacles, count=(0, 4))),
        Layer(drone, chance=0.04),
    ),
    'farm': (
        Layer(ground),
        Layer(partial(vegetation, cover=0.65)),
        Layer(water, chance=0.2),
        Layer(partial(roads, count=(0, 3), width=(16, 30))),
        Layer(partial(buildings, count=(1, 6), size=(28, 60))),
        Layer(partial(silos, count=(0, 4))),
        Layer(partial(trees, count=(5, 25))),
        Layer(partial(traffic, count=(0, 4))),
        Layer(partial(crowds, count=(0, 6))),
        Layer(partial(bikes, count=(0, 2))),
        Layer(partial(herd, kinds=('cow', 'sheep')), chance=0.6),
        Layer(partial(obstacles, count=(0, 4))),
        Layer(drone, chance=0.04),
    ),
    'waterfront': (
        Layer(ground),
        Layer(partial(vegetation, cover=0.3)),
        Layer(water),
        Layer(partial(roads, count=(1, 3), width=(16, 30))),
        Layer(partial(buildings, count=(2, 9), size=(28, 60))),
        Layer(partial(trees, count=(5, 25))),
        Layer(partial(traffic, count=(2, 10))),
        Layer(parking, chance=0.6),
        Layer(partial(crowds, count=(2, 12))),
        Layer(partial(bikes, count=(0, 2))),
        Layer(partial(obstacles, count=(0, 4))),
        Layer(drone, chance=0.04),
    ),
}
"""Each scene kind's layers in painting order."""

SCENE_KINDS = tuple(RECIPES)
"""The scene kinds, in the order of :attr:`~riskaware_nav.synthesis.canvas.Style.scenes`."""


def compose(canvas: Canvas, kind: str) -> None:
    """Paint the layers of a scene of the given kind, ground first."""
    for layer in RECIPES[kind]:
        if layer.chance >= 1 or canvas.rng.random() < layer.chance:
            layer.paint(canvas)
    canvas.label[canvas.label == WATER] = BACKGROUND
