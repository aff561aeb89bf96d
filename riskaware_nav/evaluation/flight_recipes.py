"""The flights of the fused-map experiments: how to make each, held-out and scored."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

from riskaware_nav.synthesis.flight import (
    freeform,
    lawnmower,
    make_world,
    pinhole,
    write_flight_bag,
)

__all__ = ['HELD_OUT', 'SCORED', 'FlightRecipe']


class FlightRecipe(NamedTuple):
    """A small synthetic flight: a ``world`` m square world (0.2 m cells).

    At the default 80 m the bundled flight's geometry: 35 m altitude, 70° field of view,
    lawnmower legs 22 m apart with a frame every 14 m at 10° pitch, or 12 free-form frames, 18 m
    in from the edge; all scaled with ``world``. ``bag``: an existing flight bag instead.
    """

    name: str
    seed: int
    trajectory: str
    bag: str = ''
    world: float = 80.0
    size: tuple[int, int] = (180, 240)

    def make(self, folder: Path) -> Path:
        """The flight's bag in ``folder`` (made unless it exists), or :attr:`bag`."""
        if self.bag:
            return Path(self.bag)
        path = folder / self.name
        if (path / 'metadata.yaml').exists():
            return path
        world = make_world(self.seed, (self.world, self.world), 0.2)
        k = self.world / 80.0
        if self.trajectory == 'lawnmower':
            waypoints = lawnmower(
                world, altitude=35 * k, spacing=22 * k, step=14 * k, margin=18 * k, pitch=10
            )
        else:
            waypoints = freeform(world, altitude=35 * k, count=12, margin=18 * k, seed=self.seed)
        write_flight_bag(path, world, pinhole(*self.size, 70.0), waypoints, seed=self.seed)
        return path


HELD_OUT = (
    FlightRecipe('lawnmower_11', 11, 'lawnmower'),
    FlightRecipe('freeform_12', 12, 'freeform'),
    FlightRecipe('lawnmower_13', 13, 'lawnmower'),
    FlightRecipe('freeform_19', 19, 'freeform'),
)
"""The flights τ and λ are chosen on; never scored. Free-form 14–18 are not among them: their
covered ground has fewer than 20 pairs a footprint apart (14 none)."""
SCORED = (
    FlightRecipe('bundled_2026', 2026, 'lawnmower', 'bags/flight_synth'),
    FlightRecipe('lawnmower_4242', 4242, 'lawnmower'),
    FlightRecipe('freeform_9001', 9001, 'freeform'),
    FlightRecipe('lawnmower_31', 31, 'lawnmower'),
    FlightRecipe('freeform_32', 32, 'freeform'),
    FlightRecipe('freeform_33', 33, 'freeform'),
)
"""The scored flights: the bundled one and five made by :meth:`FlightRecipe.make`."""
