"""``riskaware-nav synth-flight``: a synthetic UAV flight over a large world, as a rosbag2 bag."""

from __future__ import annotations

import argparse
from pathlib import Path

from riskaware_nav.cli import image_size
from riskaware_nav.io.bags import STORAGES, BagError
from riskaware_nav.synthesis.flight import (
    POSE_TOPIC,
    TRAJECTORIES,
    WORLD_LABEL_TOPIC,
    freeform,
    lawnmower,
    make_world,
    pinhole,
    write_flight_bag,
)
from riskaware_nav.synthesis.synth import DOMAINS


def _metres(text: str) -> tuple[float, float]:
    """Parse ``WxH`` metres, e.g. ``200x200``."""
    try:
        width, height = (float(v) for v in text.lower().split('x'))
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected WxH in metres, got {text!r}') from None
    return width, height


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Add the ``synth-flight`` options."""
    parser.add_argument('--out', type=Path, required=True, help='bag folder to create')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--domain', choices=DOMAINS, default='aeroscapes')
    parser.add_argument(
        '--world', type=_metres, default=(200.0, 200.0), help='world WxH metres (200x200)'
    )
    parser.add_argument('--resolution', type=float, default=0.1, help='world m/px (0.1)')
    parser.add_argument('--trajectory', choices=TRAJECTORIES, default='lawnmower')
    parser.add_argument('--altitude', type=float, default=60.0, help='camera height, m (60)')
    parser.add_argument('--size', type=image_size, default=(360, 480), help='frame HxW (360x480)')
    parser.add_argument('--fov', type=float, default=70.0, help='horizontal field of view, °')
    parser.add_argument('--spacing', type=float, default=45.0, help='lawnmower leg spacing, m')
    parser.add_argument('--step', type=float, default=25.0, help='lawnmower frame spacing, m')
    parser.add_argument('--pitch', type=float, default=0.0, help='lawnmower camera pitch, °')
    parser.add_argument('--frames', type=int, default=30, help='free-form frame count')
    parser.add_argument('--max-pitch', type=float, default=25.0, help='free-form pitch up to, °')
    parser.add_argument('--margin', type=float, default=30.0, help='keep the UAV this far in, m')
    parser.add_argument('--rate', type=float, default=2.0, help='frames per second (stamps)')
    parser.add_argument('--storage', choices=sorted(STORAGES), default='mcap')


def run(args: argparse.Namespace) -> int:
    """Make the world, fly it, write the bag and say what it holds."""
    if args.rate <= 0:
        msg = f'--rate must be positive, got {args.rate}'
        raise BagError(msg)
    world = make_world(args.seed, args.world, args.resolution, args.domain)
    if args.trajectory == 'lawnmower':
        waypoints = lawnmower(
            world,
            altitude=args.altitude,
            spacing=args.spacing,
            step=args.step,
            margin=args.margin,
            pitch=args.pitch,
        )
    else:
        waypoints = freeform(
            world,
            altitude=args.altitude,
            count=args.frames,
            margin=args.margin,
            seed=args.seed,
            max_pitch=args.max_pitch,
        )
    height, width = args.size
    camera = pinhole(height, width, args.fov)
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
