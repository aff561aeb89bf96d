"""The package layout: colcon build, ros2 run resolution, messages across processes."""

from __future__ import annotations

import math
import os
import re
import shlex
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


README_SECTION = '## Running on a ROS 2 Jazzy install'
ROS_INSTALL = '# ROS install'
"""The README marks the lines that need ROS 2 itself (apt, rosdep, ros2 launch, rosbag2)."""
COLCON_TESTS = ('test_costmap', 'test_grid')
STOP_BACKGROUND_NODES = """
pids=$(jobs -p)
[ -z "$pids" ] && exit
kill -TERM $pids 2>/dev/null
for _ in $(seq 100); do kill -0 $pids 2>/dev/null || break; sleep 0.1; done
for pid in $pids; do
  kill -0 $pid 2>/dev/null && echo "node $pid survived SIGTERM for 10 s" && kill -KILL $pid
done
wait
"""
"""The README's `&` nodes get SIGTERM when the script ends; one still alive after 10 s is a bug."""


def readme_commands() -> list[str]:
    """The lines of the README's ROS-install code block that can run here."""
    text = (REPO / 'README.md').read_text()
    section = text[text.index(README_SECTION) :]
    block = section.split('```\n', 2)[1]
    return [line for line in block.splitlines() if line and ROS_INSTALL not in line]


@pytest.fixture(scope='module')
def workspace(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """A workspace made by the README's commands, run as a bash script with ~ in a temp folder.

    What differs from a user's shell, and only that: the clone is a copy of this checkout (its
    uncommitted changes too), ``ros2`` is test/tools/ros2 (``ros2 run`` and ``ros2 pkg prefix``
    done as ros2cli does), the Fast DDS profile is the installed loopback-only variant (DDS stays
    on this machine) and the evaluator scores two methods on two pairs a frame, to be quick.
    """
    home = tmp_path_factory.mktemp('home')
    clone = home / 'clone'
    ignore = shutil.ignore_patterns(
        '.git',
        '.venv',
        'build',
        'install',
        'log',
        'data',
        'out',
        '__pycache__',
        '*.so',
        '.*_cache',
    )
    shutil.copytree(REPO, clone, ignore=ignore)
    script = ['set -eo pipefail', f'trap {shlex.quote(STOP_BACKGROUND_NODES)} EXIT']
    for line in readme_commands():
        line = line.replace('git clone <this repo> riskaware_nav', f'cp -a {clone} riskaware_nav')
        line = line.replace('fastdds_large_data.xml', 'fastdds_large_data_localhost.xml')
        if 'evaluator_node' in line:
            line += " -p 'methods:=[ground_truth, deterministic]' -p pairs:=2"
        script.append(line)
    env = dict(ros_env(), HOME=str(home), AMENT_PREFIX_PATH=sys.prefix)
    env['PATH'] = f'{TOOLS}{os.pathsep}{env["PATH"]}'
    for var in ('COLCON_PREFIX_PATH', 'CMAKE_PREFIX_PATH', 'PYTHONPATH'):
        env.pop(var, None)
    env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
    result = subprocess.run(
        ['bash', '-c', '\n'.join(script)],
        cwd=home,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    return home / 'ws', output


def test_the_readme_ros_install_commands_build_test_and_run_the_graph(
    workspace: tuple[Path, str],
) -> None:
    ws, output = workspace
    assert 'Surprise factor' in output  # the evaluator's table: the graph scored the bag
    assert 'Traceback' not in output
    assert 'survived SIGTERM' not in output
    share = ws / 'install' / 'riskaware_nav' / 'share' / 'riskaware_nav'
    for installed in (
        'config/riskaware_nav.yaml',
        'config/fastdds_large_data.xml',
        'bags/aeroscapes_synth_val/metadata.yaml',
        'launch/riskaware_nav.launch.py',
    ):
        assert (share / installed).is_file(), installed


def test_colcon_test_runs_the_suite_and_colcon_test_result_lists_it(
    workspace: tuple[Path, str],
) -> None:
    ws, output = workspace
    results = ws / 'build' / 'riskaware_nav' / 'test_results' / 'riskaware_nav'
    assert sorted(p.name for p in results.glob('*.xunit.xml')) == [
        f'{name}.xunit.xml' for name in COLCON_TESTS
    ]
    summary = [line for line in output.splitlines() if line.startswith('Summary: ')]
    assert summary, output
    counts = summary[-1].split()
    assert int(counts[1]) > 0 and ' 0 errors, 0 failures' in summary[-1], summary[-1]
    registered = subprocess.run(
        ['ctest', '-N'], cwd=ws / 'build' / 'riskaware_nav', capture_output=True, text=True
    )
    listed = set(re.findall(r'Test +#\d+: (\S+)', registered.stdout))
    test_files = {
        p.stem for p in [*REPO.glob('test/test_*.py'), *REPO.glob('test/nodes/test_*.py')]
    }
    assert listed == test_files


def test_plain_colcon_build_of_a_workspace_with_this_repo(workspace: tuple[Path, str]) -> None:
    ws, _ = workspace
    env = dict(os.environ, AMENT_PREFIX_PATH=sys.prefix)
    for var in ('COLCON_PREFIX_PATH', 'CMAKE_PREFIX_PATH', 'PYTHONPATH'):
        env.pop(var, None)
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
