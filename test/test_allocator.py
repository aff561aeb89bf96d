"""keep_freed_memory: freed buffers are reused, not page-faulted back in (in subprocesses)."""

from __future__ import annotations

import subprocess
import sys

import pytest

# Allocate and free buffers of a node's sizes (1-24 MiB) again and again; print the page faults.
LOOP = """
import resource, sys
import numpy as np
from riskaware_nav.nodes.allocator import keep_freed_memory
if sys.argv[1] == 'pinned':
    assert keep_freed_memory()
sizes = [1 << 20, 3 << 20, 6 << 20, 12 << 20, 24 << 20]
for size in sizes:
    np.ones(size // 4, np.float32)
start = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    for size in sizes:
        np.ones(size // 4, np.float32)
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - start)
"""


def _page_faults(mode: str) -> int:
    run = subprocess.run(
        [sys.executable, '-c', LOOP, mode], capture_output=True, text=True, check=True
    )
    return int(run.stdout)


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='glibc only')
def test_freed_buffers_are_reused_instead_of_faulted_back_in():
    pinned, default = _page_faults('pinned'), _page_faults('default')
    assert pinned < 100  # of the 235 520 pages the loop writes
    assert default > 1000  # the premise: glibc as is faults some of them back in
