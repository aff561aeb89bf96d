"""The package layout: colcon build, ros2 run resolution, messages across processes."""

from __future__ import annotations

import ast
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from riskaware_nav.msg import RiskCostMap

from ros_harness import Probe, Processes, resolve_executable, ros_env

REPO = Path(__file__).resolve().parents[1]
TOOLS = Path(__file__).parent / 'tools'
EXECUTABLES = ('segmentation_node', 'planner_node', 'evaluator_node', 'mapping_node')
CORE_MODULES = sorted(
    p.stem for p in (REPO / 'riskaware_nav').glob('*.py') if p.stem != '__init__'
)


@pytest.mark.parametrize('executable', EXECUTABLES)
def test_ros2_run_finds_and_runs_each_executable(executable: str) -> None:
    path = resolve_executable(executable)
    result = subprocess.run(
        [str(path), '--help'], env=ros_env(), capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
    assert 'Traceback' not in result.stderr


def test_cli_is_on_the_path_of_the_install() -> None:
    cli = shutil.which('riskaware-nav')
    assert cli is not None
    result = subprocess.run([cli, '--help'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0
    for command in (
        'synth',
        'train',
        'make-bag',
        'evaluate',
        'experiments',
        'synth-flight',
        'evaluate-flight',
    ):
        assert command in result.stdout


def test_core_modules_never_import_rclpy() -> None:
    for name in CORE_MODULES:
        tree = ast.parse((REPO / 'riskaware_nav' / f'{name}.py').read_text())
        imported = {
            alias.name.split('.')[0]
            for node in ast.walk(tree)
            if isinstance(node, ast.Import)
            for alias in node.names
        } | {
            (node.module or '').split('.')[0]
            for node in ast.walk(tree)
            if isinstance(node, ast.ImportFrom)
        }
        assert 'rclpy' not in imported, f'riskaware_nav/{name}.py imports rclpy'
    code = (
        'import importlib, sys\n'
        f'for name in {CORE_MODULES!r}:\n'
        "    importlib.import_module('riskaware_nav.' + name)\n"
        "assert 'rclpy' not in sys.modules, sorted(m for m in sys.modules if 'rcl' in m)\n"
    )
    subprocess.run([sys.executable, '-c', code], check=True, cwd=REPO, timeout=120)


def test_custom_message_crosses_processes_field_for_field(
    probe: Probe, processes: Processes
) -> None:
    sys.path.insert(0, str(TOOLS))
    from publish_costmap import known_costmap

    publisher = processes.python(TOOLS / 'publish_costmap.py')
    qos = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    received = probe.collect(RiskCostMap, '/risk_costmap/full', qos)
    got = probe.wait_for_messages(received, 1, publisher)[0]
    want = known_costmap()
    for field in RiskCostMap.get_fields_and_field_types():
        a, b = getattr(got, field), getattr(want, field)
        if field in ('class_cost', 'uncertainty', 'cost', 'class_costs'):
            assert list(a) == pytest.approx(list(b)), field
        elif field == 'labels':
            assert bytes(a) == bytes(b)
        else:
            assert a == b, field
    assert math.isinf(got.cost[-1])


def test_plain_colcon_build_of_a_workspace_with_this_repo(tmp_path: Path) -> None:
    src = tmp_path / 'ws' / 'src' / 'riskaware_nav'
    ignore = shutil.ignore_patterns(
        '.git', '.venv', 'build', 'install', 'log', 'data', '__pycache__', '*.so', '.*_cache'
    )
    shutil.copytree(REPO, src, ignore=ignore)
    ws = tmp_path / 'ws'
    env = dict(os.environ, AMENT_PREFIX_PATH=sys.prefix)
    for var in ('COLCON_PREFIX_PATH', 'CMAKE_PREFIX_PATH', 'PYTHONPATH'):
        env.pop(var, None)
    build = subprocess.run(
        ['colcon', 'build'], cwd=ws, env=env, capture_output=True, text=True, timeout=600
    )
    assert build.returncode == 0, build.stdout + build.stderr
    check = (
        'set +u; source install/setup.bash; set -u; cd /; python -c "'
        'from riskaware_nav.msg import RiskCostMap, EvaluationSummary, MethodResult; '
        'import riskaware_nav, riskaware_nav.cli; '
        'from ament_index_python.packages import get_package_prefix as p; '
        "print(p('riskaware_nav'), riskaware_nav.__path__)\""
    )
    result = subprocess.run(
        ['bash', '-c', check], cwd=ws, env=env, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    prefix = ws / 'install' / 'riskaware_nav'
    assert str(prefix) in result.stdout
    for executable in EXECUTABLES:
        assert os.access(prefix / 'lib' / 'riskaware_nav' / executable, os.X_OK)
