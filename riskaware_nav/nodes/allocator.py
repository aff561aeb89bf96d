"""Keep freed memory mapped in long-running processes (glibc), for steady per-frame latency.

By default glibc serves allocations above a threshold that adapts at run time (128 KiB to
32 MiB) with fresh mmap()s and returns freed heap memory to the kernel. A node handles the same
large buffers every frame — feature maps, softmax outputs, 0.5–2.2 MB messages — so each frame
page-faults them back in: up to about 10 % of the graph's end-to-end latency here
(BENCHMARKS.md).
:func:`keep_freed_memory` pins both thresholds, so freed buffers are reused; the process then
keeps its peak heap instead of shrinking between frames.
"""

from __future__ import annotations

import ctypes
import ctypes.util

__all__ = ['keep_freed_memory']

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 32 << 20
"""Allocations from this size on still get their own mapping (glibc's largest dynamic value)."""
TRIM_THRESHOLD = 1 << 30
"""Free memory at the top of the heap kept before any is returned to the kernel."""


def keep_freed_memory() -> bool:
    """Pin glibc's mmap and trim thresholds; False where mallopt is missing or refuses one."""
    name = ctypes.util.find_library('c')
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):  # not glibc (musl, macOS, Windows)
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    return bool(
        mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD) and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)
    )
