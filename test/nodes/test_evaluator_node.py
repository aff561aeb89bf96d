"""evaluator_node replaying a bag through segmentation_node and planner_node over DDS."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from riskaware_nav.msg import EvaluationSummary

from riskaware_nav.bags import LabelledImage, write_bag
from riskaware_nav.evaluation import EvaluationConfig, evaluate_bag, settings
from riskaware_nav.nodes.messages import MAP_QOS
from riskaware_nav.sampler import Segmenter
from riskaware_nav.synth import render_scene
from ros_harness import Probe, Processes, resolve_executable, ros_env

METHODS = ['ground_truth', 'deterministic', 'dropout', 'bootstrap']


@pytest.fixture
def small_bag(tmp_path: Path) -> Path:
    """Three synthetic frames at 48×64."""
    bag = tmp_path / 'bag'
    scenes = [render_scene(7, k, size=(48, 64)) for k in range(3)]
    write_bag(bag, [LabelledImage(s.image, s.label) for s in scenes])
    return bag


def test_the_graph_gives_the_offline_numbers_for_the_same_seed(
    probe: Probe,
    processes: Processes,
    small_bag: Path,
    segmentation_params: Path,
    tiny_weights: dict[str, object],
    tmp_path: Path,
) -> None:
    summaries = probe.collect(EvaluationSummary, '/evaluation/summary', MAP_QOS)
    seg = processes.ros2_run(
        'segmentation_node', '--ros-args', '--params-file', str(segmentation_params)
    )
    planner = processes.ros2_run('planner_node')
    out = tmp_path / 'graph'
    evaluator = processes.ros2_run(
        'evaluator_node',
        '--ros-args',
        '-p',
        f'bag:={small_bag}',
        '-p',
        f'output_dir:={out}',
        '-p',
        'pairs:=3',
        '-p',
        'samples:=[2]',
        '-p',
        'bootstraps:=[2]',
        '-p',
        f'methods:={json.dumps(METHODS)}',
    )
    probe.wait_for_messages(summaries, 1, seg, planner, evaluator, timeout=240)
    evaluator.process.wait(timeout=30)
    assert evaluator.process.returncode == 0, evaluator.output
    graph = json.loads((out / 'report.json').read_text())
    assert graph['frames']['total'] == 3 and graph['frames']['evaluated'] == 3

    segmenter = Segmenter.from_checkpoints(
        tiny_weights['dropout_checkpoint'], tiny_weights['bootstrap_checkpoints']
    )
    config = EvaluationConfig(settings=tuple(settings(METHODS, [8.0], [2], [2])), pairs=3)
    offline = evaluate_bag(small_bag, segmenter, config, progress=False)
    assert len(graph['results']) == len(offline.summaries) == 4
    for node_result, summary in zip(graph['results'], offline.summaries, strict=True):
        assert node_result['method'] == summary.method
        assert node_result['paths'] == summary.paths == 9
        assert node_result['mean_surprise'] == pytest.approx(summary.mean_surprise, rel=1e-9)
        assert node_result['mean_expected_cost'] == pytest.approx(
            summary.mean_expected_cost, rel=1e-9
        )
        assert node_result['mean_actual_cost'] == pytest.approx(summary.mean_actual_cost, rel=1e-9)
    ground_truth = graph['results'][0]
    assert ground_truth['mean_surprise'] == 0.0
    summary = summaries[0]
    assert summary.frames_evaluated == 3 and len(summary.results) == 4
    assert (out / 'report.md').exists()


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
