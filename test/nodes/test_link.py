"""UAV host to UGV host over a limited radio link: two network namespaces, a veth pair, tbf.

The shipped link configuration (config/fastdds_link.xml + config/link.yaml over
riskaware_nav.yaml, the shipped weights): maps and plans reach host B at 10 and 2 Mbit/s, not
at all while the link is down (so nothing short-cuts it), again after it, and the segmentation
node keeps segmenting through the outage. The shipped defaults alone (riskaware_nav.yaml and
fastdds_large_data.xml, nothing else set) cross 10 Mbit/s. Frames faster than the link carries
(2 Hz at 0.5 Mbit/s, the profile at 0.4 Mbit/s) still bring both the grid and the plan, at a
lower rate: the pacer drops maps at the source instead of the link starving a topic. Latency
and the ≥ 95 % targets are measured by bench/bench_link.py, not here: this machine is shared,
and the assertions leave room for that.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from ros_harness import resolve_executable
from two_hosts import (
    REPO,
    TOOLS,
    Phase,
    PhaseResult,
    TwoHosts,
    netns_unavailable,
    paced_frames,
    paced_profile,
    read_lines,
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
        # most frames the node processed give a grid and a plan on B (the old design: 0 of 80
        # at 2 Mbit/s); a loaded machine may process fewer frames than the camera sent
        assert r.both >= 0.5 * max(1, min(r.sent, r.processed)), summary
    down = results['link down']
    assert down.arrivals == 0, f'maps reached host B with the link down: {summary}'
    # inference went on through the outage (publishing blocks no frame)
    assert down.processed >= 0.5 * down.sent and down.dropped <= 0.2 * down.sent, summary
    listed = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
    assert not any(name in listed for name in names)


def _run(
    tmp_path: Path, params: list[Path], profile: Path, phase: Phase, hz: float
) -> PhaseResult:
    """Run the graph through one phase; check the clean exit; the phase's result."""
    with TwoHosts() as hosts:
        processes = start_graph(hosts, tmp_path, params, profile, camera_hz=hz)
        wait_until_planning(tmp_path, processes)
        (result,) = run_phases(hosts, tmp_path, [phase])
        codes = stop_by_pid(processes)
    logs = '\n'.join(f'--- {p.executable} ---\n{p.output[-2000:]}' for p in processes)
    assert codes == [0, 0, 0, 0] and 'Traceback' not in logs, logs
    return result


def _delivered(r: PhaseResult) -> tuple[float, float, str]:
    """The shares of the frames processed in the phase whose grid and plan reached B."""
    frames = max(1, min(r.sent, r.processed))  # a loaded machine may process fewer than sent
    summary = repr(r._replace(grid_latency_ms=[], plan_latency_ms=[]))
    return r.grid / frames, r.plan / frames, summary


@pytest.mark.usefixtures('namespaces_allowed')
def test_the_shipped_defaults_alone_cross_a_10_mbit_link(tmp_path: Path) -> None:
    config = REPO / 'config'
    profile = config / 'fastdds_large_data.xml'  # FASTRTPS_DEFAULT_PROFILES_FILE, nothing else
    r = _run(tmp_path, [config / 'riskaware_nav.yaml'], profile, Phase('10 Mbit/s', 10.0, 14.0), 2)
    grid, plan, summary = _delivered(r)
    # issue 24: 8 % of the grids and 25 % of the plans when the planner pulled the full map
    assert r.processed >= 4 and grid >= 0.9 and plan >= 0.9, summary


@pytest.mark.usefixtures('namespaces_allowed')
def test_no_map_starves_when_frames_come_faster_than_the_link_carries(tmp_path: Path) -> None:
    config = REPO / 'config'
    profile = paced_profile(tmp_path, 1400, 28)  # 0.4 Mbit/s, 80 % of the radio's 0.5
    faster = tmp_path / 'faster.yaml'  # T=2: the node keeps up with 2 Hz on a loaded machine
    faster.write_text('segmentation_node:\n  ros__parameters:\n    num_samples: 2\n')
    params = [config / 'riskaware_nav.yaml', config / 'link.yaml', faster]
    r = _run(tmp_path, params, profile, Phase('0.5 Mbit/s', 0.5, 16.0), 2)
    grid, plan, summary = _delivered(r)
    # 0.6 Mbit/s of maps for 0.4: without pacing the grid starved (0 % in bench_link)
    assert r.processed >= 10 and grid >= 0.2 and plan >= 0.2, summary
    assert paced_frames(tmp_path) > 0, f'the pacer dropped no frame: {summary}'


class UgvMappingHosts(TwoHosts):
    """Two hosts whose namespace and veth names are this test's own (rn22a-, r22a...)."""

    def __init__(self) -> None:
        super().__init__()
        tag = f'{os.getpid() % 100000}'
        self.names = (f'rn22a-{tag}', f'rn22b-{tag}')
        self.links = (f'r22a{tag}', f'r22b{tag}')


#: Start and goal of the UGV (map frame, m): both under the first leg of bags/flight_synth
#: (80 m x 80 m world, legs at y = 18, 40, 62 m, a frame covers about 49 m x 37 m).
UGV_START, UGV_GOAL = (25.0, 25.0), (50.0, 30.0)


@pytest.mark.usefixtures('namespaces_allowed')
def test_the_ugv_fuses_the_uavs_compact_maps_and_plans_on_them_over_a_2_mbit_link(
    tmp_path: Path,
) -> None:
    """The UAV: segmentation_node and a replayed flight; the UGV: mapping_node on
    /risk_costmap/compact (+ the pose and CameraInfo from the link), the planner on its map."""
    config = REPO / 'config'
    ugv = tmp_path / 'ugv.yaml'
    ugv.write_text(
        yaml.safe_dump(
            {
                'mapping_node': {
                    'ros__parameters': {
                        'map_source': 'compact',
                        'fusion': 'log_probability',
                        'view_weight': 0.5,
                        'area_size': [80.0, 80.0],
                        'resolution': 0.5,
                        'publish_rate': 2.0,
                    }
                },
                'planner_node': {
                    'ros__parameters': {'map_source': 'full', 'start': list(UGV_START)}
                },
            }
        )
    )
    shipped = [config / 'riskaware_nav.yaml', config / 'link.yaml']
    uav = ['--ros-args', *(arg for path in shipped for arg in ('--params-file', str(path)))]
    ugv_args = [*uav, '--params-file', str(ugv)]
    fused = ['-r', 'risk_costmap/full:=fused/risk_costmap/full']
    profile = config / 'fastdds_link.xml'
    python = sys.executable
    with UgvMappingHosts() as hosts:
        hosts.set_link(2.0)
        processes = (
            hosts.start(0, 'segmentation_node',
                        [str(resolve_executable('segmentation_node')), *uav], profile),
            hosts.start(1, 'mapping_node',
                        [str(resolve_executable('mapping_node')), *ugv_args], profile),
            hosts.start(1, 'planner_node',
                        [str(resolve_executable('planner_node')), *ugv_args, *fused], profile),
            hosts.start(1, 'link_ugv', [python, str(TOOLS / 'link_ugv.py'), '--out',
                                        str(tmp_path / 'ugv.jsonl'), '--goal', *map(str, UGV_GOAL),
                                        '--ros-args', '-r', 'risk_costmap:=fused/risk_costmap'],
                        profile),
            hosts.start(0, 'replay_flight', [python, str(TOOLS / 'replay_flight.py'), '--bag',
                                             str(REPO / 'bags' / 'flight_synth'), '--out',
                                             str(tmp_path / 'uav.jsonl'), '--rate', '1.0'],
                        profile),
        )  # fmt: skip
        wait_until_planning(tmp_path, processes, timeout=120.0)
        codes = stop_by_pid(processes)
    logs = '\n'.join(f'--- {p.executable} ---\n{p.output[-2000:]}' for p in processes)
    assert codes == [0] * len(processes) and 'Traceback' not in logs, logs
    sent = {r['sent'] for r in read_lines(tmp_path / 'uav.jsonl') if 'sent' in r}
    ugv_records = read_lines(tmp_path / 'ugv.jsonl')
    grids = [r for r in ugv_records if r['topic'] == 'grid']
    # the fused grid, made on host B: stamped like a frame of the flight, the area's 160 x 160
    # cells (the per-frame grids are 120 x 160 and are not subscribed to on B); log_probability
    # fuses no frame without the compact map's class probabilities (link.yaml sends them)
    assert grids and all(r['stamp'] in sent and r['bytes'] > 160 * 160 for r in grids), (
        grids,
        sorted(sent),
        logs,
    )
    assert 'from /risk_costmap/compact' in processes[1].output, logs
    plans = [r for r in ugv_records if r['topic'] == 'plan']  # stamped like the map planned on
    assert plans and plans[0]['stamp'] in {r['stamp'] for r in grids}, (plans, logs)
