"""Interleaved A/B of the node graph: a git revision against the working tree, or another one.

Builds each revision in a temporary git worktree beside this one (its own colcon build, this
checkout's .venv), then runs each side's own ``bench/bench_graph.py`` in turns — A B, B A, A B, …
(the order alternates so that a drift of the machine's load falls on both sides alike), the
same frames, the same machine, the same minutes — and prints, per setting, both sides' medians
over the rounds and the paired difference B − A of image → plan, of the node's inference, of
the rest (image → plan − inference − A*) and of the rest's share (%, the others ms), with a 95 %
t interval over the rounds. Each side's bench is its own revision's, so revisions
from before and after a change of layout compare; only the table bench_graph prints must be
the same. ``--methods`` picks the settings (a side whose bench_graph has no such option runs
all of them, and the others are left out of the table). Where a side's bench_graph also times
``Segmenter.segment`` in its own process, the table gives that side's node inference over it
(median over rounds of each round's median ratio).

REV ``.`` is this working tree (B's default). ``--a-args`` and ``--b-args`` add options to A's
and B's bench_graph: ``bench_ab.py . --b-args=--one-process`` compares separate processes with
one (the same tree).

``--also REV ...`` adds revisions C, D, … to the turns (each round in the order A B C …, the
next one reversed). ``--slow-above MS`` then reports, instead of the paired table, how many of
each side's node processes were in the slow mode of issue 26 (a run whose median deterministic
inference is over MS ms), with every run's inference: the mode is chosen per process, so a
count of processes is what separates revisions, not their medians. ``--boost NICE`` writes NICE
into ``/proc/PID/autogroup`` of this process and of every process under it while it runs (each
node is a session of its own, so without it each gets one session's share of the CPUs whatever
the other sessions' load; needs root), the same for every side.

Run: scripts/with_env.sh python bench/bench_ab.py REV_A [--b REV_B] [--rounds 6] [--frames 20]
     [--methods deterministic dropout bootstrap] [--also REV ...] [--slow-above MS]
     [--boost NICE] [--a-args ARGS] [--b-args ARGS] [--keep] [--trees DIR]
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
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ROW = re.compile(
    r'^(?P<setting>\S+(?: [TK]=\d+)?)\s+(?P<map>[\d.]+)\s+(?P<plan>[\d.]+)\s+(?P<inference>[\d.]+)'
    r'\s+(?P<astar>[\d.]+)\s+(?P<rest>[\d.]+)\s+\d+%\s+(?P<share>\d+)%'
    r'(?:\s+(?P<segment>[\d.]+)\s+(?P<ratio>[\d.]+))?'
)
ATTEMPTS = 3
"""Runs of a side's bench before giving up (an older bench_graph could miss a map: KeyError)."""
T_975 = {1: 12.71, 2: 4.30, 3: 3.18, 4: 2.78, 5: 2.57, 6: 2.45, 7: 2.36, 8: 2.31, 9: 2.26}
"""Student's t, 97.5 % quantile, by degrees of freedom (10 and more: 2.23 down to 1.96)."""


Figures = tuple[float, float, float, float, float]
"""One run's medians of a setting: image → plan ms, inference ms, inference / segment (or NaN),
rest ms and rest share %."""
Runs = dict[str, list[dict[str, Figures]]]
"""Each side's bench results, round by round, by setting."""


def worktree(revision: str, parent: Path) -> Path:
    """A built checkout of ``revision`` under ``parent``, sharing this checkout's venv."""
    folder = parent / re.sub(r'[^A-Za-z0-9_.-]', '_', revision)
    if (folder / 'install').is_dir():  # built by an earlier run with --keep
        return folder
    subprocess.run(
        ['git', 'worktree', 'add', '--detach', str(folder), revision], cwd=ROOT, check=True
    )
    (folder / '.venv').symlink_to(ROOT / '.venv')
    subprocess.run(['scripts/build.sh'], cwd=folder, check=True, stdout=subprocess.DEVNULL)
    return folder


def run_bench(tree: Path, frames: int, methods: list[str], extra: list[str]) -> dict[str, Figures]:
    """The figures of the ``methods``' settings, from ``tree``'s own bench_graph (+ ``extra``)."""
    command = ['scripts/with_env.sh', 'python', 'bench/bench_graph.py', '--frames', str(frames)]
    command += extra
    if '--methods' in (tree / 'bench' / 'bench_graph.py').read_text():
        command += ['--methods', *methods]
    for attempt in range(1, ATTEMPTS + 1):
        result = subprocess.run(
            command,
            cwd=tree,
            env=own_environment(),
            capture_output=True,
            text=True,
            timeout=1800,
        )
        if result.returncode == 0:
            break
        last = (result.stderr.strip().splitlines() or ['no output'])[-1]
        print(f'bench_graph failed in {tree} (attempt {attempt}): {last}', flush=True)
    else:
        raise RuntimeError(f'bench_graph failed in {tree}:\n{result.stdout}{result.stderr}')
    rows = (ROW.match(line) for line in result.stdout.splitlines())
    return {
        m['setting']: (
            float(m['plan']),
            float(m['inference']),
            float(m['ratio'] or 'nan'),
            float(m['rest']),
            float(m['share']),
        )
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


def boost(nice: int, stop: threading.Event) -> None:
    """Until ``stop``: ``nice`` into the autogroup of this process and of every one under it."""
    while not stop.wait(0.1):
        parents: dict[int, int] = {}
        for stat in Path('/proc').glob('[0-9]*/stat'):
            try:  # the parent is the second field after the command's closing parenthesis
                parents[int(stat.parent.name)] = int(stat.read_text().rsplit(')', 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
        mine = {os.getpid()}
        while grown := {p for p, parent in parents.items() if parent in mine} - mine:
            mine |= grown
        for pid in mine:
            try:
                Path(f'/proc/{pid}/autogroup').write_text(str(nice))
            except OSError:
                continue  # ended meanwhile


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
    parser.add_argument('--also', nargs='+', default=[], help='revisions C, D, … in the turns')
    parser.add_argument('--slow-above', type=float, help='count runs over this inference (ms)')
    parser.add_argument('--boost', type=int, help='autogroup nice of the bench (-20..19)')
    parser.add_argument('--a-args', default='', help="more of A's bench_graph options")
    parser.add_argument('--b-args', default='', help="more of B's bench_graph options")
    parser.add_argument('--keep', action='store_true', help='keep the worktrees')
    parser.add_argument(
        '--trees', type=Path, help='folder of kept worktrees to reuse (implies --keep)'
    )
    args = parser.parse_args()
    if args.rounds < 2 or args.frames < 1:
        parser.error('need --rounds ≥ 2 and --frames ≥ 1')
    if args.slow_above is not None and 'deterministic' not in args.methods:
        parser.error('--slow-above classifies the deterministic setting: keep it in --methods')
    args.keep = args.keep or args.trees is not None
    parent = args.trees or Path(tempfile.mkdtemp(prefix='bench_ab-', dir=ROOT.parent))
    parent.mkdir(exist_ok=True)
    made: list[Path] = []
    stop = threading.Event()
    if args.boost is not None:
        threading.Thread(target=boost, args=(args.boost, stop), daemon=True).start()
    try:
        for revision in [args.a, *([args.b] if args.b else []), *args.also]:
            made.append(ROOT if revision == '.' else worktree(revision, parent))
        trees = [made[0], made[1] if args.b else ROOT, *made[2 if args.b else 1 :]]
        sides = {chr(ord('A') + k): tree for k, tree in enumerate(trees)}
        extra = {side: [] for side in sides} | {'A': args.a_args.split(), 'B': args.b_args.split()}
        runs: Runs = {side: [] for side in sides}
        for k in range(args.rounds):
            for side in list(sides) if k % 2 == 0 else list(reversed(sides)):
                began = time.monotonic()
                runs[side].append(run_bench(sides[side], args.frames, args.methods, extra[side]))
                took, load = time.monotonic() - began, os.getloadavg()[0]
                print(f'round {k + 1} {side}: {runs[side][-1]} ({took:.0f} s, load {load:.2f})')
        if args.slow_above is None:
            report(args, runs)
        else:
            report_slow(args, runs)
    finally:
        stop.set()
        for folder in [tree for tree in made if tree != ROOT] if not args.keep else []:
            subprocess.run(['git', 'worktree', 'remove', '--force', str(folder)], cwd=ROOT)
        if not args.keep:
            shutil.rmtree(parent, ignore_errors=True)
    return 0


def report(args: argparse.Namespace, runs: Runs) -> None:
    """Per setting: each side's median over rounds and the paired difference B − A."""
    print(f'\nA = {args.a}, B = {args.b or "working tree"}; {args.rounds} rounds of each side')
    print(f'{"setting":<16}{"figure":<12}{"A":>8}{"B":>8}{"B − A [95% CI]":>28}   (ms)')
    for setting in runs['A'][0]:
        for index, figure in ((0, 'image→plan'), (1, 'inference'), (3, 'rest'), (4, 'rest %')):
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


def report_slow(args: argparse.Namespace, runs: Runs) -> None:
    """Per side: its revision, how many runs were in the slow mode, and every run's inference."""
    revisions = [args.a, args.b or 'working tree', *args.also]
    print(f'\nslow mode: deterministic node inference > {args.slow_above:g} ms (median of a run)')
    print(f'{"side":<6}{"revision":<14}{"slow":>6}{"runs":>6}   inference per run (ms)')
    for (side, side_runs), revision in zip(runs.items(), revisions, strict=True):
        inference = [run['deterministic'][1] for run in side_runs]
        slow = sum(ms > args.slow_above for ms in inference)
        listed = ' '.join(f'{ms:.1f}' for ms in inference)
        print(f'{side:<6}{revision:<14}{slow:>6}{len(inference):>6}   {listed}')


if __name__ == '__main__':
    sys.exit(main())
