"""Interleaved A/B of the node graph: a git revision against the working tree, or another one.

Builds each revision in a temporary git worktree beside this one (its own colcon build, this
checkout's .venv), then runs each side's own ``bench/bench_graph.py`` in turns — A B, B A, A B, …
(the order alternates so that a drift of the machine's load falls on both sides alike), the
same frames, the same machine, the same minutes — and prints, per setting, both sides' medians
over the rounds and the paired difference B − A of image → plan and of the node's inference,
with a 95 % t interval over the rounds. Each side's bench is its own revision's, so revisions
from before and after a change of layout compare; only the table bench_graph prints must be
the same. ``--methods`` picks the settings (a side whose bench_graph has no such option runs
all of them, and the others are left out of the table). Where a side's bench_graph also times
``Segmenter.segment`` in its own process, the table gives that side's node inference over it
(median over rounds of each round's median ratio).

Run: scripts/with_env.sh python bench/bench_ab.py REV_A [--b REV_B] [--rounds 6] [--frames 20]
     [--methods deterministic dropout bootstrap] [--keep]
"""

from __future__ import annotations

import argparse
import math
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ROW = re.compile(
    r'^(?P<setting>\S+(?: [TK]=\d+)?)\s+(?P<map>[\d.]+)\s+(?P<plan>[\d.]+)\s+(?P<inference>[\d.]+)'
    r'(?:.*%\s+(?P<segment>[\d.]+)\s+(?P<ratio>[\d.]+))?'
)
T_975 = {1: 12.71, 2: 4.30, 3: 3.18, 4: 2.78, 5: 2.57, 6: 2.45, 7: 2.36, 8: 2.31, 9: 2.26}
"""Student's t, 97.5 % quantile, by degrees of freedom (10 and more: 2.23 down to 1.96)."""


Figures = tuple[float, float, float]
"""One run's medians of a setting: image → plan ms, inference ms, inference / segment (or NaN)."""
Runs = dict[str, list[dict[str, Figures]]]
"""Each side's bench results, round by round, by setting."""


def worktree(revision: str, parent: Path) -> Path:
    """A built checkout of ``revision`` under ``parent``, sharing this checkout's venv."""
    folder = parent / re.sub(r'[^A-Za-z0-9_.-]', '_', revision)
    subprocess.run(
        ['git', 'worktree', 'add', '--detach', str(folder), revision], cwd=ROOT, check=True
    )
    (folder / '.venv').symlink_to(ROOT / '.venv')
    subprocess.run(['scripts/build.sh'], cwd=folder, check=True, stdout=subprocess.DEVNULL)
    return folder


def run_bench(tree: Path, frames: int, methods: list[str]) -> dict[str, Figures]:
    """The figures of the ``methods``' settings, from ``tree``'s own bench_graph."""
    command = ['scripts/with_env.sh', 'python', 'bench/bench_graph.py', '--frames', str(frames)]
    if '--methods' in (tree / 'bench' / 'bench_graph.py').read_text():
        command += ['--methods', *methods]
    result = subprocess.run(
        command,
        cwd=tree,
        env=own_environment(),
        capture_output=True,
        text=True,
        timeout=1800,
    )
    if result.returncode != 0:
        raise RuntimeError(f'bench_graph failed in {tree}:\n{result.stdout}{result.stderr}')
    rows = (ROW.match(line) for line in result.stdout.splitlines())
    return {
        m['setting']: (float(m['plan']), float(m['inference']), float(m['ratio'] or 'nan'))
        for m in rows
        if m and m['setting'].split()[0] in methods
    }


def own_environment() -> dict[str, str]:
    """This process's environment without this checkout's colcon install, for a tree's own."""
    dropped = ('AMENT_', 'COLCON_', 'CMAKE_PREFIX_PATH', 'PYTHONPATH', 'FASTRTPS_DEFAULT_PROFILES')
    env = {k: v for k, v in os.environ.items() if not k.startswith(dropped)}
    for key in ('PATH', 'LD_LIBRARY_PATH'):  # the ROS wheels' own library folder stays
        paths = env.get(key, '').split(os.pathsep)
        env[key] = os.pathsep.join(p for p in paths if str(ROOT / 'install') not in p)
    return env


def interval(differences: list[float]) -> tuple[float, float, float]:
    """Mean and 95 % t interval of paired differences."""
    mean = statistics.fmean(differences)
    if len(differences) < 2:
        return mean, math.nan, math.nan
    dof = len(differences) - 1
    half = T_975.get(dof, 1.96 + 2.7 / dof) * statistics.stdev(differences)
    half /= math.sqrt(len(differences))
    return mean, mean - half, mean + half


def main() -> int:
    """Build both sides, run the rounds and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('a', help='git revision of side A')
    parser.add_argument('--b', help='git revision of side B (default: this working tree)')
    parser.add_argument('--rounds', type=int, default=6, help='runs of each side')
    parser.add_argument('--frames', type=int, default=20, help='frames per setting and run')
    parser.add_argument(
        '--methods',
        nargs='+',
        choices=('deterministic', 'dropout', 'bootstrap'),
        default=['deterministic', 'dropout', 'bootstrap'],
    )
    parser.add_argument('--keep', action='store_true', help='keep the worktrees')
    args = parser.parse_args()
    if args.rounds < 2 or args.frames < 1:
        parser.error('need --rounds ≥ 2 and --frames ≥ 1')
    parent = Path(tempfile.mkdtemp(prefix='bench_ab-', dir=ROOT.parent))
    made: list[Path] = []
    try:
        made.append(worktree(args.a, parent))
        if args.b:
            made.append(worktree(args.b, parent))
        sides = {'A': made[0], 'B': made[1] if args.b else ROOT}
        runs: Runs = {'A': [], 'B': []}
        for k in range(args.rounds):
            for side in ('A', 'B') if k % 2 == 0 else ('B', 'A'):
                runs[side].append(run_bench(sides[side], args.frames, args.methods))
                load = os.getloadavg()[0]
                print(f'round {k + 1} {side}: {runs[side][-1]} (load {load:.2f})', flush=True)
        report(args, runs)
    finally:
        for folder in made if not args.keep else []:
            subprocess.run(['git', 'worktree', 'remove', '--force', str(folder)], cwd=ROOT)
        if not args.keep:
            shutil.rmtree(parent, ignore_errors=True)
    return 0


def report(args: argparse.Namespace, runs: Runs) -> None:
    """Per setting: each side's median over rounds and the paired difference B − A."""
    print(f'\nA = {args.a}, B = {args.b or "working tree"}; {args.rounds} rounds of each side')
    print(f'{"setting":<16}{"figure":<12}{"A":>8}{"B":>8}{"B − A [95% CI]":>28}   (ms)')
    for setting in runs['A'][0]:
        for index, figure in enumerate(('image→plan', 'inference')):
            a = [run[setting][index] for run in runs['A']]
            b = [run[setting][index] for run in runs['B']]
            mean, low, high = interval([y - x for x, y in zip(a, b, strict=True)])
            print(
                f'{setting:<16}{figure:<12}{statistics.median(a):>8.1f}'
                f'{statistics.median(b):>8.1f}{mean:>+10.1f} [{low:+.1f}, {high:+.1f}]'
            )
        ratios = {side: [run[setting][2] for run in runs[side]] for side in runs}
        if not all(math.isnan(r) for side in ratios.values() for r in side):
            a_ratio, b_ratio = (statistics.median(ratios[side]) for side in ('A', 'B'))
            spread = {side: f'{min(r):.2f}–{max(r):.2f}' for side, r in ratios.items()}
            print(
                f'{setting:<16}{"node/segment":<12}{a_ratio:>8.2f}{b_ratio:>8.2f}'
                f'   (rounds: A {spread["A"]}, B {spread["B"]})'
            )


if __name__ == '__main__':
    sys.exit(main())
