"""A node's counters, shared by its threads, and its problems logged at a bounded rate."""

from __future__ import annotations

import math
import threading
import time
import traceback
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable


def unexpected(what: str, exc: BaseException) -> str:
    """The log line of an unexpected exception (a bug): what failed, the exception, its trace."""
    trace = ''.join(traceback.format_exception(exc)).rstrip()
    return f'{what}: unexpected {type(exc).__name__}: {exc}\n{trace}'


class Counts:
    """Counters that any thread may add to, and the problems of a node, counted by kind.

    :meth:`problem` counts a problem and says whether to log it: the first of a reason, then
    at most one of that reason every ``log_every`` seconds, saying how many were not logged.
    :meth:`failure` does so for an unexpected exception (a bug), with its traceback.
    """

    def __init__(
        self,
        names: Iterable[str],
        *,
        log_every: float = 2.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._lock = threading.Lock()
        self._clock = clock
        self._values = dict.fromkeys(names, 0)
        self._log_every = log_every
        self._logged: dict[tuple[str, str, str], tuple[float, int]] = {}
        self.last_problem = ''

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
