"""A worker thread fed through a depth-1 slot: a newer item replaces one still waiting."""

from __future__ import annotations

import queue
import threading
import time
from typing import TYPE_CHECKING, Generic, TypeVar

if TYPE_CHECKING:
    from collections.abc import Callable

T = TypeVar('T')


class LatestSlot(Generic[T]):
    """Runs ``handle`` on a thread of its own for the latest item put in the slot.

    The thread takes the item in the slot when it is free; an item replaced before it was taken
    is counted in :attr:`superseded`, one that is never run (waiting at :meth:`stop`, or put
    after the thread ended) in :attr:`dropped`. An exception of ``handle`` goes to ``on_error``
    with its item, and the thread goes on; a BaseException that is no Exception (SystemExit,
    KeyboardInterrupt) goes there too and ends the thread. ``setup`` runs on the thread before
    the first item (for work that must stay on one thread); :meth:`wait_ready` waits for it.
    Items must not be None.
    """

    def __init__(
        self,
        name: str,
        handle: Callable[[T], object],
        on_error: Callable[[T, BaseException], None],
        *,
        setup: Callable[[], None] | None = None,
    ) -> None:
        self.superseded = 0
        self.dropped = 0
        self.busy_since: float | None = None
        """``time.monotonic()`` when ``handle`` began on the item it runs, None when idle."""
        self._handle = handle
        self._on_error = on_error
        self._setup = setup
        self._item: T | None = None
        self._wake = threading.Condition()
        self._stopping = False
        self._ready: queue.SimpleQueue[BaseException | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    @property
    def name(self) -> str:
        """The thread's name."""
        return self._thread.name

    def wait_ready(self, cancelled: Callable[[], bool], poll: float = 0.1) -> bool:
        """Wait until ``setup`` has run (True) or ``cancelled()`` holds (False).

        Raises the exception of ``setup``, which ended the thread. The wait wakes every ``poll``
        seconds, so that the caller's thread sees signals (KeyboardInterrupt) and cancellations
        while ``setup`` runs.
        """
        while True:
            try:
                error = self._ready.get(timeout=poll)
            except queue.Empty:
                if cancelled():
                    return False
                continue
            if error is not None:
                raise error
            return True

    def put(self, item: T) -> None:
        """Hand ``item`` to the thread (replacing an item it has not taken yet)."""
        with self._wake:
            if self._stopping:
                self.dropped += 1
                return
            if self._item is not None:
                self.superseded += 1
            self._item = item
            self._wake.notify()

    def stop(self, timeout: float) -> bool:
        """Stop after the running item; a waiting one is dropped, counted in :attr:`dropped`.

        Waits ``timeout`` s at most for the thread to end; whether it did.
        """
        self._end()
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def _end(self) -> None:
        """Take no more items: drop (and count) a waiting one and any put from now on."""
        with self._wake:
            self._stopping = True
            if self._item is not None:
                self._item = None
                self.dropped += 1
            self._wake.notify()

    def _run(self) -> None:
        if self._setup is not None:
            try:
                self._setup()
            except BaseException as exc:  # raised by wait_ready on the caller's thread
                self._end()
                self._ready.put(exc)
                return
        self._ready.put(None)
        while True:
            with self._wake:
                while self._item is None and not self._stopping:
                    self._wake.wait()
                if self._stopping or self._item is None:
                    return
                item, self._item = self._item, None
            self.busy_since = time.monotonic()
            try:
                self._handle(item)
            except Exception as exc:  # one item's failure must not end the thread
                self._on_error(item, exc)
            except BaseException as exc:  # reported, and it ends the thread as it asks
                self._end()
                self._on_error(item, exc)
                return
            finally:
                self.busy_since = None
            del item  # do not hold an item's memory while waiting for the next
