"""``riskaware-nav make-bag``: a rosbag2 bag of images and ground-truth labels."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from riskaware_nav.cli import image_size
from riskaware_nav.io.bags import (
    CAMERA_INFO_TOPIC,
    IMAGE_TOPIC,
    LABEL_TOPIC,
    STORAGES,
    BagError,
    LabelledImage,
    write_bag,
)

if TYPE_CHECKING:
    from collections.abc import Iterator


def _aeroscapes(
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
    parser.add_argument('--limit', type=int, help='at most this many frames')
    parser.add_argument(
        '--size',
        type=image_size,
        help='resize to HxW (bilinear images, nearest labels); default: as stored',
    )
    parser.add_argument('--image-topic', default=IMAGE_TOPIC)
    parser.add_argument('--label-topic', default=LABEL_TOPIC)
    parser.add_argument('--frame-id', default='camera', help='header frame_id')
    parser.add_argument('--rate', type=float, default=2.0, help='frames per second (stamps)')
    parser.add_argument(
        '--focal-px', type=float, help=f'also write a pinhole CameraInfo on {CAMERA_INFO_TOPIC}'
    )


def run(args: argparse.Namespace) -> int:
    """Write the bag and say what it holds."""
    if args.rate <= 0:
        msg = f'--rate must be positive, got {args.rate}'
        raise BagError(msg)
    count = write_bag(
        args.out,
        _aeroscapes(args.data, args.split, args.limit, args.size),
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
