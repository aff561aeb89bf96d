"""Launch the risk-aware navigation graph on a ROS 2 Jazzy install.

ros2 launch riskaware_nav riskaware_nav.launch.py [namespace:=NS] [use_sim_time:=true]
    [log_level:=debug] [params_file:=F] [link:=true] [autostart:=false] [evaluate:=true bag:=B]
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from ament_index_python.packages import get_package_share_directory
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'riskaware_nav'
MANAGED = ('segmentation_node', 'planner_node', 'mapping_node')
"""Lifecycle nodes: they configure and activate themselves, or a lifecycle manager does."""
EVALUATOR = 'evaluator_node'
PARAMS_FILE = 'riskaware_nav.yaml'
"""The default params_file, in the package's config/."""
OVERLAYS = {'link': 'link.yaml', 'evaluate': 'evaluate.yaml'}
"""Files of config/ over params_file, in this order, where their argument is true."""


def generate_launch_description() -> LaunchDescription:
    """The segmentation, planner and mapping nodes, and the evaluator with evaluate:=true."""
    config = Path(get_package_share_directory(PACKAGE)) / 'config'
    arguments = (
        ('namespace', '', 'namespace of every node (their topics and services are relative)'),
        ('use_sim_time', 'false', 'use /clock, e.g. of a bag played with --clock'),
        ('log_level', 'info', 'log level of every node (debug, info, warn, error)'),
        ('params_file', str(config / PARAMS_FILE), 'ROS 2 parameters file of every node'),
        ('link', 'false', 'overlay config/link.yaml: UAV and UGV on two hosts, a radio link'),
        (
            'autostart',
            'true',
            'the lifecycle nodes configure and activate themselves; false: a manager does',
        ),
        ('evaluate', 'false', 'also run evaluator_node, with the overlay config/evaluate.yaml'),
        ('bag', '', 'bag the evaluator replays'),
    )
    return LaunchDescription(
        [
            *(
                DeclareLaunchArgument(name, default_value=default, description=description)
                for name, default, description in arguments
            ),
            OpaqueFunction(function=_nodes),
        ]
    )


def _true(context: LaunchContext, name: str) -> bool:
    return LaunchConfiguration(name).perform(context).strip().lower() in ('true', '1')


def _parameters(files: list[Path], node: str) -> dict[str, Any]:
    """A node's section of each file, merged in order (a later file wins).

    Given as values, not as files: a file's section is keyed by the node's name, which a
    namespace would no longer match.
    """
    merged: dict[str, Any] = {}
    for path in files:
        section = (yaml.safe_load(path.read_text()) or {}).get(node) or {}
        merged.update(section.get('ros__parameters') or {})
    return merged


def _nodes(context: LaunchContext) -> list[Node]:
    config = Path(get_package_share_directory(PACKAGE)) / 'config'
    files = [Path(LaunchConfiguration('params_file').perform(context))]
    files += [
        config / overlay for argument, overlay in OVERLAYS.items() if _true(context, argument)
    ]
    bag = LaunchConfiguration('bag').perform(context)
    nodes = []
    for executable in (*MANAGED, EVALUATOR) if _true(context, 'evaluate') else MANAGED:
        parameters = _parameters(files, executable)
        parameters['use_sim_time'] = _true(context, 'use_sim_time')
        if executable in MANAGED:
            parameters['autostart'] = _true(context, 'autostart')
        elif bag:
            parameters['bag'] = bag
        nodes.append(
            Node(
                package=PACKAGE,
                executable=executable,
                name=executable,
                namespace=LaunchConfiguration('namespace').perform(context),
                parameters=[parameters],
                ros_arguments=['--log-level', LaunchConfiguration('log_level').perform(context)],
                output='screen',
            )
        )
    return nodes
