"""``riskaware-nav graph``: all three nodes in one process."""

from __future__ import annotations

import shutil
from pathlib import Path

from ros_harness import Probe, Processes


def test_graph_command_runs_segmentation_and_planner_in_one_process(
    probe: Probe, processes: Processes, segmentation_params: Path
) -> None:
    cli = shutil.which('riskaware-nav')
    assert cli is not None
    graph = processes.python(Path(cli), 'graph', '--params-file', str(segmentation_params))
    probe.wait_for_node('segmentation_node', graph, timeout=60)
    probe.wait_for_node('planner_node', graph)
    assert graph.alive()
