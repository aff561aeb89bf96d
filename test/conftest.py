"""Shared fixtures: an rclpy probe in the test process and node processes started like ros2 run."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest

from ros_harness import Probe, Processes, ros_env


@pytest.fixture(scope='session')
def rclpy_session() -> Iterator[None]:
    """Initialise rclpy once for the test process, on the same domain as the node processes."""
    import rclpy

    os.environ.update(ros_env())
    rclpy.init()
    yield
    rclpy.try_shutdown()


@pytest.fixture
def probe(rclpy_session: None) -> Iterator[Probe]:
    """A fresh probe node for one test."""
    p = Probe(f'test_probe_{os.getpid()}')
    yield p
    p.node.destroy_node()


@pytest.fixture
def processes() -> Iterator[Processes]:
    """Start node processes for one test; check afterwards that each exited cleanly."""
    group = Processes()
    yield group
    failures = []
    for node in group.started:
        status = node.stop()
        if status != 0 or 'Traceback' in node.output:
            failures.append(f'{node.executable} exited with {status}:\n{node.output}')
    assert not failures, '\n'.join(failures)


@pytest.fixture
def one_torch_thread() -> Iterator[None]:
    """Run a test with one torch thread (the machine has two, shared with the nodes)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture
def torch_seed() -> None:
    """Seed torch's global generator (for randomly initialised models)."""
    import torch

    torch.manual_seed(0)
