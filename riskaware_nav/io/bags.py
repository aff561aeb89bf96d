"""rosbag2 bags of camera images and ground-truth labels: writing, reading, ``make-bag``.

A bag holds ``sensor_msgs/Image`` (rgb8) on :data:`IMAGE_TOPIC` and the ground-truth class
indices as ``sensor_msgs/Image`` (mono8) on :data:`LABEL_TOPIC`, with identical header stamps.
:func:`read_frames` reads any rosbag2 bag (sqlite3 or mcap, metadata versions 4 to 9) with
images in any encoding of :mod:`riskaware_nav.io.images` or ``sensor_msgs/CompressedImage``;
images and labels are paired by header stamp, and every frame comes out, usable or with the
reason it is not.
"""

from __future__ import annotations

import shutil
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer, WriterError
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.stores import ros2_jazzy

from riskaware_nav.io.images import ImageError, decode_compressed, decode_image, encode_image

if TYPE_CHECKING:
    from collections.abc import Iterable, Iterator

    from numpy.typing import NDArray
    from rosbags.interfaces import Connection

__all__ = [
    'CAMERA_INFO_TOPIC',
    'IMAGE_TOPIC',
    'LABEL_TOPIC',
    'BagError',
    'Frame',
    'LabelledImage',
    'camera_info_message',
    'check_bag',
    'image_message',
    'open_bag',
    'read_frames',
    'write_bag',
]

IMAGE_TOPIC = '/uav/camera/image_raw'
LABEL_TOPIC = '/uav/camera/labels'
CAMERA_INFO_TOPIC = '/uav/camera/camera_info'

IMAGE_TYPE = 'sensor_msgs/msg/Image'
COMPRESSED_TYPE = 'sensor_msgs/msg/CompressedImage'
CAMERA_INFO_TYPE = 'sensor_msgs/msg/CameraInfo'

DEFAULT_START_NS = 1_700_000_000 * 10**9
"""Stamp of a written bag's first frame (fixed, so the same data gives the same bag)."""

STORAGES = {'sqlite3': StoragePlugin.SQLITE3, 'mcap': StoragePlugin.MCAP}

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
Time = ros2_jazzy.builtin_interfaces__msg__Time
Header = ros2_jazzy.std_msgs__msg__Header
Image = ros2_jazzy.sensor_msgs__msg__Image
CompressedImage = ros2_jazzy.sensor_msgs__msg__CompressedImage
CameraInfo = ros2_jazzy.sensor_msgs__msg__CameraInfo
RegionOfInterest = ros2_jazzy.sensor_msgs__msg__RegionOfInterest


class BagError(ValueError):
    """A bag that is missing, unreadable or lacks what is asked of it."""


class LabelledImage(NamedTuple):
    """An RGB image (H×W×3 uint8) and its ground-truth class indices (H×W uint8)."""

    image: NDArray[np.uint8]
    labels: NDArray[np.uint8]


@dataclass(frozen=True)
class Frame:
    """One frame of a bag: an image and its labels, or the reason it cannot be used.

    ``index`` counts frames in the order their images appear in the bag (labels without an
    image come last); ``stamp_ns`` is the header stamp, None where the bag lost it.
    ``image`` is RGB (a mono8 camera's grey replicated), ``labels`` the class indices.
    ``skip_reason`` is None exactly when both ``image`` and ``labels`` are usable.
    """

    index: int
    stamp_ns: int | None
    image: NDArray[np.uint8] | None
    labels: NDArray[np.uint8] | None
    skip_reason: str | None


# Writing


def write_bag(
    path: Path,
    frames: Iterable[LabelledImage],
    *,
    storage: str = 'sqlite3',
    version: int = 9,
    image_topic: str = IMAGE_TOPIC,
    label_topic: str = LABEL_TOPIC,
    frame_id: str = 'camera',
    start_ns: int = DEFAULT_START_NS,
    period_ns: int = 500_000_000,
    focal_px: float | None = None,
) -> int:
    """Write labelled images to a new rosbag2 bag at ``path``; return the number of frames.

    Frame k is stamped ``start_ns + k·period_ns`` on both topics. With ``focal_px``, a
    pinhole ``sensor_msgs/CameraInfo`` (principal point at the centre) goes on
    :data:`CAMERA_INFO_TOPIC` with each frame.
    """
    if storage not in STORAGES:
        msg = f'unknown storage {storage!r} (choose from {", ".join(STORAGES)})'
        raise BagError(msg)
    if version not in (8, 9):
        msg = f'rosbag2 format version must be 8 or 9, got {version}'
        raise BagError(msg)
    try:
        writer = Writer(path, version=version, storage_plugin=STORAGES[storage])  # type: ignore[arg-type]
    except WriterError as exc:
        msg = f'cannot write bag {path}: {exc}'
        raise BagError(msg) from None
    count = 0
    try:
        with writer:
            images = writer.add_connection(image_topic, IMAGE_TYPE, typestore=TYPESTORE)
            labels = writer.add_connection(label_topic, IMAGE_TYPE, typestore=TYPESTORE)
            info = None
            if focal_px is not None:
                info = writer.add_connection(
                    CAMERA_INFO_TOPIC, CAMERA_INFO_TYPE, typestore=TYPESTORE
                )
            for count, frame in enumerate(frames, start=1):
                if frame.labels.ndim != 2 or frame.labels.shape != frame.image.shape[:2]:
                    msg = (
                        f'frame {count - 1}: labels {frame.labels.shape} do not fit '
                        f'image {frame.image.shape}'
                    )
                    raise BagError(msg)
                stamp = start_ns + (count - 1) * period_ns
                time = Time(sec=stamp // 10**9, nanosec=stamp % 10**9)
                header = Header(stamp=time, frame_id=frame_id)
                for connection, pixels in ((images, frame.image), (labels, frame.labels)):
                    raw = TYPESTORE.serialize_cdr(image_message(header, pixels), IMAGE_TYPE)
                    writer.write(connection, stamp, raw)
                if info is not None and focal_px is not None:
                    height, width = frame.labels.shape
                    camera = camera_info_message(header, height, width, focal_px)
                    writer.write(info, stamp, TYPESTORE.serialize_cdr(camera, CAMERA_INFO_TYPE))
    except BaseException as exc:
        shutil.rmtree(path, ignore_errors=True)
        if isinstance(exc, (WriterError, ImageError)):
            msg = f'cannot write bag {path}: {exc}'
            raise BagError(msg) from None
        raise
    return count


def image_message(header: Header, pixels: NDArray[np.uint8]) -> Image:
    """A sensor_msgs/Image of an RGB (H×W×3) or mono (H×W) uint8 array."""
    encoding, height, width, step, data = encode_image(pixels)
    return Image(
        header=header,
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=0,
        step=step,
        data=np.frombuffer(data, dtype=np.uint8),
    )


def camera_info_message(header: Header, height: int, width: int, focal_px: float) -> CameraInfo:
    """A pinhole sensor_msgs/CameraInfo: focal length ``focal_px``, the centre principal point."""
    cx, cy = (width - 1) / 2, (height - 1) / 2
    return CameraInfo(
        header=header,
        height=height,
        width=width,
        distortion_model='plumb_bob',
        d=np.zeros(5),
        k=np.array([focal_px, 0, cx, 0, focal_px, cy, 0, 0, 1], dtype=np.float64),
        r=np.eye(3).ravel(),
        p=np.array([focal_px, 0, cx, 0, 0, focal_px, cy, 0, 0, 0, 1, 0], dtype=np.float64),
        binning_x=0,
        binning_y=0,
        roi=RegionOfInterest(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
    )


# Reading


def check_bag(
    path: Path, *, image_topic: str = IMAGE_TOPIC, label_topic: str = LABEL_TOPIC
) -> int:
    """Check that :func:`read_frames` can read the bag; return its number of image messages.

    A bag without image messages is a :class:`BagError`: there would be nothing to evaluate.
    """
    reader = open_bag(path)
    try:
        images, _ = _connections(reader, image_topic, label_topic)
    finally:
        reader.close()
    count = sum(c.msgcount for c in images)
    if count == 0:
        msg = f'bag {path} has no messages on {image_topic}: nothing to evaluate'
        raise BagError(msg)
    return count


def read_frames(
    path: Path, *, image_topic: str = IMAGE_TOPIC, label_topic: str = LABEL_TOPIC
) -> Iterator[Frame]:
    """Open the bag at ``path`` and return an iterator over its frames.

    The bag is checked at once (it exists, it is a readable rosbag2 bag, both topics are there
    with image types): failures raise :class:`BagError`. Then every image message gives one
    frame, paired with the label message of the same header stamp; a frame that cannot be
    used (no label, a label of another size, an undecodable message, a part of the bag that
    cannot be read) is still yielded, with its ``skip_reason``.
    """
    reader = open_bag(path)
    try:
        images, labels = _connections(reader, image_topic, label_topic)
    except BagError:
        reader.close()
        raise
    return _frames(reader, images, labels, label_topic)


def open_bag(path: Path) -> Reader:
    """Open a rosbag2 bag for reading; BagError when it is missing or not a readable bag."""
    if not path.exists():
        msg = f'bag {path} does not exist'
        raise BagError(msg)
    try:
        reader = Reader(path)
        reader.open()
    except (ReaderError, OSError, sqlite3.Error, ValueError, KeyError) as exc:
        msg = f'cannot read bag {path}: it is not a rosbag2 bag, or corrupt or truncated ({exc})'
        raise BagError(msg) from None
    return reader


def _connections(
    reader: Reader, image_topic: str, label_topic: str
) -> tuple[list[Connection], list[Connection]]:
    images, labels = (
        [c for c in reader.connections if c.topic == topic] for topic in (image_topic, label_topic)
    )
    if not images or not labels:
        missing = ' and '.join(
            t for t, c in ((image_topic, images), (label_topic, labels)) if not c
        )
        have = ', '.join(f'{c.topic} ({c.msgtype})' for c in reader.connections) or 'none'
        msg = (
            f'bag {reader.path} lacks {missing}; its topics: {have}. Needed: images '
            f'({IMAGE_TYPE} or {COMPRESSED_TYPE}) on {image_topic} and mono8 labels on '
            f'{label_topic} (other names: --image-topic, --label-topic)'
        )
        raise BagError(msg)
    for connection in images + labels:
        if connection.msgtype not in (IMAGE_TYPE, COMPRESSED_TYPE):
            msg = (
                f'bag {reader.path}: topic {connection.topic} has type {connection.msgtype}, '
                f'expected {IMAGE_TYPE} or {COMPRESSED_TYPE}'
            )
            raise BagError(msg)
    return images, labels


class _Decoded(NamedTuple):
    stamp_ns: int | None
    pixels: NDArray[np.uint8] | None
    error: str | None


def _decode(connection: Connection, raw: bytes) -> _Decoded:
    try:
        message = TYPESTORE.deserialize_cdr(raw, connection.msgtype)
    except Exception as exc:  # any malformed CDR payload
        return _Decoded(None, None, f'undecodable {connection.msgtype} message ({exc})')
    assert isinstance(message, (Image, CompressedImage))
    stamp = message.header.stamp.sec * 10**9 + message.header.stamp.nanosec
    try:
        if isinstance(message, CompressedImage):
            pixels = decode_compressed(message.format, message.data)
        else:
            pixels = decode_image(
                message.encoding, message.height, message.width, message.step, message.data
            )
    except ImageError as exc:
        return _Decoded(stamp, None, str(exc))
    return _Decoded(stamp, pixels, None)


def _messages(reader: Reader, connections: list[Connection]) -> Iterator[_Decoded]:
    """Yield the decoded messages, then one failure per message the storage could not give."""
    expected = sum(c.msgcount for c in connections)
    count = 0
    try:
        for connection, _, raw in reader.messages(connections=connections):
            count += 1
            yield _decode(connection, raw)
    except (ReaderError, OSError, sqlite3.Error, ValueError, KeyError, EOFError) as exc:
        error = f'unreadable: the bag is truncated or corrupt ({exc})'
    else:
        error = 'unreadable: missing from the storage file (the bag is truncated)'
    for _ in range(expected - count):
        yield _Decoded(None, None, error)


def _frames(
    reader: Reader, images: list[Connection], labels: list[Connection], label_topic: str
) -> Iterator[Frame]:
    try:
        yield from _paired(reader, images, labels, label_topic)
    finally:
        reader.close()


def _paired(
    reader: Reader, images: list[Connection], labels: list[Connection], label_topic: str
) -> Iterator[Frame]:
    by_stamp: dict[int, _Decoded] = {}
    label_failure: str | None = None
    for label in _messages(reader, labels):
        if label.stamp_ns is None:
            label_failure = label.error
        else:
            by_stamp.setdefault(label.stamp_ns, label)
    seen: set[int] = set()
    index = 0
    for image in _messages(reader, images):
        yield _pair(index, image, by_stamp, seen, label_failure, label_topic)
        index += 1
    for stamp, label in sorted(by_stamp.items()):
        if stamp not in seen:
            reason = label.error or f'label without an image of the same stamp ({stamp} ns)'
            yield Frame(index, stamp, None, label.pixels, reason)
            index += 1


def _pair(
    index: int,
    image: _Decoded,
    labels: dict[int, _Decoded],
    seen: set[int],
    label_failure: str | None,
    label_topic: str,
) -> Frame:
    stamp = image.stamp_ns
    if stamp is None:
        return Frame(index, None, None, None, f'image: {image.error}')
    if stamp in seen:
        return Frame(index, stamp, None, None, 'image: another image has the same stamp')
    seen.add(stamp)
    if image.error is not None or image.pixels is None:
        return Frame(index, stamp, None, None, f'image: {image.error}')
    rgb = image.pixels if image.pixels.ndim == 3 else np.dstack([image.pixels] * 3)
    label = labels.get(stamp)
    if label is None:
        reason = f'no label on {label_topic} with this stamp'
        return Frame(
            index,
            stamp,
            rgb,
            None,
            reason + (f' ({label_failure})' if label_failure else ''),
        )
    if label.pixels is None:
        return Frame(index, stamp, rgb, None, f'label: {label.error}')
    if label.pixels.ndim != 2:
        return Frame(index, stamp, rgb, None, 'label: colour image, expected mono8 class indices')
    if label.pixels.shape != rgb.shape[:2]:
        size = '×'.join(map(str, label.pixels.shape))
        expected = '×'.join(map(str, rgb.shape[:2]))
        return Frame(index, stamp, rgb, label.pixels, f'label is {size}, image is {expected}')
    return Frame(index, stamp, rgb, label.pixels, None)
