# mypy: disable-error-code="no-untyped-call"
# (rclpy leaves Node.create_guard_condition and GuardCondition.trigger unannotated.)
"""Messages between the nodes of one process without DDS: rclcpp's intra-process comms.

rclpy has none: in one process (``riskaware-nav graph``) segmentation_node's 2.2 MB RiskCostMap
was serialized, published, delivered and read by planner_node, about 7 ms a frame. Here a
publisher registers its topic (resolved, remapped) in the process; a subscription made while
one is registered takes each message object itself: the newest replaces one not taken yet
(keep last 1), handed to the subscriber's executor by a guard condition. Subscribers in other
processes are served over DDS as before, and only while there is one.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING, Any, Generic, TypeVar

if TYPE_CHECKING:
    from collections.abc import Callable

    from rclpy.node import Node

T = TypeVar('T')
Key = tuple[int, str]  # (the rclpy context's id, the resolved topic name)

_lock = threading.Lock()
_publishers: dict[Key, int] = {}
_subscriptions: dict[Key, list[IntraProcessSubscription[Any]]] = {}


def _key(node: Node, topic: str) -> Key:
    return id(node.context), node.resolve_topic_name(topic)


def has_publisher(node: Node, topic: str) -> bool:
    """Whether a node of this process publishes ``topic`` (as ``node`` resolves it) here."""
    with _lock:
        return _publishers.get(_key(node, topic), 0) > 0


class IntraProcessPublisher(Generic[T]):
    """Hands ``topic``'s messages to the subscriptions of this process (none: does nothing)."""

    def __init__(self, node: Node, topic: str) -> None:
        self._key: Key | None = _key(node, topic)
        with _lock:
            _publishers[self._key] = _publishers.get(self._key, 0) + 1

    def publish(self, message: T) -> None:
        """Hand ``message`` itself (not a copy: never change it after) to every subscription."""
        with _lock:  # a subscription being destroyed is gone or still valid here
            for subscription in _subscriptions.get(self._key, []) if self._key else []:
                subscription.offer(message)

    def destroy(self) -> None:
        """Unregister (idempotent)."""
        with _lock:
            if self._key is not None and (count := _publishers.pop(self._key) - 1) > 0:
                _publishers[self._key] = count
            self._key = None


class IntraProcessSubscription(Generic[T]):
    """Calls ``callback`` on ``node``'s executor with the newest message of ``topic``."""

    def __init__(self, node: Node, topic: str, callback: Callable[[T], None]) -> None:
        self._node, self._callback = node, callback
        self._message: T | None = None
        self._guard = node.create_guard_condition(self._take)
        self._key: Key | None = _key(node, topic)
        with _lock:
            _subscriptions.setdefault(self._key, []).append(self)

    def offer(self, message: T) -> None:
        """Keep ``message`` (replacing one not taken yet) and wake the executor (under _lock)."""
        self._message = message
        self._guard.trigger()

    def _take(self) -> None:
        with _lock:
            message, self._message = self._message, None
        if message is not None:
            self._callback(message)

    def destroy(self) -> None:
        """Unregister and destroy the guard condition (idempotent)."""
        with _lock:
            if self._key is None:
                return
            subscriptions = _subscriptions[self._key]
            subscriptions.remove(self)
            if not subscriptions:
                del _subscriptions[self._key]
            self._key = None
        self._node.destroy_guard_condition(self._guard)
