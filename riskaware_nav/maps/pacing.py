"""Pacing the maps that cross a radio link: one frame's maps in flight, the newest next.

A reliable, keep-last-1 writer that gets a new map before the link has carried the last one
replaces the map in flight, and the reader gets neither: when frames come faster than the link
carries, a topic starves (issue 24: at 4 Hz and 2 Mbit/s 2 of 160 grids reached the UGV). The
pacer holds the newest frame's link maps (the grid and the compact map, together) and releases
them once every reader has acknowledged the last ones, so each map written arrives whole, at the
rate the link carries (measured by the acknowledgements: nothing to configure); a frame whose
maps are still held when a newer one comes is dropped.
"""

from __future__ import annotations

import threading
from typing import Generic, TypeVar

PATIENCE_S = 5.0
"""After this long without acknowledgement the held maps are released anyway: a matched reader
that stopped answering (until DDS unmatches it) cannot hold the link maps longer."""

Maps = TypeVar('Maps')


class PacingError(ValueError):
    """A patience that is not a positive time."""


class LinkPacer(Generic[Maps]):
    """A depth-1 slot for a frame's link maps, released once the last ones were acknowledged."""

    def __init__(self, patience: float = PATIENCE_S) -> None:
        if not patience > 0:
            raise PacingError(f'patience must be > 0 s, got {patience}')
        self._patience = patience
        self._lock = threading.Lock()
        self._held: Maps | None = None
        self._released: float | None = None
        self.dropped = 0
        """Frames whose link maps a newer frame's replaced before they could go."""

    @property
    def holding(self) -> bool:
        """Whether a frame's maps wait for the last ones to be acknowledged."""
        return self._held is not None

    def offer(self, maps: Maps) -> None:
        """Hold the newest frame's maps; the held maps they replace are dropped (counted)."""
        with self._lock:
            self.dropped += self._held is not None
            self._held = maps

    def release(self, acknowledged: bool, now: float) -> Maps | None:
        """The held maps, to be written now, or None while the last ones are in flight.

        ``acknowledged``: every reader has acknowledged the last maps written; ``now``: s,
        monotonic. Released as well ``patience`` s after the last release.
        """
        with self._lock:
            last = self._released
            due = acknowledged or last is None or now - last >= self._patience
            if self._held is None or not due:
                return None
            maps, self._held = self._held, None
            self._released = now
            return maps
