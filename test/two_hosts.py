"""Two hosts on one machine: network namespaces joined by a rate-limited veth pair.

Host A (the UAV) runs the segmentation node and a camera, host B (the UGV) the planner and a
map_server-QoS subscriber (``test/tools/link_uav.py``, ``link_ugv.py``). Each namespace gets
its own /dev/shm (a private tmpfs in a private mount namespace), so Fast DDS's shared memory
cannot short-cut the link: everything between A and B crosses the veth pair, whose rate
``tc qdisc ... tbf`` limits. The only addresses are the pair's own (a private /30); the
namespaces have no route to anything else. Needs root (``ip netns``).

Used by test/nodes/test_link.py (short phases) and bench/bench_link.py (the figures).
"""

from __future__ import annotations

import json
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, NamedTuple

from ros_harness import NodeProcess, resolve_executable

REPO = Path(__file__).resolve().parents[1]
TOOLS = REPO / 'test' / 'tools'
ADDRESSES = ('10.215.0.1', '10.215.0.2')
#: The planner's start and goal (map frame, m): across a 360×480 image at 0.1 m per pixel.
START, GOAL = (1.0, 1.0), (46.0, 34.0)


def netns_unavailable() -> str | None:
    """Why two network namespaces cannot be made here, or None when they can."""
    if os.geteuid() != 0:
        return 'ip netns needs root'
    name = f'rn-probe-{os.getpid()}'
    made = subprocess.run(['ip', 'netns', 'add', name], capture_output=True, text=True)
    if made.returncode != 0:
        return f'ip netns is not permitted here: {made.stderr.strip()}'
    subprocess.run(['ip', 'netns', 'del', name], check=False)
    return None


class Phase(NamedTuple):
    """A stretch of the run with one link setting."""

    name: str
    rate_mbit: float | None  # None: unlimited
    seconds: float
    link_up: bool = True


class PhaseResult(NamedTuple):
    """What reached host B of the frames sent during one phase."""

    phase: Phase
    sent: int
    grid: int  # frames whose OccupancyGrid arrived on B
    plan: int  # frames whose plan arrived on B
    both: int
    grid_latency_ms: list[float]
    plan_latency_ms: list[float]
    processed: int  # the segmentation node's processed and input-dropped frames in the phase
    dropped: int
    arrivals: int  # grids and plans of any frame that reached B during the phase (after settle)
    first_grid_s: float | None  # from the phase's start to the first grid reaching B in it
    sent_mbit: float  # what A's end of the link sent during the phase (after settle), Mbit/s


class TwoHosts:
    """Network namespaces A and B, and the processes started in them (stopped by PID)."""

    def __init__(self) -> None:
        tag = f'{os.getpid() % 100000}'
        self.names = (f'rn15a-{tag}', f'rn15b-{tag}')
        self.links = (f'rva{tag}', f'rvb{tag}')
        self.processes: list[NodeProcess] = []
        self.shm = [Path(tempfile.mkdtemp(prefix=f'{name}-shm-')) for name in self.names]
        self.domain = str(os.environ.get('ROS_DOMAIN_ID', 10 + os.getpid() % 90))

    def __enter__(self) -> TwoHosts:
        a, b = self.names
        for folder in self.shm:  # the hosts' /dev/shm: one tmpfs each, shared by its processes
            subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=1g,mode=1777', 'tmpfs',
                            str(folder)], check=True, capture_output=True)  # fmt: skip
        self._ip('netns', 'add', a)
        self._ip('netns', 'add', b)
        self._ip('link', 'add', self.links[0], 'netns', a, 'type', 'veth', 'peer', 'name',
                 self.links[1], 'netns', b)  # fmt: skip
        for ns, link, address in zip(self.names, self.links, ADDRESSES, strict=True):
            self._in(ns, 'ip', 'link', 'set', 'lo', 'up')
            self._in(ns, 'ip', 'addr', 'add', f'{address}/30', 'dev', link)
            self._in(ns, 'ip', 'link', 'set', link, 'up')
            # Discovery multicast leaves by the pair too: it reaches the other namespace only.
            self._in(ns, 'ip', 'route', 'add', '224.0.0.0/4', 'dev', link)
        return self

    def __exit__(self, *exc: object) -> None:
        for process in reversed(self.processes):
            process.stop()
        for ns in self.names:
            subprocess.run(['ip', 'netns', 'del', ns], check=False, capture_output=True)
        for folder in self.shm:
            subprocess.run(['umount', str(folder)], check=False, capture_output=True)
            folder.rmdir()

    def start(self, host: int, name: str, command: list[str], profile: Path) -> NodeProcess:
        """Start ``command`` on host 0 (A) or 1 (B): the host's /dev/shm, DDS over the link."""
        env = dict(os.environ)
        env.pop('RMW_FASTRTPS_PUBLICATION_MODE', None)  # the nodes set what the profile needs
        env.update(
            ROS_DOMAIN_ID=self.domain,
            ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET',
            ROS_STATIC_PEERS=ADDRESSES[1 - host],
            FASTRTPS_DEFAULT_PROFILES_FILE=str(profile),
            PYTHONUNBUFFERED='1',
        )
        # A private mount and host-name namespace per process: the host's own /dev/shm bound
        # over /dev/shm, and the host's name, as on two robots.
        shm, hostname = self.shm[host], self.names[host]
        as_host = f'hostname {hostname} && mount --bind {shm} /dev/shm && exec "$@"'
        wrapped = ['ip', 'netns', 'exec', self.names[host], 'unshare', '--mount', '--uts',
                   '--propagation', 'private', 'sh', '-c', as_host, name, *command]  # fmt: skip
        process = NodeProcess(name, wrapped, env=env)
        self.processes.append(process)
        return process

    def set_link(self, rate_mbit: float | None, up: bool = True) -> None:
        """Limit both directions to ``rate_mbit`` (None: unlimited); take the link down or up."""
        for ns, link in zip(self.names, self.links, strict=True):
            if rate_mbit is None:
                subprocess.run(['ip', 'netns', 'exec', ns, 'tc', 'qdisc', 'del', 'dev', link,
                                'root'], check=False, capture_output=True)  # fmt: skip
            else:
                self._in(ns, 'tc', 'qdisc', 'replace', 'dev', link, 'root', 'tbf', 'rate',
                         f'{rate_mbit}mbit', 'burst', '16kb', 'latency', '300ms')  # fmt: skip
        self._in(self.names[0], 'ip', 'link', 'set', self.links[0], 'up' if up else 'down')

    def tx_bytes(self, host: int) -> int:
        """Bytes sent so far by the host's end of the veth pair (everything DDS sent to B)."""
        counter = f'/sys/class/net/{self.links[host]}/statistics/tx_bytes'
        done = subprocess.run(['ip', 'netns', 'exec', self.names[host], 'cat', counter],
                              check=True, capture_output=True, text=True)  # fmt: skip
        return int(done.stdout)

    def _ip(self, *args: str) -> None:
        subprocess.run(['ip', *args], check=True, capture_output=True)

    def _in(self, ns: str, *command: str) -> None:
        subprocess.run(['ip', 'netns', 'exec', ns, *command], check=True, capture_output=True)


def start_graph(
    hosts: TwoHosts, out: Path, params: list[Path], profile: Path, camera_hz: float = 2.0
) -> tuple[NodeProcess, ...]:
    """The segmentation node and camera (``camera_hz``) on A, the planner and UGV probe on B."""
    files = [arg for path in params for arg in ('--params-file', str(path))]
    python = sys.executable
    return (
        hosts.start(0, 'segmentation_node',
                    [str(resolve_executable('segmentation_node')), '--ros-args', *files], profile),
        hosts.start(1, 'planner_node',
                    [str(resolve_executable('planner_node')), '--ros-args', *files, '-p',
                     f'start:={list(START)}'], profile),
        hosts.start(1, 'link_ugv', [python, str(TOOLS / 'link_ugv.py'), '--out',
                                    str(out / 'ugv.jsonl'), '--goal', *map(str, GOAL)], profile),
        hosts.start(0, 'link_uav', [python, str(TOOLS / 'link_uav.py'), '--out',
                                    str(out / 'uav.jsonl'), '--rate', str(camera_hz)], profile),
    )  # fmt: skip


def paced_profile(folder: Path, max_bytes_per_period: int, period_ms: int) -> Path:
    """A copy of config/fastdds_link.xml in ``folder`` with another flow-controller rate."""
    text = (REPO / 'config' / 'fastdds_link.xml').read_text()
    text = re.sub(r'(<max_bytes_per_period>)\d+', rf'\g<1>{max_bytes_per_period}', text)
    text = re.sub(r'(<period_ms>)\d+', rf'\g<1>{period_ms}', text)
    path = folder / 'fastdds_link.xml'
    path.write_text(text)
    return path


def read_lines(path: Path) -> list[dict[str, Any]]:
    """The JSON lines a tool wrote so far."""
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.endswith('}')]


def wait_until_planning(
    out: Path, processes: tuple[NodeProcess, ...], timeout: float = 90.0
) -> None:
    """Wait until host B has received a plan (the graph is up across the link)."""
    deadline = time.monotonic() + timeout
    while not any(r.get('topic') == 'plan' for r in read_lines(out / 'ugv.jsonl')):
        for process in processes:
            if not process.alive():
                raise AssertionError(f'{process.executable} exited:\n{process.output}')
        if time.monotonic() > deadline:
            logs = '\n'.join(f'--- {p.executable} ---\n{p.output[-3000:]}' for p in processes)
            raise AssertionError(f'no plan reached host B within {timeout} s\n{logs}')
        time.sleep(0.2)


def run_phases(
    hosts: TwoHosts, out: Path, phases: list[Phase], settle: float = 2.0
) -> list[PhaseResult]:
    """Run the phases one after the other and score the frames each one sent.

    A frame belongs to the phase in which the camera sent it; frames sent in the first
    ``settle`` seconds of a phase are left out (the link's queue still holds the last phase's).
    Everything sent until ``settle`` seconds after the last phase counts as arrived.
    """
    windows = []
    for phase in phases:
        hosts.set_link(phase.rate_mbit, phase.link_up)
        began = time.time_ns()
        time.sleep(min(settle, phase.seconds))
        tx_began, settled = hosts.tx_bytes(0), time.time_ns()
        time.sleep(max(0.0, phase.seconds - settle))
        tx_mbit = (hosts.tx_bytes(0) - tx_began) * 8e3 / max(1, time.time_ns() - settled)
        windows.append((phase, began, time.time_ns(), tx_mbit))
    hosts.set_link(None)
    time.sleep(settle)
    uav, ugv = read_lines(out / 'uav.jsonl'), read_lines(out / 'ugv.jsonl')
    first: dict[str, dict[int, int]] = {'grid': {}, 'plan': {}}
    for record in ugv:
        first[record['topic']].setdefault(record['stamp'], record['arrival'])
    results = []
    for phase, began, ended, tx_mbit in windows:
        start = began + int(settle * 1e9)
        sent = [r['sent'] for r in uav if 'sent' in r and start <= r['sent'] < ended]
        grid = [s for s in sent if s in first['grid']]
        plan = [s for s in sent if s in first['plan']]
        processed, dropped = _counts_between(uav, start, ended)
        grid_arrivals = [
            r['arrival'] for r in ugv if r['topic'] == 'grid' and began <= r['arrival'] < ended
        ]
        results.append(
            PhaseResult(
                phase,
                len(sent),
                len(grid),
                len(plan),
                len(set(grid) & set(plan)),
                [(first['grid'][s] - s) / 1e6 for s in grid],
                [(first['plan'][s] - s) / 1e6 for s in plan],
                processed,
                dropped,
                sum(start <= r['arrival'] < ended for r in ugv),
                (min(grid_arrivals) - began) / 1e9 if grid_arrivals else None,
                tx_mbit,
            )
        )
    return results


def _counts_between(uav: list[dict[str, Any]], start: int, end: int) -> tuple[int, int]:
    """The growth of the node's processed and dropped counts between two camera times."""
    last_sent = 0
    before: dict[str, Any] | None = None
    after: dict[str, Any] | None = None
    for record in uav:
        if 'sent' in record:
            last_sent = record['sent']
        elif 'diagnostics' in record:
            if last_sent < start:
                before = record['diagnostics']
            elif last_sent < end:
                after = record['diagnostics']
    if before is None or after is None:
        return 0, 0
    return (
        int(after['processed']) - int(before['processed']),
        int(after['dropped']) - int(before['dropped']),
    )


def map_bytes(out: Path) -> dict[str, float]:
    """Median bytes per message of each map kind (the segmentation node's diagnostics)."""
    sizes: dict[str, list[int]] = {}
    for record in read_lines(out / 'uav.jsonl'):
        for key, value in record.get('diagnostics', {}).items():
            if key.startswith('bytes_') and int(value) > 0:
                sizes.setdefault(key.removeprefix('bytes_'), []).append(int(value))
    return {kind: statistics.median(values) for kind, values in sizes.items()}


def paced_frames(out: Path) -> int:
    """Frames whose link maps the segmentation node's pacer dropped (its last diagnostics)."""
    paced = 0
    for record in read_lines(out / 'uav.jsonl'):
        paced = int(record.get('diagnostics', {}).get('paced', paced))
    return paced


def stop_by_pid(processes: tuple[NodeProcess, ...]) -> list[int]:
    """Stop the processes (SIGINT to each PID) and return their exit codes."""
    return [p.stop(signal.SIGINT) for p in processes]
