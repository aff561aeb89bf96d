"""A publisher's own thread with a depth-1 slot: a slow link delays one topic, never inference."""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Callable


class PublisherThread:
    """Runs the latest publishing job handed to it; a newer job replaces a waiting one.

    A reliable DDS write can block on a slow or lost link (socket buffers full,
    retransmissions); on this thread it blocks only this topic. Jobs that were replaced before
    they ran are counted in :attr:`superseded`; a job returns the bytes it published
    (:attr:`last_bytes`); a job's exception goes to ``on_error``.
    """

    def __init__(self, name: str, on_error: Callable[[str, Exception], None]) -> None:
        self.name = name
        self.superseded = 0
        self.last_bytes = 0
        self._on_error = on_error
        self._job: Callable[[], int] | None = None
        self._wake = threading.Condition()
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name=f'publish {name}', daemon=True)
        self._thread.start()

    def submit(self, job: Callable[[], int]) -> None:
        """Run ``job`` next (replacing a job that has not started yet)."""
        with self._wake:
            if self._job is not None:
                self.superseded += 1
            self._job = job
            self._wake.notify()

    def stop(self, timeout: float) -> None:
        """Stop after the running job (waits ``timeout`` seconds at most)."""
        with self._wake:
            self._stopping = True
            self._wake.notify()
        self._thread.join(timeout)

    def _run(self) -> None:
        while True:
            with self._wake:
                while self._job is None and not self._stopping:
                    self._wake.wait()
                if self._stopping:
                    return
                job, self._job = self._job, None
            try:
                self.last_bytes = job()
            except Exception as exc:  # one failed publication must not end the thread
                self._on_error(self.name, exc)
