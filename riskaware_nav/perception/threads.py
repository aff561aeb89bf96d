"""Where torch's CPU threads run: the calling thread on one CPU, its OpenMP pool on the others."""

from __future__ import annotations

import os

import torch

__all__ = ['pin_thread_pool']

GRAIN = 32768
"""Elements per thread below which torch runs an elementwise op on one thread."""


def pin_thread_pool() -> bool:
    """Put the calling thread on one CPU and the OpenMP pool torch starts for it on the others.

    libgomp's threads spin-wait for each other between parallel regions (``GOMP_SPINCOUNT``).
    When a thread and its pool worker share a core, every region waits out the whole spin
    before the other one runs; on the shared 2-core machine about half the processes behaved
    so for their whole life (deterministic inference 75–90 ms instead of 20–40 ms,
    BENCHMARKS.md). Pool threads take the CPUs of the thread
    that starts them, so the pool starts while this thread may use only the other CPUs, and
    this thread then moves to the remaining one.

    Call it on the thread that runs torch, before its first parallel op. Returns False, and
    changes nothing, with fewer than two CPUs or torch threads, or without sched_setaffinity.
    """
    if not hasattr(os, 'sched_setaffinity'):
        return False
    cpus = sorted(os.sched_getaffinity(0))
    threads = torch.get_num_threads()
    if len(cpus) < 2 or threads < 2:
        return False
    os.sched_setaffinity(0, cpus[1:])
    try:
        torch.ones(2 * GRAIN * threads).add_(1)  # a parallel region: libgomp starts the pool
    finally:
        os.sched_setaffinity(0, cpus[:1])
    return True
