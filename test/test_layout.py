"""The package's layout: subpackages by job, a layering contract that holds and can break."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / 'riskaware_nav'
LINT_IMPORTS = Path(sys.executable).with_name('lint-imports')
ENTRY_FILES = {'__init__.py', '__main__.py', 'native.py', 'py.typed'}
"""What the top level holds besides subpackages."""
MAX_MODULE_LINES = 500


def lint_imports(root: Path) -> subprocess.CompletedProcess[str]:
    """Run import-linter on the copy of the package in ``root`` with the repository's contract."""
    env = {**os.environ, 'PYTHONPATH': str(root)}  # this copy, not the installed package
    return subprocess.run(
        [str(LINT_IMPORTS), '--config', str(REPO / 'setup.cfg'), '--no-cache'],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_the_layering_contract_holds() -> None:
    result = lint_imports(REPO)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'Contracts: 3 kept, 0 broken.' in result.stdout


@pytest.mark.parametrize(
    ('module', 'line', 'broken'),
    [
        ('maps/grid.py', 'import torch', 'Only perception and training import torch'),
        ('planning/planner.py', 'import rclpy', 'The core never imports rclpy'),
        ('report/__init__.py', 'import riskaware_nav.perception', 'perception and training'),
        ('maps/costmap.py', 'import riskaware_nav.planning.planner', 'Layers'),
        ('nodes/planner_node.py', 'import riskaware_nav.cli', 'Layers'),
    ],
)
def test_the_contract_breaks_on_a_forbidden_import(
    tmp_path: Path, module: str, line: str, broken: str
) -> None:
    copy = tmp_path / 'riskaware_nav'
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns('weights', '__pycache__'))
    target = copy / module
    target.write_text(target.read_text() + f'\n{line}\n')
    result = lint_imports(tmp_path)
    assert result.returncode != 0
    assert f'{broken}' in result.stdout.split('Broken contracts')[-1]


def test_the_top_level_holds_only_subpackages_and_entry_files() -> None:
    entries = {p.name for p in PACKAGE.iterdir() if p.name != '__pycache__'}
    folders = {name for name in entries if (PACKAGE / name).is_dir()}
    assert entries - folders == ENTRY_FILES
    for folder in folders:
        assert (PACKAGE / folder / '__init__.py').is_file(), folder


def test_no_module_of_the_package_is_over_500_lines() -> None:
    lengths = {
        str(path.relative_to(REPO)): len(path.read_text().splitlines())
        for path in PACKAGE.rglob('*.py')
    }
    assert {path: n for path, n in lengths.items() if n > MAX_MODULE_LINES} == {}
