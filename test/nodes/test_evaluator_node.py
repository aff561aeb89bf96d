"""evaluator_node replaying a bag through segmentation_node and planner_node over DDS."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from rcl_interfaces.srv import DescribeParameters
from riskaware_nav.msg import EvaluationSummary, MethodResult, RiskCostMap, SkippedFrame
from test_hardening import refusal_at_start_up, set_parameters

from riskaware_nav.io.bags import LabelledImage, write_bag
from riskaware_nav.nodes.messages import MAP_QOS
from riskaware_nav.nodes.parameter_spec import check
from riskaware_nav.nodes.tables import EVALUATOR_PARAMETERS
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES
from riskaware_nav.synthesis.synth import render_scene
from ros_harness import NodeProcess, Probe, Processes, resolve_executable, ros_env

TOOLS = Path(__file__).resolve().parents[1] / 'tools'

METHODS = ['ground_truth', 'deterministic', 'max_prob', 'dropout', 'bootstrap']
CONTROLS = ['placebo', 'constant', 'oracle', 'kappa0']
TIMING = ('machine', 'models', 'inference_ms')
"""What may differ between two runs of one evaluation: the machine's load, the time taken and
the model description that only the in-process run knows."""


@pytest.fixture
def small_bag(tmp_path: Path) -> Path:
    """Three synthetic frames at 48×64."""
    bag = tmp_path / 'bag'
    scenes = [render_scene(7, k, size=(48, 64)) for k in range(3)]
    write_bag(bag, [LabelledImage(s.image, s.label) for s in scenes])
    return bag


def _without_timing(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _without_timing(v) for k, v in value.items() if k not in TIMING}
    if isinstance(value, list):
        return [_without_timing(v) for v in value]
    return value


def test_the_node_and_the_command_write_the_same_report_for_the_same_bag_and_seed(
    probe: Probe,
    processes: Processes,
    small_bag: Path,
    segmentation_params: Path,
    tiny_weights: dict[str, Any],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # One torch thread in the node and in the command: on some CPUs the kernels' results
    # depend on the thread count (softmax values 1e-10 apart, so ECE and AUROC too).
    monkeypatch.setenv('OMP_NUM_THREADS', '1')
    # The whole graph in a namespace: the evaluator's set_parameters client is relative.
    namespace = ['-r', '__ns:=/robot1']
    summaries = probe.collect(EvaluationSummary, '/robot1/evaluation/summary', MAP_QOS)
    ground_truth = probe.collect(RiskCostMap, '/robot1/evaluation/ground_truth_map', MAP_QOS)
    live = probe.collect(RiskCostMap, '/robot1/risk_costmap/full', MAP_QOS)
    params = yaml.safe_load(segmentation_params.read_text())  # keyed by the namespaced name
    namespaced = tmp_path / 'namespaced.yaml'
    namespaced.write_text(yaml.safe_dump({'/robot1/segmentation_node': params.popitem()[1]}))
    seg = processes.ros2_run(
        'segmentation_node', '--ros-args', *namespace, '--params-file', str(namespaced)
    )
    planner = processes.ros2_run(
        'planner_node', '--ros-args', *namespace, '-p', 'map_source:=full'
    )
    out = tmp_path / 'graph'
    common = {'pairs': '3', 'samples': '[2]', 'bootstraps': '[2]', 'seed': '4'}
    parameters = {
        **common,
        'bag': str(small_bag),
        'output_dir': str(out),
        'methods': json.dumps(METHODS),
        'controls': json.dumps(CONTROLS),
        'non_traversable': '[Car]',
        'result_timeout': '20.0',
    }
    evaluator = processes.ros2_run(
        'evaluator_node',
        '--ros-args',
        *namespace,
        *(arg for k, v in parameters.items() for arg in ('-p', f'{k}:={v}')),
    )
    probe.wait_for_messages(summaries, 1, seg, planner, evaluator, timeout=240)
    evaluator.process.wait(timeout=30)
    assert evaluator.process.returncode == 0, evaluator.output
    assert 'refusing' not in evaluator.output
    graph = json.loads((out / 'report.json').read_text())
    assert graph['frames']['total'] == 3 and graph['frames']['evaluated'] == 3
    probe.spin_until(lambda: bool(ground_truth), 10.0, 'a ground-truth map')
    assert {(m.method, m.uncertainty_measure) for m in ground_truth} == {
        (RiskCostMap.METHOD_GROUND_TRUTH, RiskCostMap.MEASURE_NONE)
    }
    assert all(
        m.method != RiskCostMap.METHOD_GROUND_TRUTH for m in live
    )  # never on the live topic
    assert all(math.isinf(m.class_costs[AEROSCAPES_CLASSES.index('Car')]) for m in live)

    offline = tmp_path / 'offline'
    command = [
        *('evaluate', str(small_bag), '--out', str(offline), '--device', 'cpu'),
        *('--pairs', common['pairs'], '--samples', '2', '--bootstraps', '2', '--seed', '4'),
        *('--methods', *METHODS, '--controls', *CONTROLS, '--non-traversable', 'Car'),
        '--checkpoints',
        tiny_weights['dropout_checkpoint'],
        *tiny_weights['bootstrap_checkpoints'],
    ]
    code = 'import sys; from riskaware_nav.cli import main; sys.exit(main())'
    result = subprocess.run(
        [sys.executable, '-c', code, *command],
        capture_output=True,
        text=True,
        timeout=300,
        env=dict(os.environ),
    )
    assert result.returncode == 0, result.stderr
    cli = json.loads((offline / 'report.json').read_text())
    assert _without_timing(graph) == _without_timing(cli)
    # Path by path too; a failed pair's message names the planner that failed.
    graph_paths, cli_paths = (
        [[*row[:-1], bool(row[-1])] for row in csv.reader((folder / 'paths.csv').open())]
        for folder in (out, offline)
    )
    assert graph_paths == cli_paths
    methods = {r['method'] for r in graph['results']}
    assert set(METHODS) | {'placebo', 'constant', 'oracle'} <= methods
    assert {p['segmentation'] for p in graph['perception']} == {
        'deterministic',
        'max_prob',
        'dropout T=2',
        'bootstrap K=2',
    }
    summary = summaries[0]
    assert summary.frames_evaluated == 3 and len(summary.results) == len(graph['results'])
    # A control's row: its base method and the control, each a constant of MethodResult.
    for row, result in zip(summary.results, graph['results'], strict=True):
        assert row.method == (result['base'] or result['method'])
        assert row.control == (result['method'] if result['base'] else MethodResult.CONTROL_NONE)
        assert row.uncertainty_measure == (result['measure'] or MethodResult.MEASURE_NONE)
        assert (row.num_samples, row.num_bootstraps) == (
            result['num_samples'],
            result['num_bootstraps'],
        )
    rows = {(r.method, r.control, r.num_samples, r.num_bootstraps) for r in summary.results}
    assert {
        (MethodResult.METHOD_GROUND_TRUTH, MethodResult.CONTROL_NONE, 0, 0),
        (MethodResult.METHOD_MAX_PROB, MethodResult.CONTROL_NONE, 0, 0),
        (MethodResult.METHOD_DROPOUT, MethodResult.CONTROL_NONE, 2, 0),
        (MethodResult.METHOD_DROPOUT, MethodResult.CONTROL_PLACEBO, 2, 0),
        (MethodResult.METHOD_BOOTSTRAP, MethodResult.CONTROL_ORACLE, 0, 2),
        (MethodResult.METHOD_BOOTSTRAP, MethodResult.CONTROL_CONSTANT, 0, 2),
    } <= rows
    kappa0 = [r for r in summary.results if r.method == 'dropout' and r.risk_weight == 0]
    assert len(kappa0) == 1 and kappa0[0].control == MethodResult.CONTROL_NONE


@pytest.mark.parametrize(
    ('made_with', 'wanted', 'differs'),
    [
        (('num_samples:=3',), (), 'T/K 3 (wanted 2)'),
        (
            ('num_samples:=2', 'uncertainty_measure:=cvar', 'cvar_alpha:=0.5', 'risk_weight:=8.0'),
            ('measure:=cvar', 'cvar_alpha:=0.1'),
            'cvar_alpha 0.5 (wanted 0.1)',
        ),
    ],
    ids=['T', 'cvar_alpha'],
)
def test_the_node_refuses_maps_made_with_other_settings(
    probe: Probe,
    processes: Processes,
    small_bag: Path,
    segmentation_params: Path,
    tmp_path: Path,
    made_with: tuple[str, ...],
    wanted: tuple[str, ...],
    differs: str,
) -> None:
    # The evaluator sets the parameters of an impostor that accepts them and changes nothing;
    # the real segmentation node keeps making its maps with its own T (or α).
    seg = processes.ros2_run(
        'segmentation_node',
        '--ros-args',
        '--params-file',
        str(segmentation_params),
        *(arg for value in made_with for arg in ('-p', value)),
    )
    planner = processes.ros2_run('planner_node', '--ros-args', '-p', 'map_source:=auto')
    probe.wait_for_node('segmentation_node', seg, planner)
    summaries = probe.collect(EvaluationSummary, '/evaluation/summary', MAP_QOS)
    out = tmp_path / 'graph'
    evaluator = processes.ros2_run(
        'evaluator_node',
        '--ros-args',
        *('-p', f'bag:={small_bag}', '-p', f'output_dir:={out}', '-p', 'pairs:=2'),
        *('-p', 'methods:=[dropout]', '-p', 'samples:=[2]', '-p', 'risk_weights:=[8.0]'),
        *('-p', 'segmentation_node:=impostor', '-p', 'result_timeout:=3.0'),
        *('-p', 'max_resends:=1'),
        *(arg for value in wanted for arg in ('-p', value)),
    )
    impostor = processes.python(TOOLS / 'accept_parameters.py', 'impostor')
    evaluator.process.wait(timeout=120)
    assert evaluator.process.returncode == 0, evaluator.output
    assert f'refusing the cost map of frame 1: made with {differs}' in evaluator.output
    report = json.loads((out / 'report.json').read_text())
    assert report['frames']['evaluated'] == 0
    reasons = [s['reason'] for s in report['frames']['skipped']]
    assert len(reasons) == 3
    assert all('no cost map made with dropout λ=8 T=2' in r for r in reasons)
    assert f'refused 2 made with {differs}' in reasons[1]  # sent twice
    assert report['results'][0]['paths'] == 0
    # The summary lists them too: index, stamp, the reason code and the reason in words.
    probe.spin_until(lambda: bool(summaries), 10, 'the evaluation summary', seg, planner)
    skipped = summaries[0].skipped
    assert [s.reason for s in skipped] == [SkippedFrame.REASON_NO_MAP] * 3
    assert [s.detail for s in skipped] == reasons
    assert [(s.index, s.stamp.sec * 10**9 + s.stamp.nanosec) for s in skipped] == [
        (s['index'], s['stamp']) for s in report['frames']['skipped']
    ]
    for node in (seg, planner, impostor):
        assert node.alive(), node.output


def test_a_bag_without_images_is_a_clear_error(tmp_path: Path) -> None:
    fixture = Path(__file__).resolve().parents[1] / 'fixtures/rosbag2/sqlite3_talker'
    result = subprocess.run(
        [str(resolve_executable('evaluator_node')), '--ros-args', '-p', f'bag:={fixture}'],
        env=ros_env(),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode != 0
    assert '/uav/camera/image_raw' in result.stderr and '/topic' in result.stderr
    assert 'Traceback' not in result.stderr


EVALUATOR = {spec.name: spec for spec in EVALUATOR_PARAMETERS}
PARAMS_FILE = Path(__file__).resolve().parents[2] / 'config' / 'riskaware_nav.yaml'


@pytest.mark.parametrize(
    ('argument', 'value', 'reason'),
    [
        ('pairs:=0', 0, 'pairs must be an integer in [1, 1000], got 0'),
        ('methods:=[magic]', ['magic'], 'methods must be a list, each one of ground_truth, '),
        ('result_timeout:=-1', -1, 'result_timeout must be a finite number in [0.1, 3600] s'),
    ],
)
def test_a_bad_parameter_stops_the_node_at_start_up_with_the_tables_reason(
    argument: str, value: object, reason: str
) -> None:
    line = refusal_at_start_up('evaluator_node', '-p', argument)
    refusal = check(EVALUATOR[argument.partition(':=')[0]], value)  # type: ignore[arg-type]
    assert refusal is not None and reason in refusal
    assert line == f'EvaluatorNode: error: {refusal}'


def test_the_shipped_params_file_starts_the_node_up_to_its_bag() -> None:
    line = refusal_at_start_up('evaluator_node', '--params-file', str(PARAMS_FILE))
    assert line.endswith('the bag parameter is required (-p bag:=PATH)')


def test_the_parameters_are_described_and_read_only(
    probe: Probe, small_bag: Path, tmp_path: Path
) -> None:
    # No segmentation node in its namespace: the evaluator waits for its set_parameters service.
    args = ['-r', '__ns:=/evaluator_params', '-p', f'bag:={small_bag}']
    node = NodeProcess.ros2_run(
        'evaluator_node', '--ros-args', *args, '-p', f'output_dir:={tmp_path / "out"}'
    )
    try:
        describe = probe.node.create_client(
            DescribeParameters, '/evaluator_params/evaluator_node/describe_parameters'
        )
        (pairs,) = probe.call(
            describe, DescribeParameters.Request(names=['pairs']), node
        ).descriptors
        assert pairs.read_only and pairs.additional_constraints == 'an integer in [1, 1000]'
        (result,) = set_parameters(probe, node, 'evaluator_params/evaluator_node', pairs=5)
        assert not result.successful and 'read-only' in result.reason
    finally:
        status = node.stop()
    # Interrupted while it waits for the graph: an aborted evaluation, one line, no traceback.
    assert status == 1 and 'evaluation aborted: ROS shut down' in node.output, node.output
    assert 'Traceback' not in node.output, node.output


@pytest.mark.parametrize('shutdown_when_done', ['true', 'false'])
def test_a_report_that_cannot_be_written_ends_the_node_with_one_line_and_status_1(
    small_bag: Path, tmp_path: Path, shutdown_when_done: str
) -> None:
    blocker = tmp_path / 'a_file'
    blocker.write_text('where the report folder should be')
    out = blocker / 'report'
    node = NodeProcess.ros2_run(
        'evaluator_node',
        '--ros-args',
        *('-r', '__ns:=/unwritable', '-p', f'bag:={small_bag}', '-p', f'output_dir:={out}'),
        *('-p', 'methods:=[ground_truth]', '-p', 'pairs:=2'),
        *('-p', f'shutdown_when_done:={shutdown_when_done}'),
    )
    try:
        status = node.process.wait(timeout=60)  # the worker's failure ends the node
    finally:
        node.stop()
    failed = [line for line in node.output.splitlines() if 'evaluation failed' in line]
    assert status == 1, node.output
    assert len(failed) == 1 and str(out) in failed[0], node.output
    assert 'Traceback' not in node.output, node.output
