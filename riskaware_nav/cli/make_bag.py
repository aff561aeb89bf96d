"""``riskaware-nav make-bag``: a rosbag2 bag of images and ground-truth labels."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from riskaware_nav.cli import MAX_IMAGE_SIDE, add_option, image_size
from riskaware_nav.io.bags import (
    CAMERA_INFO_TOPIC,
    IMAGE_TOPIC,
    LABEL_TOPIC,
    STORAGES,
    LabelledImage,
    write_bag,
)
from riskaware_nav.nodes.parameter_spec import Spec, not_empty

if TYPE_CHECKING:
    from collections.abc import Iterator

OPTIONS = {
    spec.name: spec
    for spec in (
        Spec('limit', 'int', None, 'at most this many frames (none: all)', low=1, high=10**9),
        Spec('image_topic', 'str', IMAGE_TOPIC, 'image topic', rule=not_empty),
        Spec('label_topic', 'str', LABEL_TOPIC, 'label topic', rule=not_empty),
        Spec('frame_id', 'str', 'camera', 'header frame_id', rule=not_empty),
        Spec('rate', 'float', 2.0, 'frames per second (stamps)', 'Hz', 1e-3, 1000.0),
        Spec(
            'focal_px',
            'float',
            None,
            f'also write a pinhole CameraInfo on {CAMERA_INFO_TOPIC} (none: no CameraInfo)',
            'pixels',
            1e-3,
            1e6,
        ),
    )
}
"""The options with allowed values."""


def aeroscapes_frames(
    data: Path, split: str, limit: int | None, size: tuple[int, int] | None
) -> Iterator[LabelledImage]:
    """Yield the labelled images of an Aeroscapes-layout folder, resized to ``size`` if given."""
    # Imported here, not at the top: the data module brings torch, which reading bags never needs.
    from riskaware_nav.training.dataset import check_layout, load_sample, read_ids

    check_layout(data)
    for name in read_ids(data, split)[:limit]:
        sample = load_sample(data, name, size)
        yield LabelledImage(sample.image, sample.label)


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Add the ``make-bag`` options."""
    parser.add_argument('--data', type=Path, required=True, help='Aeroscapes-layout folder')
    parser.add_argument('--split', default='val', help='split file in ImageSets/ (default: val)')
    parser.add_argument('--out', type=Path, required=True, help='bag folder to create')
    parser.add_argument('--storage', choices=sorted(STORAGES), default='sqlite3')
    parser.add_argument('--version', type=int, choices=(8, 9), default=9, help='rosbag2 format')
    add_option(parser, OPTIONS['limit'])
    parser.add_argument(
        '--size',
        type=image_size,
        help=f'resize to HxW, each in [1, {MAX_IMAGE_SIDE}] pixels (bilinear images, nearest '
        'labels); default: as stored',
    )
    for name in ('image_topic', 'label_topic', 'frame_id', 'rate', 'focal_px'):
        add_option(parser, OPTIONS[name])


def run(args: argparse.Namespace) -> int:
    """Write the bag and say what it holds."""
    count = write_bag(
        args.out,
        aeroscapes_frames(args.data, args.split, args.limit, args.size),
        storage=args.storage,
        version=args.version,
        image_topic=args.image_topic,
        label_topic=args.label_topic,
        frame_id=args.frame_id,
        period_ns=round(1e9 / args.rate),
        focal_px=args.focal_px,
    )
    print(f'wrote {count} frames to {args.out} ({args.storage})')
    return 0
