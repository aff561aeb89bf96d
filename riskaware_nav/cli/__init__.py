"""The ``riskaware-nav`` command-line tool: one subcommand per job, each in its own module."""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Any, NamedTuple, NoReturn

from riskaware_nav.nodes.parameter_spec import Spec, check, constraint


class Command(NamedTuple):
    """A subcommand: its module provides ``configure_parser(parser)`` and ``run(args) -> int``."""

    module: str
    help: str
    needs_ros: bool = False
    """The module imports ROS 2 (rclpy, the generated messages): not on a ``pip install``."""


COMMANDS: dict[str, Command] = {
    'synth': Command(
        'riskaware_nav.cli.synth', 'synthetic aerial scenes in the Aeroscapes layout'
    ),
    'train': Command('riskaware_nav.cli.train', 'train a Bayesian SegNet or bootstrap SegNets'),
    'calibrate': Command(
        'riskaware_nav.cli.calibrate', "fit the checkpoints' temperatures on validation frames"
    ),
    'make-bag': Command('riskaware_nav.cli.make_bag', 'write a rosbag2 bag of images and labels'),
    'shift-bag': Command(
        'riskaware_nav.cli.shift_bag', "a bag's scenes through another sensor and light"
    ),
    'evaluate': Command('riskaware_nav.cli.evaluate', 'surprise factor of a bag, in one process'),
    'experiments': Command(
        'riskaware_nav.cli.experiments', "reproduce the paper's results section"
    ),
    'synth-flight': Command(
        'riskaware_nav.cli.synth_flight', 'a synthetic UAV flight over a large world, as a bag'
    ),
    'evaluate-flight': Command(
        'riskaware_nav.cli.evaluate_flight', 'fused-map accuracy and surprise of a flight bag'
    ),
    'flight-experiments': Command(
        'riskaware_nav.cli.flight_experiments', 'the fused-map table over a set of flights'
    ),
    'graph': Command(
        'riskaware_nav.nodes.graph', 'run the three nodes in one process', needs_ros=True
    ),
}


MAX_IMAGE_SIDE = 8192
"""Largest height or width of an ``HxW`` option, in pixels."""


def image_size(text: str) -> tuple[int, int]:
    """Parse an ``HxW`` command-line value such as ``360x480`` (an argparse ``type``)."""
    try:
        h, w = (int(v) for v in text.lower().split('x'))
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected HxW, e.g. 360x480, got {text!r}') from None
    if not (1 <= h <= MAX_IMAGE_SIDE and 1 <= w <= MAX_IMAGE_SIDE):
        msg = f'height and width must be in [1, {MAX_IMAGE_SIDE}] pixels, got {text!r}'
        raise argparse.ArgumentTypeError(msg)
    return h, w


SEED = Spec('seed', 'int', 0, 'seed', low=0, high=2**31 - 1)
"""A ``--seed`` option (each command gives its description)."""
TYPES = {'int': int, 'float': float, 'str': str}
"""The argparse type of a parameter's kind (of an array: of each element)."""


class _Checked(argparse.Action):
    """Store an option's value, or refuse it as its parameter's table does (one line, exit 2)."""

    def __init__(self, *args: Any, spec: Spec, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.spec = spec

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        value = list(values) if isinstance(values, list) else values
        if (reason := check(self.spec, value)) is not None:
            parser.error(reason.replace(self.spec.name, option_string or self.dest, 1))
        setattr(namespace, self.dest, value)


def add_option(
    parser: argparse.ArgumentParser,
    spec: Spec,
    flag: str | None = None,
    *,
    checked: bool = True,
    allowed: str = '',
) -> None:
    """Add the option of a parameter: its type, default, allowed values and unit in the help.

    ``flag`` defaults to the name with dashes for underscores. A given value outside the
    parameter's allowed values is refused with :func:`check`'s reason (unless not ``checked``:
    the caller checks it).
    """
    element = spec.kind.removesuffix('_array')
    array = element != spec.kind
    shown = ' '.join(map(str, spec.default)) if isinstance(spec.default, list) else spec.default
    unit = f', {spec.unit}' if spec.unit else ''
    extra: dict[str, Any] = {'action': _Checked, 'spec': spec} if checked else {}
    parser.add_argument(
        flag or f'--{spec.name.replace("_", "-")}',
        type=TYPES[element],
        nargs=('*' if not spec.default else '+') if array else None,
        default=spec.default,
        metavar=spec.name.upper(),
        help=(
            f'{spec.description}{unit}: {constraint(spec)}{allowed} '
            f'(default: {"none" if shown in ("", None) else shown})'
        ),
        **extra,
    )


class CliError(Exception):
    """An error the CLI reports as one line and exit status 2."""


class _Parser(argparse.ArgumentParser):
    """An argument parser whose refusals are one line (no usage) and exit status 2."""

    def error(self, message: str) -> NoReturn:
        """Print ``prog: error: message`` and exit with status 2."""
        self.exit(2, f'{self.prog}: error: {message}\n')


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog='riskaware-nav', description=__doc__)
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    for name, command in COMMANDS.items():
        sub.add_parser(name, help=command.help, add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand; errors of the library become one line on stderr and exit status 2."""
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in COMMANDS:
        _parser().parse_args(argv)  # prints usage or help and exits
        return 2
    name, rest = argv[0], argv[1:]
    command = COMMANDS[name]
    try:
        module = importlib.import_module(command.module)
    except ModuleNotFoundError as exc:
        if not command.needs_ros:
            raise
        print(
            f'riskaware-nav {name}: error: needs ROS 2 Jazzy ({exc.name} is not installed): '
            'build the package with colcon in a ROS 2 environment (see the README)',
            file=sys.stderr,
        )
        return 2
    parser = _Parser(prog=f'riskaware-nav {name}', description=command.help)
    module.configure_parser(parser)
    try:
        args = parser.parse_args(rest)
    except SystemExit as exc:  # --help (0) or a refused argument (2, its line printed)
        return exc.code if isinstance(exc.code, int) else 2
    try:
        return int(module.run(args))
    except KeyboardInterrupt:
        return 130
    except (CliError, ValueError, OSError) as exc:
        print(f'riskaware-nav {name}: error: {exc}', file=sys.stderr)
        return 2
