"""The launch file, read with ast (the launch package is not on PyPI): nodes, files, overlays."""

from __future__ import annotations

import ast
from pathlib import Path

import yaml

from riskaware_nav.nodes.mapping_table import MAPPING_PARAMETERS
from riskaware_nav.nodes.parameter_spec import Spec, check
from riskaware_nav.nodes.tables import (
    EVALUATOR_PARAMETERS,
    PLANNER_PARAMETERS,
    SEGMENTATION_PARAMETERS,
)
from ros_harness import resolve_executable

REPO = Path(__file__).resolve().parents[1]
LAUNCH = REPO / 'launch' / 'riskaware_nav.launch.py'
TABLES: dict[str, tuple[Spec, ...]] = {
    'segmentation_node': SEGMENTATION_PARAMETERS,
    'planner_node': PLANNER_PARAMETERS,
    'mapping_node': MAPPING_PARAMETERS,
    'evaluator_node': EVALUATOR_PARAMETERS,
}


def launch_constants() -> dict[str, object]:
    """The launch file's module-level constants that are literals."""
    values = {}
    for statement in ast.parse(LAUNCH.read_text()).body:
        if isinstance(statement, ast.Assign) and isinstance(statement.targets[0], ast.Name):
            try:
                values[statement.targets[0].id] = ast.literal_eval(statement.value)
            except ValueError:  # not a literal
                continue
    return values


def launch_arguments() -> set[str]:
    """The names of the launch arguments: the first items of the ``arguments`` tuples."""
    tree = ast.parse(LAUNCH.read_text())
    (assignment,) = [
        node
        for node in ast.walk(tree)
        if isinstance(node, ast.Assign)
        and isinstance(node.targets[0], ast.Name)
        and node.targets[0].id == 'arguments'
    ]
    assert isinstance(assignment.value, ast.Tuple)
    names = set()
    for argument in assignment.value.elts:
        assert isinstance(argument, ast.Tuple) and isinstance(argument.elts[0], ast.Constant)
        names.add(argument.elts[0].value)
    return names


def test_the_launch_file_starts_every_node_as_an_installed_executable() -> None:
    constants = launch_constants()
    launched = {*constants['MANAGED'], constants['EVALUATOR']}  # type: ignore[misc]
    assert launched == {path.name for path in (REPO / 'scripts').glob('*_node')}
    for executable in launched:
        resolve_executable(executable)  # as ros2 run finds it: lib/riskaware_nav/<executable>
    # the managed ones are exactly the lifecycle nodes (those with an autostart parameter)
    lifecycle = {n for n, table in TABLES.items() if any(s.name == 'autostart' for s in table)}
    assert set(constants['MANAGED']) == lifecycle  # type: ignore[call-overload]


def test_the_launch_arguments_and_the_files_they_name() -> None:
    constants = launch_constants()
    overlays = constants['OVERLAYS']
    assert isinstance(overlays, dict)
    assert launch_arguments() == {
        'namespace',
        'use_sim_time',
        'log_level',
        'params_file',
        'autostart',
        'evaluate',
        'bag',
        *overlays,
    }
    for name in (constants['PARAMS_FILE'], *overlays.values()):
        shipped = yaml.safe_load((REPO / 'config' / str(name)).read_text())
        for node, section in shipped.items():  # each value one its node's table accepts
            table = {spec.name: spec for spec in TABLES[node]}
            for parameter, value in section['ros__parameters'].items():
                assert check(table[parameter], value) is None, (name, node, parameter)


def test_the_demo_the_graph_command_and_the_launch_file_share_the_evaluation_overlay() -> None:
    overlay = launch_constants()['OVERLAYS']['evaluate']  # type: ignore[index]
    values = yaml.safe_load((REPO / 'config' / overlay).read_text())
    assert values['segmentation_node']['ros__parameters'] == {'image_reliability': 'reliable'}
    assert values['planner_node']['ros__parameters'] == {'map_source': 'full'}
    demo = (REPO / 'scripts' / 'demo.sh').read_text()
    assert f'overlay=config/{overlay}' in demo
    assert demo.count('--params-file "$overlay"') == 2  # segmentation_node and planner_node
    assert 'image_reliability:=' not in demo and 'map_source:=' not in demo  # no second copy
    graph = (REPO / 'riskaware_nav' / 'nodes' / 'graph.py').read_text()
    assert f"'config/{overlay}'" in graph and 'map_source:=' not in graph
