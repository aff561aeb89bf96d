"""UAV host to UGV host over a limited radio link: two network namespaces, a veth pair, tbf.

The shipped link configuration (config/fastdds_link.xml + config/link.yaml over
riskaware_nav.yaml, the shipped weights): maps and plans reach host B at 10 and 2 Mbit/s, not
at all while the link is down (so nothing short-cuts it), again after it, and the segmentation
node keeps segmenting through the outage. Latency and the ≥ 95 % targets are measured by
bench/bench_link.py, not here: this machine is shared, and the assertions leave room for that.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from two_hosts import (
    REPO,
    Phase,
    TwoHosts,
    netns_unavailable,
    run_phases,
    start_graph,
    stop_by_pid,
    wait_until_planning,
)

PHASES = [
    Phase('unlimited', None, 5.0),
    Phase('10 Mbit/s', 10.0, 6.0),
    Phase('2 Mbit/s', 2.0, 8.0),
    Phase('link down', 2.0, 17.0, link_up=False),  # 2 s settle + 15 s
    Phase('recovery', 2.0, 8.0),
]


@pytest.fixture
def namespaces_allowed() -> None:
    """Skip unless network namespaces can be made here (probed by the test, not at import)."""
    if (reason := netns_unavailable()) is not None:
        pytest.skip(reason)


@pytest.mark.usefixtures('namespaces_allowed')
def test_maps_and_plans_cross_a_limited_link_and_survive_an_outage(tmp_path: Path) -> None:
    config = REPO / 'config'
    params = [config / 'riskaware_nav.yaml', config / 'link.yaml']
    with TwoHosts() as hosts:
        processes = start_graph(hosts, tmp_path, params, config / 'fastdds_link.xml')
        wait_until_planning(tmp_path, processes)
        results = {r.phase.name: r for r in run_phases(hosts, tmp_path, PHASES)}
        codes = stop_by_pid(processes)
        names = hosts.names
    logs = '\n'.join(f'--- {p.executable} ---\n{p.output[-2000:]}' for p in processes)
    assert codes == [0, 0, 0, 0] and 'Traceback' not in logs, logs
    summary = {
        name: r._replace(grid_latency_ms=[], plan_latency_ms=[]) for name, r in results.items()
    }
    for name in ('unlimited', '10 Mbit/s', '2 Mbit/s', 'recovery'):
        r = results[name]
        assert r.sent >= 4, summary
        # most frames give a grid and a plan on B (the old design: 0 of 80 at 2 Mbit/s)
        assert r.both >= 0.5 * r.sent, summary
    down = results['link down']
    assert down.arrivals == 0, f'maps reached host B with the link down: {summary}'
    # inference went on through the outage (publishing blocks no frame)
    assert down.processed >= 0.5 * down.sent and down.dropped <= 0.2 * down.sent, summary
    listed = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
    assert not any(name in listed for name in names)
