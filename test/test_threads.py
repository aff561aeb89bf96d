"""pin_thread_pool: the calling thread on one CPU, its OpenMP pool on the others (subprocesses)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

# On a thread of its own, as the node's inference thread: pin, run torch, report the CPUs.
PIN = """
import json, os, sys, threading
import torch
from riskaware_nav.perception import pin_thread_pool
torch.set_num_threads(int(sys.argv[1]))
result = {}
def run():
    result['pinned'] = pin_thread_pool()
    torch.ones(1 << 20).add_(1)
    result['own'] = sorted(os.sched_getaffinity(0))
    result['masks'] = [sorted(os.sched_getaffinity(int(t))) for t in os.listdir('/proc/self/task')]
thread = threading.Thread(target=run)
thread.start()
thread.join()
result['main'] = sorted(os.sched_getaffinity(0))
print(json.dumps(result))
"""


def _pin(threads: int) -> dict[str, object]:
    run = subprocess.run(
        [sys.executable, '-c', PIN, str(threads)], capture_output=True, text=True, check=True
    )
    result: dict[str, object] = json.loads(run.stdout)
    return result


@pytest.mark.skipif(
    not hasattr(os, 'sched_getaffinity') or len(os.sched_getaffinity(0)) < 2,
    reason='needs sched_setaffinity and two CPUs',
)
def test_the_thread_and_its_pool_get_cpus_of_their_own():
    cpus = sorted(os.sched_getaffinity(0))
    result = _pin(2)
    assert result['pinned'] is True
    assert result['own'] == cpus[:1]
    assert cpus[1:] in result['masks']  # the pool's worker, started on the other CPUs
    assert result['main'] == cpus  # the other threads of the process keep every CPU


@pytest.mark.skipif(not hasattr(os, 'sched_getaffinity'), reason='needs sched_getaffinity')
def test_one_torch_thread_changes_nothing():
    result = _pin(1)
    assert result['pinned'] is False
    assert result['own'] == sorted(os.sched_getaffinity(0))
