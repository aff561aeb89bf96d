"""Every ``riskaware-nav`` subcommand refuses a bad argument in one line, exit 2, before work."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

CODE = 'import sys; from riskaware_nav.cli import main; sys.exit(main())'

BAD = [
    # synth-flight: the red team's allocations and divisions, and each bound
    (
        'synth-flight',
        ['--resolution', '0'],
        '--resolution must be a finite number in [0.001, 100]',
    ),
    ('synth-flight', ['--resolution', '1e-6'], '--resolution must be a finite number in'),
    ('synth-flight', ['--resolution', 'nan'], '--resolution must be a finite number in'),
    (
        'synth-flight',
        ['--resolution', '0.001'],
        'must be at least 32 × 32 and at most 100000000 px',
    ),
    ('synth-flight', ['--size', '100000x100000'], 'height and width must be in [1, 8192] pixels'),
    ('synth-flight', ['--world', '0x200'], 'each side must be in (0, 100000] m'),
    ('synth-flight', ['--world', 'nanx200'], 'each side must be in (0, 100000] m'),
    ('synth-flight', ['--spacing', '0.1', '--step', '0.1'], 'frames, at most 10000'),
    (
        'synth-flight',
        ['--altitude', 'inf'],
        '--altitude must be a finite number in [0.1, 10000] m',
    ),
    ('synth-flight', ['--fov', '180'], '--fov must be a finite number in [1, 179] degrees'),
    ('synth-flight', ['--pitch', '-90'], '--pitch must be a finite number in [-60, 60] degrees'),
    ('synth-flight', ['--margin', '150'], 'leaves no room to fly in the world'),
    ('synth-flight', ['--frames', '1', '--trajectory', 'freeform'], '--frames must be an integer'),
    ('synth-flight', ['--rate', '0'], '--rate must be a finite number in [0.001, 1000] Hz'),
    ('synth-flight', ['--seed', '-1'], '--seed must be an integer in [0, 2147483647]'),
    # train
    ('train', ['--device', 'cuda:7'], '--device cuda:7: '),
    ('train', ['--encoder-weights', '{tmp}/notes.txt'], 'notes.txt: not a torch file'),
    ('train', ['--device', 'gpu'], '--device: must be auto, cpu, cuda or cuda:N'),
    ('train', ['--epochs', '0'], '--epochs must be an integer in [1, 100000]'),
    ('train', ['--batch-size', '0'], '--batch-size must be an integer in [1, 4096]'),
    ('train', ['--lr', 'nan'], '--lr must be a finite number in'),
    ('train', ['--width', '0'], '--width must be a finite number in'),
    ('train', ['--dropout', '1.5'], '--dropout must be a finite number in [0, 0.95]'),
    ('train', ['--bootstrap', '-1'], '--bootstrap must be an integer in [0, 50]'),
    ('train', ['--workers', '-1'], '--workers must be an integer in [0, 256]'),
    ('train', ['--threads', '0'], '--threads must be an integer in [1, 1024]'),
    ('train', ['--input-size', '0x480'], 'height and width must be in [1, 8192] pixels'),
    # evaluate-flight, whose options mirror the nodes' parameters
    ('evaluate-flight', ['--risk-weight', 'nan'], '--risk-weight must be a finite number in [0,'),
    ('evaluate-flight', ['--risk-weight', '-1'], '--risk-weight must be a finite number in [0,'),
    ('evaluate-flight', ['--samples', '0'], '--samples must be an integer in [1, 100], got 0'),
    ('evaluate-flight', ['--bootstraps', '0'], '--bootstraps must be an integer in [1, 50]'),
    ('evaluate-flight', ['--pairs', '0'], '--pairs must be an integer in [1, 1000], got 0'),
    ('evaluate-flight', ['--max-range', '-5'], '--max-range must be a finite number in [0.001,'),
    ('evaluate-flight', ['--device', 'tpu'], '--device: must be auto, cpu, cuda or cuda:N'),
    # the others
    ('evaluate', ['--device', 'gpu'], '--device: must be auto, cpu, cuda or cuda:N'),
    ('evaluate', ['--risk-weights', 'nan'], '--risk-weights must be a list, each a finite number'),
    ('experiments', ['--pairs', '0'], '--pairs must be an integer in [1, 1000], got 0'),
    ('make-bag', ['--rate', '0'], '--rate must be a finite number in [0.001, 1000] Hz'),
    ('make-bag', ['--limit', '0'], '--limit must be an integer in [1, 1000000000]'),
    ('make-bag', ['--focal-px', 'nan'], '--focal-px must be a finite number in'),
    ('make-bag', ['--frame-id', ''], '--frame-id: must not be empty'),
    ('shift-bag', ['--seed', '-1'], '--seed must be an integer in [0, 2147483647]'),
    ('synth', ['--count', '0'], 'count must be at least 1'),
    ('synth', ['--count', '2000000'], '--count: must be at most 1000000, got 2000000'),
    ('synth', ['--val-fraction', '2'], '--val-fraction must be a finite number in [0, 1]'),
    ('synth', ['--size', '100000x100000'], 'height and width must be in [1, 8192] pixels'),
    ('synth', ['--count', 'many'], "argument --count: invalid int value: 'many'"),
]


def _required(command: str, tmp_path: Path) -> list[str]:
    """The required arguments of ``command`` (the folders need not exist: nothing is read)."""
    out = ['--out', str(tmp_path / 'out')]
    if command == 'train':
        return ['--data', str(tmp_path / 'data'), *out]
    if command == 'make-bag':
        return ['--data', str(tmp_path / 'data'), *out]
    if command in ('evaluate-flight', 'evaluate', 'shift-bag'):
        return [str(tmp_path / 'bag'), *out]
    return out


@pytest.mark.parametrize(
    ('command', 'arguments', 'message'),
    BAD,
    ids=[f'{c} {" ".join(a)}' for c, a, _ in BAD],
)
def test_a_bad_argument_is_one_line_and_exit_status_2_before_any_work(
    tmp_path: Path, command: str, arguments: list[str], message: str
) -> None:
    (tmp_path / 'notes.txt').write_text('hello world\n')  # a text file given as weights
    arguments = [a.format(tmp=tmp_path) for a in arguments]
    result = subprocess.run(
        [sys.executable, '-c', CODE, command, *_required(command, tmp_path), *arguments],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2, result.stderr
    assert result.stderr.count('\n') == 1 and 'Traceback' not in result.stderr, result.stderr
    assert result.stderr.startswith(f'riskaware-nav {command}: error: '), result.stderr
    assert message in result.stderr, result.stderr
    assert not (tmp_path / 'out').exists()


def test_the_help_gives_each_bound_in_its_unit() -> None:
    result = subprocess.run(
        [sys.executable, '-c', CODE, 'synth-flight', '--help'],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    text = ' '.join(result.stdout.split())
    assert 'a finite number in [0.001, 100] m/px (default: 0.1)' in text
    assert 'at most 100000000 pixels at --resolution' in text
