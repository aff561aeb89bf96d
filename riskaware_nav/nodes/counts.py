"""A node's counters, its problems logged at a bounded rate, and those of a recent window."""

from __future__ import annotations

import math
import threading
import time
import traceback
from collections import deque
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable


def unexpected(what: str, exc: BaseException) -> str:
    """The log line of an unexpected exception (a bug): what failed, the exception, its trace."""
    trace = ''.join(traceback.format_exception(exc)).rstrip()
    return f'{what}: unexpected {type(exc).__name__}: {exc}\n{trace}'


class RecentWindow:
    """The events of the last ``window`` seconds, for a /diagnostics level that recovers.

    A level from cumulative counts stays WARN forever after one bad input; one from
    :meth:`count` is back to OK ``window`` seconds after the last event. Any thread may
    :meth:`add`; ``window`` may change at any time (events already forgotten stay forgotten).
    """

    def __init__(self, window: float, *, clock: Callable[[], float] = time.monotonic) -> None:
        self.window = window
        self._clock = clock
        self._lock = threading.Lock()
        self._times: deque[float] = deque()

    def add(self) -> None:
        """Note an event now."""
        now = self._clock()
        with self._lock:
            self._times.append(now)
            self._forget(now)

    def count(self) -> int:
        """The events of the last ``window`` seconds (their age at most ``window``)."""
        now = self._clock()
        with self._lock:
            self._forget(now)
            return len(self._times)

    def _forget(self, now: float) -> None:
        while self._times and now - self._times[0] > self.window:
            self._times.popleft()


class Counts:
    """Counters that any thread may add to, and the problems of a node, counted by kind.

    :meth:`problem` counts a problem and says whether to log it: the first of a reason, then
    at most one of that reason every ``log_every`` seconds, saying how many were not logged.
    :meth:`failure` does so for an unexpected exception (a bug), with its traceback. Both note
    the problem in :attr:`recent`, the problems of the last ``window`` seconds.
    """

    def __init__(
        self,
        names: Iterable[str],
        *,
        log_every: float = 2.0,
        window: float = 10.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._lock = threading.Lock()
        self._clock = clock
        self._values = dict.fromkeys(names, 0)
        self._log_every = log_every
        self._logged: dict[tuple[str, str, str], tuple[float, int]] = {}
        self.last_problem = ''
        self.recent = RecentWindow(window, clock=clock)

    def add(self, name: str, amount: int = 1) -> None:
        """Add ``amount`` to a counter."""
        with self._lock:
            self._values[name] = self._values.get(name, 0) + amount

    def snapshot(self) -> dict[str, int]:
        """Every counter's value now."""
        with self._lock:
            return dict(self._values)

    def problem(self, kind: str, reason: str, text: str, counter: str = 'bad_input') -> str | None:
        """Count a problem of ``kind``; the line to log for it, or None while rate-limited.

        ``reason`` is what problems are rate-limited by, ``text`` the line (which may name the
        one frame, say); the problem counts in ``counter`` and in ``<counter>_<kind>``.
        """
        self.recent.add()
        now = self._clock()
        with self._lock:
            for name in (counter, f'{counter}_{kind}'):
                self._values[name] = self._values.get(name, 0) + 1
            self.last_problem = text
            key = (counter, kind, reason)
            last, unlogged = self._logged.get(key, (-math.inf, 0))
            if now - last < self._log_every:
                self._logged[key] = (last, unlogged + 1)
                return None
            if len(self._logged) >= 256:  # forget the reasons not seen within log_every
                self._logged = {
                    k: v for k, v in self._logged.items() if now - v[0] < self._log_every
                }
            self._logged[key] = (now, 0)
        return text + (f' ({unlogged} more like it not logged)' if unlogged else '')

    def failure(self, kind: str, what: str, exc: BaseException) -> str | None:
        """Count an unexpected exception in ``errors``; its line with the traceback, or None."""
        line = self.problem(kind, f'{type(exc).__name__}: {exc}', what, counter='errors')
        return None if line is None else unexpected(line, exc)
