# mypy: disable-error-code="no-untyped-call"
# (rclpy leaves Node.get_logger, Node.destroy_node, QoSProfile and Timer.reset unannotated.)
"""``riskaware-nav graph``: the three nodes in one process, on one executor thread.

The primary way is one process per node (``ros2 run``); this is a convenience. The executor is
a SingleThreadedExecutor: no callback of the three blocks (inference and evaluation run on the
nodes' own threads), and with rclpy's MultiThreadedExecutor, whose pool threads contend for the
GIL with the inference thread, image → path took 38–280 ms instead of 23–25 ms
(deterministic, BENCHMARKS.md).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import rclpy
from ament_index_python.packages import get_package_share_directory
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.utilities import try_shutdown

from riskaware_nav.nodes._main import cap_openmp_spinning, set_publication_mode
from riskaware_nav.nodes.allocator import keep_freed_memory
from riskaware_nav.nodes.lifecycle import ManagedNode


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Options of ``riskaware-nav graph``."""
    parser.add_argument('--params-file', help='ROS 2 parameters file (config/riskaware_nav.yaml)')
    parser.add_argument('--bag', help='also run evaluator_node replaying this bag')


def run(args: argparse.Namespace) -> int:
    """Spin segmentation_node, planner_node and (with --bag) evaluator_node until interrupted."""
    cap_openmp_spinning()  # before the nodes import torch
    set_publication_mode()
    from riskaware_nav.nodes.evaluator_node import EvaluatorNode
    from riskaware_nav.nodes.planner_node import PlannerNode
    from riskaware_nav.nodes.segmentation_node import SegmentationNode

    ros_args = ['--ros-args']
    if args.params_file:
        ros_args += ['--params-file', args.params_file]
    if args.bag:
        # The evaluation's overrides (lossless input, A* on the full map), as in the demo.
        overlay = Path(get_package_share_directory('riskaware_nav')) / 'config/evaluate.yaml'
        ros_args += ['--params-file', str(overlay), '-p', f'evaluator_node:bag:={args.bag}']
    keep_freed_memory()
    rclpy.init(args=ros_args)
    nodes: list[Node] = []
    executor = SingleThreadedExecutor()
    try:
        for make_node in (SegmentationNode, PlannerNode, *([EvaluatorNode] if args.bag else [])):
            nodes.append(make_node())  # one by one: an interrupt still destroys the made ones
            node = nodes[-1]
            if isinstance(node, ManagedNode) and (reason := node.autostart()) is not None:
                print(f'riskaware-nav graph: error: {node.get_name()}: {reason}', file=sys.stderr)
                return 1
            executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            node.destroy_node()
        try_shutdown()
    return 0
