"""Maps handed to their publisher threads only while somebody subscribes to their topic."""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

if TYPE_CHECKING:
    from collections.abc import Callable

    from rclpy.publisher import Publisher

    from riskaware_nav.nodes.latest_slot import LatestSlot


class SubscribedMaps:
    """Puts a map's job (serialize and publish) on its thread while its topic has a subscriber.

    A map nobody subscribes to is kept unserialized instead (the newest one per topic) and
    :meth:`send_kept`, called on a timer, sends it once a subscriber comes: a late subscriber
    of the TRANSIENT_LOCAL maps still gets the last one, and no frame pays for a map nobody
    reads (the compact map's zlib took 3 ms of a core per frame beside the planner's map).
    ``running``: whether ROS still runs (once it shut down, nothing is sent and nothing raised).
    """

    def __init__(
        self,
        threads: dict[str, LatestSlot[Callable[[], None]]],
        publishers: dict[str, Publisher],
        running: Callable[[], bool],
    ) -> None:
        self._threads, self._publishers, self._running = threads, publishers, running
        self._kept: dict[str, Callable[[], None]] = {}
        self._lock = threading.Lock()  # a kept map is never sent after a newer one

    def put(self, name: str, job: Callable[[], None]) -> None:
        """Hand ``job`` to the thread of map ``name``, or keep it while nobody subscribes."""
        with self._lock:
            if self._subscribed(name):
                self._kept.pop(name, None)
                self._threads[name].put(job)
            else:
                self._kept[name] = job

    def send_kept(self) -> None:
        """Hand each kept map whose topic has a subscriber now to its thread."""
        with self._lock:
            for name in list(self._kept):
                if self._subscribed(name):
                    self._threads[name].put(self._kept.pop(name))

    def _subscribed(self, name: str) -> bool:
        try:
            return self._publishers[name].get_subscription_count() > 0
        except _rclpy.RCLError:  # ROS shut down while the frame's maps were handed out
            if self._running():
                raise
            return False
