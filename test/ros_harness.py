"""Real multi-process ROS 2 tests: start nodes as ``ros2 run`` does, talk to them over DDS."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rclpy
from ament_index_python.packages import get_package_prefix
from rclpy.node import Node
from rclpy.qos import QoSProfile

PACKAGE = 'riskaware_nav'


def resolve_executable(executable: str, package: str = PACKAGE) -> Path:
    """Find an executable exactly as ``ros2 run PACKAGE EXECUTABLE`` does."""
    path = Path(get_package_prefix(package)) / 'lib' / package / executable
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{path} is not an executable')
    return path


PARAMS_FILE = Path(__file__).resolve().parents[1] / 'config' / 'riskaware_nav.yaml'
"""The shipped parameters of every node."""
FAST_DIAGNOSTICS = 0.1
"""``diagnostics_period`` (s) of the nodes whose tests wait on their /diagnostics counts."""
LARGE_DATA_PROFILE = (
    Path(__file__).resolve().parents[1] / 'config' / 'fastdds_large_data_localhost.xml'
)


def ros_env() -> dict[str, str]:
    """The environment for node processes: loopback-only DDS on this test run's domain.

    Unless the caller chose a Fast DDS profile, the loopback large-data one (camera frames of
    over 512 KiB between processes), so the tests need no environment of their own
    (``make test`` and ``colcon test`` alike).
    """
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('ROS_DOMAIN_ID', str(10 + os.getpid() % 90))
    env.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', str(LARGE_DATA_PROFILE))
    env['PYTHONUNBUFFERED'] = '1'
    return env


def rss_mb(pid: int) -> float:
    """Resident set size of a process, MB."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f'no VmRSS for process {pid}')


def diagnostics_of(arrays: list[Any], node: str = 'mapping_node') -> dict[str, str]:
    """The key-values of ``node``'s last status in received /diagnostics arrays ({} before)."""
    for array in reversed(arrays):
        for status in array.status:
            if status.name == f'riskaware_nav: {node}':
                return {kv.key: kv.value for kv in status.values}
    return {}


class NodeProcess:
    """A process of the graph; its stdout and stderr go to a log file."""

    def __init__(self, name: str, command: list[str], env: dict[str, str] | None = None) -> None:
        self.executable = name
        self._log = tempfile.NamedTemporaryFile(  # noqa: SIM115 - closed in stop()
            prefix=f'{name}-', suffix='.log', delete=False
        )
        self.process = subprocess.Popen(
            command,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            env=ros_env() if env is None else env,
            start_new_session=True,
        )

    @classmethod
    def ros2_run(cls, executable: str, *args: str, package: str = PACKAGE) -> NodeProcess:
        """Start ``ros2 run PACKAGE EXECUTABLE ARGS...``."""
        return cls(executable, [str(resolve_executable(executable, package)), *args])

    @classmethod
    def python(cls, script: Path, *args: str) -> NodeProcess:
        """Start a Python script of the test suite."""
        return cls(script.stem, [sys.executable, str(script), *args])

    @property
    def output(self) -> str:
        """Everything the node printed so far."""
        return Path(self._log.name).read_text(errors='replace')

    def alive(self) -> bool:
        """Whether the process is still running."""
        return self.process.poll() is None

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        """Send ``sig``, wait for the exit and return the exit status (killed if it hangs)."""
        if self.alive():
            self.process.send_signal(sig)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait()
        self._log.close()
        return self.process.returncode


class Probe:
    """An rclpy node inside the test process, with helpers that spin until something happens."""

    def __init__(self, name: str = 'test_probe') -> None:
        self.node = Node(name)

    def spin_until(
        self, condition: Callable[[], bool], timeout: float, what: str, *nodes: NodeProcess
    ) -> None:
        """Spin until ``condition()`` holds; on timeout fail with the nodes' output."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                logs = '\n'.join(f'--- {n.executable} ---\n{n.output}' for n in nodes)
                raise AssertionError(f'timed out after {timeout} s waiting for {what}\n{logs}')
            for node in nodes:
                if not node.alive():
                    raise AssertionError(f'{node.executable} exited early:\n{node.output}')
            rclpy.spin_once(self.node, timeout_sec=0.05)

    def wait_for_subscriber(
        self, publisher: Any, *nodes: NodeProcess, timeout: float = 20.0
    ) -> None:
        """Wait until a publisher of the probe is matched by a subscriber."""
        self.spin_until(
            lambda: publisher.get_subscription_count() > 0,
            timeout,
            f'a subscriber of {publisher.topic_name}',
            *nodes,
        )

    def wait_for_node(self, name: str, *nodes: NodeProcess, timeout: float = 20.0) -> None:
        """Wait until a node of that name is discovered."""
        self.spin_until(
            lambda: name in self.node.get_node_names(), timeout, f'node {name}', *nodes
        )

    def collect(self, msg_type: Any, topic: str, qos: QoSProfile | int = 10) -> list[Any]:
        """Subscribe and return the list that received messages are appended to."""
        received: list[Any] = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def wait_for_messages(
        self, received: list[Any], count: int, *nodes: NodeProcess, timeout: float = 20.0
    ) -> list[Any]:
        """Wait until ``received`` holds ``count`` messages."""
        self.spin_until(lambda: len(received) >= count, timeout, f'{count} message(s)', *nodes)
        return received

    def call(
        self,
        client: Any,
        request: Any,
        *nodes: NodeProcess,
        timeout: float = 20.0,
        resend_after: float = 5.0,
    ) -> Any:
        """Call a service and wait for its response, sending the request again if none comes.

        A service that answers before it has matched the client's response reader drops the
        response (Fast DDS: "failed to send response"), which happens right after discovery.
        """
        self.spin_until(
            lambda: client.service_is_ready(), timeout, f'service {client.srv_name}', *nodes
        )
        deadline = time.monotonic() + timeout
        while True:
            future = client.call_async(request)
            resend = min(time.monotonic() + resend_after, deadline)
            self.spin_until(
                lambda: future.done() or time.monotonic() > resend,  # noqa: B023 - this loop's
                timeout,
                f'response of {client.srv_name}',
                *nodes,
            )
            if future.done():
                return future.result()
            client.remove_pending_request(future)
            if time.monotonic() > deadline:
                logs = '\n'.join(f'--- {n.executable} ---\n{n.output}' for n in nodes)
                raise AssertionError(
                    f'timed out after {timeout} s waiting for a response of {client.srv_name}'
                    f'\n{logs}'
                )


class Processes:
    """The processes one test started; all are stopped with SIGINT and must exit cleanly."""

    def __init__(self) -> None:
        self.started: list[NodeProcess] = []

    def ros2_run(self, executable: str, *args: str) -> NodeProcess:
        """Start a node of this package as ``ros2 run`` would."""
        self.started.append(NodeProcess.ros2_run(executable, *args))
        return self.started[-1]

    def python(self, script: Path, *args: str) -> NodeProcess:
        """Start one of the test suite's helper scripts."""
        self.started.append(NodeProcess.python(script, *args))
        return self.started[-1]
