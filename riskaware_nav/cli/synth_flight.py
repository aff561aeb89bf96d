"""``riskaware-nav synth-flight``: a synthetic UAV flight over a large world, as a rosbag2 bag."""

from __future__ import annotations

import argparse
from pathlib import Path

from riskaware_nav.cli import MAX_IMAGE_SIDE, SEED, add_option, image_size
from riskaware_nav.io.bags import STORAGES
from riskaware_nav.nodes.parameter_spec import Spec
from riskaware_nav.synthesis.flight import (
    MAX_FLIGHT_FRAMES,
    MAX_WORLD_PIXELS,
    POSE_TOPIC,
    TRAJECTORIES,
    WORLD_LABEL_TOPIC,
    freeform,
    lawnmower,
    make_world,
    pinhole,
    world_geometry,
    write_flight_bag,
)
from riskaware_nav.synthesis.synth import DOMAINS

MAX_WORLD_SIDE = 100_000.0
"""Largest world side, in metres."""
OPTIONS = {
    spec.name: spec
    for spec in (
        SEED._replace(description='seed of the world and the free-form flight'),
        Spec('resolution', 'float', 0.1, 'world ground sample distance', 'm/px', 1e-3, 100.0),
        Spec('altitude', 'float', 60.0, 'camera height', 'm', 0.1, 10_000.0),
        Spec('fov', 'float', 70.0, 'horizontal field of view', 'degrees', 1.0, 179.0),
        Spec('spacing', 'float', 45.0, 'lawnmower leg spacing', 'm', 0.1, MAX_WORLD_SIDE),
        Spec('step', 'float', 25.0, 'lawnmower frame spacing', 'm', 0.1, MAX_WORLD_SIDE),
        Spec('pitch', 'float', 0.0, 'lawnmower camera pitch', 'degrees', -60.0, 60.0),
        Spec('frames', 'int', 30, 'free-form frame count', low=2, high=MAX_FLIGHT_FRAMES),
        Spec('max_pitch', 'float', 25.0, 'free-form pitch up to', 'degrees', 0.0, 60.0),
        Spec('margin', 'float', 30.0, 'keep the UAV this far in', 'm', 0.0, MAX_WORLD_SIDE),
        Spec('rate', 'float', 2.0, 'frames per second (stamps)', 'Hz', 1e-3, 1000.0),
    )
}
"""The numeric options, with their allowed values."""


def _metres(text: str) -> tuple[float, float]:
    """Parse ``WxH`` metres, e.g. ``200x200``, each side in (0, MAX_WORLD_SIDE]."""
    try:
        width, height = (float(v) for v in text.lower().split('x'))
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected WxH in metres, got {text!r}') from None
    if not (0 < width <= MAX_WORLD_SIDE and 0 < height <= MAX_WORLD_SIDE):
        msg = f'each side must be in (0, {MAX_WORLD_SIDE:g}] m, got {text!r}'
        raise argparse.ArgumentTypeError(msg)
    return width, height


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Add the ``synth-flight`` options."""
    parser.add_argument('--out', type=Path, required=True, help='bag folder to create')
    add_option(parser, OPTIONS['seed'])
    parser.add_argument('--domain', choices=DOMAINS, default='aeroscapes')
    parser.add_argument(
        '--world',
        type=_metres,
        default=(200.0, 200.0),
        help=(
            f'world WxH, m: each side in (0, {MAX_WORLD_SIDE:g}], at most {MAX_WORLD_PIXELS} '
            'pixels at --resolution (default 200x200)'
        ),
    )
    add_option(parser, OPTIONS['resolution'])
    parser.add_argument('--trajectory', choices=TRAJECTORIES, default='lawnmower')
    add_option(parser, OPTIONS['altitude'])
    parser.add_argument(
        '--size',
        type=image_size,
        default=(360, 480),
        help=f'frame HxW, each in [1, {MAX_IMAGE_SIDE}] pixels (default 360x480)',
    )
    for name in ('fov', 'spacing', 'step', 'pitch', 'frames', 'max_pitch', 'margin', 'rate'):
        add_option(parser, OPTIONS[name])
    parser.add_argument('--storage', choices=sorted(STORAGES), default='mcap')


def run(args: argparse.Namespace) -> int:
    """Make the world, fly it, write the bag and say what it holds."""
    geometry = world_geometry(args.world, args.resolution)  # every argument checked first
    height, width = args.size
    camera = pinhole(height, width, args.fov)
    if args.trajectory == 'lawnmower':
        waypoints = lawnmower(
            geometry,
            altitude=args.altitude,
            spacing=args.spacing,
            step=args.step,
            margin=args.margin,
            pitch=args.pitch,
        )
    else:
        waypoints = freeform(
            geometry,
            altitude=args.altitude,
            count=args.frames,
            margin=args.margin,
            seed=args.seed,
            max_pitch=args.max_pitch,
        )
    world = make_world(args.seed, args.world, args.resolution, args.domain)
    count = write_flight_bag(
        args.out,
        world,
        camera,
        waypoints,
        seed=args.seed,
        storage=args.storage,
        period_ns=round(1e9 / args.rate),
    )
    g = world.geometry
    print(
        f'wrote {count} frames ({args.trajectory}) over a {g.width * g.resolution:g} × '
        f'{g.height * g.resolution:g} m world to {args.out} ({args.storage}); poses on '
        f'{POSE_TOPIC}, world truth on {WORLD_LABEL_TOPIC}'
    )
    return 0
