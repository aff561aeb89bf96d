"""The package as others get it: a fresh clone, rosdep's view of package.xml, pip without ROS."""

from __future__ import annotations

import ast
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from ament_index_python.packages import get_packages_with_prefixes

REPO = Path(__file__).resolve().parents[1]
NOT_SOURCE = {'.git', '.venv', 'build', 'install', 'log', 'out', 'data', '__pycache__'}

ROS_ONLY_ON_A_ROS_INSTALL = {'launch', 'launch_ros'}
"""ROS packages the launch file imports that are not on PyPI (so not in this venv's index)."""
ROSDEP_KEYS = {
    'numpy': 'python3-numpy',
    'cv2': 'python3-opencv',
    'yaml': 'python3-yaml',
    'tqdm': 'python3-tqdm',
    'matplotlib': 'python3-matplotlib',
}
"""Python modules the code imports → their rosdep keys."""
PIP_ONLY = {'torch', 'rosbags'}
"""Imported, without a rosdep key: package.xml must say they come from pip."""


def repository_files() -> list[Path]:
    """Every file of the checkout, without VCS data, venv and build output."""
    return [
        path
        for path in REPO.rglob('*')
        if path.is_file() and not any(_generated(part) for part in path.relative_to(REPO).parts)
    ]


def _generated(part: str) -> bool:
    return part in NOT_SOURCE or part.endswith(('_cache', '.egg-info'))


def test_no_file_in_the_repository_reads_the_shared_folder() -> None:
    # A user's clone has nothing beside it: what the tests need lies in test/fixtures/.
    parent = '..' + '/shared'
    patterns = re.compile(
        '|'.join(
            (
                re.escape(parent),
                r"""['"]shared['"]\s*/""",
                r"""parents\[\d+\]\s*/\s*['"]shared""",
            )
        )
    )
    hits = []
    for path in repository_files():
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue  # weights, bags, images
        hits += [f'{path.relative_to(REPO)}: {m.group()}' for m in patterns.finditer(text)]
    assert not hits
    fixtures = REPO / 'test' / 'fixtures'
    assert (fixtures / 'aeroscapes' / 'frame_852x480.jpg').is_file()
    assert (fixtures / 'rosbag2' / 'sqlite3_talker' / 'metadata.yaml').is_file()


def imported_modules(paths: list[Path]) -> set[str]:
    """Top-level names of every module imported (anywhere) in these Python files."""
    names: set[str] = set()
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {alias.name.split('.')[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split('.')[0])
    return names


def test_package_xml_declares_every_package_the_code_imports() -> None:
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    manifest = ET.parse(REPO / 'package.xml', parser).getroot()
    declared = {
        element.text
        for tag in ('depend', 'exec_depend', 'build_depend', 'build_export_depend')
        for element in manifest.iter(tag)
    }
    assert 'ament_cmake_pytest' in {e.text for e in manifest.iter('test_depend')}
    pip_note = ' '.join(node.text or '' for node in manifest.iter() if node.tag is ET.Comment)
    code = [*(REPO / 'riskaware_nav').rglob('*.py'), *(REPO / 'launch').glob('*.py')]
    imported = imported_modules(code) - set(sys.stdlib_module_names) - {'riskaware_nav'}
    ros_packages = set(get_packages_with_prefixes()) | ROS_ONLY_ON_A_ROS_INSTALL
    undeclared = []
    for name in sorted(imported):
        if name in ros_packages:
            ok = name in declared
        elif name in ROSDEP_KEYS:
            ok = ROSDEP_KEYS[name] in declared
        else:
            ok = name in PIP_ONLY and name in pip_note
        if not ok:
            undeclared.append(name)
    assert not undeclared, f'imported but not declared in package.xml: {undeclared}'
    assert {'rclpy', 'builtin_interfaces', 'launch', 'launch_ros'} <= imported


def test_pip_install_without_ros_gives_the_cli_and_a_one_line_error_for_the_graph(
    tmp_path: Path,
) -> None:
    source = tmp_path / 'riskaware_nav'
    shutil.copytree(REPO, source, ignore=shutil.ignore_patterns(*NOT_SOURCE, '*.so'))
    venv = tmp_path / 'venv'
    subprocess.run([sys.executable, '-m', 'venv', str(venv)], check=True, timeout=120)
    env = {k: v for k, v in os.environ.items() if not k.startswith(('AMENT', 'COLCON', 'ROS'))}
    for var in ('PYTHONPATH', 'LD_LIBRARY_PATH', 'CMAKE_PREFIX_PATH', 'VIRTUAL_ENV'):
        env.pop(var, None)
    env['PATH'] = f'{venv / "bin"}{os.pathsep}{env["PATH"]}'

    def run(*args: str | Path) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [str(a) for a in args],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=600,
        )

    install = run(venv / 'bin' / 'python', '-m', 'pip', 'install', '--quiet', source)
    assert install.returncode == 0, install.stdout + install.stderr
    no_ros = run(venv / 'bin' / 'python', '-c', 'import rclpy')
    assert no_ros.returncode != 0 and 'rclpy' in no_ros.stderr  # really without ROS

    cli = venv / 'bin' / 'riskaware-nav'
    help_text = run(cli, '--help')
    assert help_text.returncode == 0, help_text.stderr
    synth = run(cli, 'synth', '--out', tmp_path / 'synth', '--count', '2', '--size', '36x48')
    assert synth.returncode == 0, synth.stderr
    assert (tmp_path / 'synth' / 'ImageSets' / 'trn.txt').is_file()
    evaluate = run(
        cli,
        'evaluate',
        source / 'bags' / 'aeroscapes_synth_val',
        '--out',
        tmp_path / 'report',
        '--methods',
        'ground_truth',
        'deterministic',
        '--pairs',
        '1',
    )
    assert evaluate.returncode == 0, evaluate.stderr
    assert (tmp_path / 'report' / 'report.json').is_file()
    graph = run(cli, 'graph')
    assert graph.returncode == 2
    lines = graph.stderr.strip().splitlines()
    assert len(lines) == 1 and 'needs ROS 2' in lines[0] and 'rclpy' in lines[0], graph.stderr
