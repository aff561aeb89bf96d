# mypy: disable-error-code="no-untyped-call"
# (rclpy leaves Node.get_logger, Node.destroy_node, QoSProfile and Timer.reset unannotated.)
"""The ``main()`` shape shared by every node (as in ros2/demos)."""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Callable
from pathlib import Path

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.utilities import ok, try_shutdown

from riskaware_nav.nodes.allocator import keep_freed_memory
from riskaware_nav.nodes.counts import Counts, unexpected
from riskaware_nav.nodes.lifecycle import ManagedNode


def cap_openmp_spinning() -> None:
    """Cap libgomp's idle spinning unless ``GOMP_SPINCOUNT`` is set; call before torch loads.

    OpenMP threads spin-wait after each parallel region: libgomp's default is 300 000 spins,
    milliseconds of a core taken from the planner and DDS after every frame. 10 000 keep the
    back-to-back ops of one inference fast (BENCHMARKS.md).
    """
    os.environ.setdefault('GOMP_SPINCOUNT', '10000')


def set_publication_mode() -> None:
    """Let the Fast DDS profile choose each writer's publication mode; call before rclpy.init.

    Unless ``RMW_FASTRTPS_PUBLICATION_MODE`` is set, rmw_fastrtps makes every writer
    synchronous, and a profile that paces a topic with a flow controller
    (config/fastdds_link.xml) then cannot create its writer. With ``AUTO`` the profile decides;
    a writer it does not name stays synchronous, Fast DDS's default.
    """
    os.environ.setdefault('RMW_FASTRTPS_PUBLICATION_MODE', 'AUTO')


def send_buffer_problem(
    profile: str | None = None, wmem_max: Path = Path('/proc/sys/net/core/wmem_max')
) -> str | None:
    """Why the Fast DDS profile's UDP send buffer will be smaller than it asks, or None.

    Linux caps a socket's send buffer at ``net.core.wmem_max`` (212992 bytes on a stock
    Ubuntu); the large-data profile asks for 1 MiB so that a frame's maps leave in one go
    across hosts (BENCHMARKS.md: 38 % of plans arrived at 10 Mbit/s with the 208 KiB default).
    """
    if profile is None:
        profile = os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', '')
    if not profile:
        return None
    try:
        text = Path(profile).read_text()
        limit = int(wmem_max.read_text())
    except (OSError, ValueError):
        return None
    asked = [int(size) for size in re.findall(r'<sendBufferSize>\s*(\d+)\s*<', text)]
    if not asked or max(asked) <= limit:
        return None
    return (
        f'net.core.wmem_max is {limit} bytes, below the {max(asked)} bytes of send buffer that '
        f'{Path(profile).name} asks for: maps sent to another host lose frames '
        f'(sysctl -w net.core.wmem_max={max(asked)})'
    )


def run_node(
    make_node: Callable[[], Node],
    args: list[str] | None = None,
    executor: Callable[[], Executor] = SingleThreadedExecutor,
) -> int:
    """Init rclpy, spin the node until SIGINT/SIGTERM, then shut down cleanly.

    A ValueError or OSError while the node is made (bad parameters, a missing checkpoint) is
    one line on stderr and exit status 1. A managed node with ``autostart`` true configures
    and activates itself, and a failed transition is that line and status 1 too; with
    ``autostart`` false it waits, unconfigured, for a lifecycle manager. SIGINT or SIGTERM,
    during start-up too, end the node with status 0 (or its ``exit_code``). Once it spins, an
    unexpected exception of a callback is logged with its traceback (ERROR) and the node goes
    on spinning; a node with ``counts`` counts it there (``errors``) and logs each exception
    at a bounded rate. ``executor`` makes the executor (one thread unless the node needs more).
    """
    args = sys.argv if args is None else args
    if '-h' in args or '--help' in args:
        print(make_node.__doc__ or '')
        return 0
    keep_freed_memory()  # steady per-frame latency (riskaware_nav/nodes/allocator.py)
    set_publication_mode()
    if (problem := send_buffer_problem()) is not None:
        print(f'{make_node.__name__}: warning: {problem}', file=sys.stderr)
    rclpy.init(args=args)
    # The executor exists before the node: a signal while rclpy.spin() still built one would
    # leave a half-made executor whose __del__ prints a traceback (rclpy 7.1).
    spinner = executor()
    node: Node | None = None
    try:
        try:
            node = make_node()
        except (ValueError, OSError) as exc:  # bad parameters or checkpoints at start-up
            print(f'{make_node.__name__}: error: {exc}', file=sys.stderr)
            return 1
        except Exception:
            if ok():
                raise
            raise ExternalShutdownException from None  # a signal while rclpy made the node
        if isinstance(node, ManagedNode) and (reason := node.autostart()) is not None:
            print(f'{make_node.__name__}: error: {reason}', file=sys.stderr)
            return 1
        spinner.add_node(node)
        _spin(spinner, node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        try_shutdown()
    return int(getattr(node, 'exit_code', 0))


def _spin(executor: Executor, node: Node) -> None:
    """Spin until shutdown; a callback's unexpected exception is logged, counted, survived."""
    while True:
        try:
            executor.spin()
        except (KeyboardInterrupt, ExternalShutdownException):
            raise
        except Exception as exc:  # a bug in a callback: the other callbacks go on
            counts = getattr(node, 'counts', None)
            if not isinstance(counts, Counts):
                node.get_logger().error(unexpected('a callback failed', exc))
            elif (line := counts.failure('callback', 'a callback failed', exc)) is not None:
                node.get_logger().error(line)
        else:
            return
