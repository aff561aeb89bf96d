"""The ``riskaware-nav`` command-line tool: one subcommand per job, each in its own module."""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import NamedTuple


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
    'graph': Command(
        'riskaware_nav.nodes.graph', 'run the three nodes in one process', needs_ros=True
    ),
}


def image_size(text: str) -> tuple[int, int]:
    """Parse a positive ``HxW`` command-line value such as ``360x480`` (an argparse ``type``)."""
    try:
        h, w = (int(v) for v in text.lower().split('x'))
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected HxW, e.g. 360x480, got {text!r}') from None
    if h < 1 or w < 1:
        raise argparse.ArgumentTypeError(f'size must be positive, got {text!r}')
    return h, w


class CliError(Exception):
    """An error the CLI reports as one line and exit status 2."""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='riskaware-nav', description=__doc__)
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
    parser = argparse.ArgumentParser(prog=f'riskaware-nav {name}', description=command.help)
    module.configure_parser(parser)
    args = parser.parse_args(rest)
    try:
        return int(module.run(args))
    except KeyboardInterrupt:
        return 130
    except (CliError, ValueError, OSError) as exc:
        print(f'riskaware-nav {name}: error: {exc}', file=sys.stderr)
        return 2
