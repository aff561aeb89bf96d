"""Opt-in stage timestamps of a frame on its way through the nodes, for bench/bench_graph.py.

With ``RISKAWARE_NAV_STAGES`` set to a file, :func:`mark` appends a line ``stage sec time`` to it
(the frame's header.stamp.sec, ``time.monotonic()`` in seconds: one clock for every process on
the host); unset, as in every normal run, it returns at once.
"""

from __future__ import annotations

import os
import time

_FILE = os.environ.get('RISKAWARE_NAV_STAGES')
_FD = os.open(_FILE, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644) if _FILE else None


def mark(stage: str, sec: int) -> None:
    """Record that frame ``sec`` reached ``stage`` now (only with RISKAWARE_NAV_STAGES set)."""
    if _FD is not None:  # one write of one line: lines of threads and processes do not mix
        os.write(_FD, f'{stage} {sec} {time.monotonic():.6f}\n'.encode())


def mark_message(stage: str, data: bytes) -> None:
    """:func:`mark` for a serialized message whose first field is its header's stamp."""
    if _FD is not None:
        mark(stage, int.from_bytes(data[4:8], 'little', signed=True))
