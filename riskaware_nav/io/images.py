"""Image message payloads ⇄ numpy arrays, shared by the bag reader and the ROS nodes.

The functions take the fields of ``sensor_msgs/Image`` and ``sensor_msgs/CompressedImage``
(not the message objects), so rosbags messages and rclpy messages both convert the same way.
Colour images come back as H×W×3 uint8 RGB, ``mono8`` as H×W uint8.
"""

from __future__ import annotations

import zlib
from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    from array import array
    from typing import TypeAlias

    from numpy.typing import NDArray

    ImageData: TypeAlias = bytes | bytearray | memoryview | array[int] | NDArray[np.uint8]
    """A message's ``data`` field: bytes (rclpy), ``array.array`` or a numpy array (rosbags)."""

__all__ = [
    'ENCODINGS',
    'MAX_IMAGE_PIXELS',
    'ImageError',
    'compressed_size',
    'decode_compressed',
    'decode_image',
    'encode_image',
]

ENCODINGS: dict[str, int] = {
    'rgb8': 3,
    'bgr8': 3,
    'rgba8': 4,
    'bgra8': 4,
    'mono8': 1,
    '8UC1': 1,
}
"""Supported ``sensor_msgs/Image`` encodings and their channel counts (8 bits each)."""

_TO_RGB: dict[str, int] = {
    'bgr8': cv2.COLOR_BGR2RGB,
    'rgba8': cv2.COLOR_RGBA2RGB,
    'bgra8': cv2.COLOR_BGRA2RGB,
}


MAX_IMAGE_PIXELS = 4096 * 4096
"""Default bound on an image's width × height, checked before any pixel is decoded."""

_PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
"""JPEG start-of-frame markers (SOF0-SOF15 less DHT, JPG and DAC), which hold the size."""
_JPEG_NO_LENGTH = frozenset({0x01, *range(0xD0, 0xD8)})
"""JPEG markers without a length field (TEM, RST0-RST7), which libjpeg steps over."""
_JPEG_SKIPPED = frozenset({0xC4, 0xCC, 0xDB, 0xDD, 0xDC, 0xFE, *range(0xE0, 0xF0)})
"""JPEG segments before the scan that libjpeg skips by their length (DHT, DAC, DQT, DRI, DNL,
COM, APP0-APP15): a frame header inside one of them is not the frame's."""


class ImageError(ValueError):
    """An image payload that cannot be decoded."""


def _check_pixels(what: str, height: int, width: int, max_pixels: int) -> None:
    if height * width > max_pixels:
        msg = (
            f'{what} is {width}×{height} = {height * width} pixels, more than '
            f'max_image_pixels = {max_pixels}'
        )
        raise ImageError(msg)


def compressed_size(data: bytes | memoryview) -> tuple[int, int]:
    """(height, width) from a PNG or JPEG header, without decoding any pixel.

    The header is read as libpng and libjpeg read it: a header that they could read
    differently (a PNG whose first chunk is not a sound IHDR; a JPEG with an unknown marker,
    a segment that runs past the data, a second frame header or none before the scan) is
    refused.
    """
    view = memoryview(data).cast('B')
    if bytes(view[:8]) == _PNG_SIGNATURE:
        return _png_size(view)
    if bytes(view[:2]) != b'\xff\xd8':
        msg = 'compressed image is neither PNG nor JPEG (no signature)'
        raise ImageError(msg)
    return _jpeg_size(view)


def _png_size(view: memoryview) -> tuple[int, int]:
    """(height, width) of the IHDR chunk, which must come first, 13 bytes, with its CRC."""
    if len(view) < 33 or bytes(view[8:16]) != b'\x00\x00\x00\x0dIHDR':
        msg = 'PNG header is truncated or its first chunk is not a 13-byte IHDR'
        raise ImageError(msg)
    if zlib.crc32(view[12:29]) != int.from_bytes(view[29:33], 'big'):
        msg = 'PNG header is corrupt (IHDR CRC mismatch)'
        raise ImageError(msg)
    return int.from_bytes(view[20:24], 'big'), int.from_bytes(view[16:20], 'big')


def _jpeg_size(view: memoryview) -> tuple[int, int]:
    """(height, width) of a JPEG's one frame header before its first scan, as libjpeg reads."""
    size: tuple[int, int] | None = None
    at = 2
    while True:
        if at + 2 > len(view):
            msg = 'compressed image is corrupt or truncated: its JPEG header ends before a scan'
            raise ImageError(msg)
        if view[at] != 0xFF:
            msg = f'JPEG header is corrupt (no marker at byte {at})'
            raise ImageError(msg)
        marker = view[at + 1]
        if marker == 0xFF:  # fill byte
            at += 1
            continue
        if marker in _JPEG_NO_LENGTH:
            at += 2
            continue
        if marker == 0xDA:  # start of scan: the frame is known by now
            break
        if marker not in _JPEG_SOF and marker not in _JPEG_SKIPPED:
            msg = f'JPEG header is corrupt (marker 0xFF{marker:02X} at byte {at})'
            raise ImageError(msg)
        length = int.from_bytes(view[at + 2 : at + 4], 'big')
        if at + 4 > len(view) or length < 2 or at + 2 + length > len(view):
            msg = f'JPEG header is corrupt or truncated (segment 0xFF{marker:02X} at byte {at})'
            raise ImageError(msg)
        if marker in _JPEG_SOF:
            if size is not None:
                msg = f'JPEG header is corrupt (a second frame header at byte {at})'
                raise ImageError(msg)
            if length < 8:
                msg = f'JPEG header is corrupt (a {length}-byte frame header at byte {at})'
                raise ImageError(msg)
            size = (
                int.from_bytes(view[at + 5 : at + 7], 'big'),
                int.from_bytes(view[at + 7 : at + 9], 'big'),
            )
        at += 2 + length
    if size is None:
        msg = (
            'compressed image is corrupt: its JPEG header has no frame size (SOF) before the scan'
        )
        raise ImageError(msg)
    return size


def decode_image(
    encoding: str,
    height: int,
    width: int,
    step: int,
    data: ImageData,
    *,
    max_pixels: int = MAX_IMAGE_PIXELS,
) -> NDArray[np.uint8]:
    """Decode a ``sensor_msgs/Image`` payload to RGB (H×W×3) or mono (H×W) uint8.

    Rows may be padded (``step`` ≥ width × channels); the padding is dropped. An image of more
    than ``max_pixels`` pixels is refused.
    """
    channels = ENCODINGS.get(encoding)
    if channels is None:
        msg = f'unsupported image encoding {encoding!r} (supported: {", ".join(ENCODINGS)})'
        raise ImageError(msg)
    if height <= 0 or width <= 0:
        msg = f'image has zero size ({height}×{width})'
        raise ImageError(msg)
    _check_pixels('image', height, width, max_pixels)
    if step < width * channels:
        msg = f'image step {step} is less than width × channels = {width * channels}'
        raise ImageError(msg)
    buffer = np.frombuffer(data, dtype=np.uint8)
    if buffer.size != step * height:
        msg = (
            f'image data has {buffer.size} bytes, expected step × height = '
            f'{step} × {height} = {step * height}'
        )
        raise ImageError(msg)
    pixels = buffer.reshape(height, step)[:, : width * channels]
    if channels == 1:
        return pixels.reshape(height, width).copy()
    pixels = pixels.reshape(height, width, channels)
    if encoding == 'rgb8':
        return pixels.copy()
    return np.asarray(cv2.cvtColor(pixels, _TO_RGB[encoding]), dtype=np.uint8)


def decode_compressed(
    format: str, data: ImageData, *, max_pixels: int = MAX_IMAGE_PIXELS
) -> NDArray[np.uint8]:
    """Decode a ``sensor_msgs/CompressedImage`` (jpeg or png) to RGB (H×W×3) or mono (H×W).

    ``format`` is the message's field: ``jpeg``, ``png`` or image_transport's longer form
    such as ``rgb8; jpeg compressed bgr8``. The size is read from the PNG/JPEG header first:
    an image of more than ``max_pixels`` pixels is refused before anything is decoded.
    """
    kind = format.lower()
    if not any(name in kind for name in ('jpeg', 'jpg', 'png')):
        msg = f'unsupported compressed image format {format!r} (supported: jpeg, png)'
        raise ImageError(msg)
    buffer = np.frombuffer(data, dtype=np.uint8)
    if buffer.size == 0:
        msg = f'compressed image ({format}) has no data'
        raise ImageError(msg)
    height, width = compressed_size(buffer.data)
    if height <= 0 or width <= 0:
        msg = f'compressed image ({format}) has zero size ({height}×{width})'
        raise ImageError(msg)
    _check_pixels(f'compressed image ({format})', height, width, max_pixels)
    try:
        pixels = cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:  # the decoder's own refusal, e.g. of its pixel limit
        msg = f'compressed image ({format}, {buffer.size} bytes) is refused by the decoder: '
        raise ImageError(msg + str(exc.err)) from None
    if pixels is None:
        msg = f'compressed image ({format}, {buffer.size} bytes) is corrupt or truncated'
        raise ImageError(msg)
    if pixels.shape[:2] != (height, width):
        msg = (
            f'compressed image ({format}) decodes to {pixels.shape[1]}×{pixels.shape[0]}, '
            f'not the {width}×{height} of its header'
        )
        raise ImageError(msg)
    if pixels.dtype != np.uint8:
        msg = f'compressed image ({format}) has {pixels.dtype} pixels, expected 8-bit'
        raise ImageError(msg)
    if pixels.ndim == 2:
        return np.asarray(pixels)
    code = cv2.COLOR_BGR2RGB if pixels.shape[2] == 3 else cv2.COLOR_BGRA2RGB
    return np.asarray(cv2.cvtColor(pixels, code), dtype=np.uint8)


def encode_image(pixels: NDArray[np.uint8]) -> tuple[str, int, int, int, bytes]:
    """Encode RGB (H×W×3) or mono (H×W) uint8 as ``(encoding, height, width, step, data)``.

    The encoding is ``rgb8`` or ``mono8``; rows are not padded.
    """
    if pixels.dtype != np.uint8 or pixels.ndim not in (2, 3) or 0 in pixels.shape:
        msg = f'expected a non-empty H×W or H×W×3 uint8 array, got {pixels.dtype} {pixels.shape}'
        raise ImageError(msg)
    if pixels.ndim == 3 and pixels.shape[2] != 3:
        msg = f'expected 3 colour channels, got {pixels.shape[2]}'
        raise ImageError(msg)
    height, width = pixels.shape[:2]
    encoding = 'mono8' if pixels.ndim == 2 else 'rgb8'
    step = width * ENCODINGS[encoding]
    return encoding, height, width, step, np.ascontiguousarray(pixels).tobytes()
