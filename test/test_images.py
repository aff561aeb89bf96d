"""Image payloads ⇄ arrays: every encoding, padded rows, and the clear errors."""

from __future__ import annotations

import struct
import zlib

import cv2
import numpy as np
import pytest

from riskaware_nav.io.images import (
    ImageError,
    compressed_size,
    decode_compressed,
    decode_image,
    encode_image,
)

RGB = np.random.default_rng(3).integers(0, 256, (5, 7, 3), dtype=np.uint8)


def test_encode_then_decode_gives_the_same_pixels() -> None:
    for pixels in (RGB, RGB[..., 1].copy()):
        assert np.array_equal(decode_image(*encode_image(pixels)), pixels)


def test_padded_rows_are_cropped() -> None:
    padded = np.pad(RGB.reshape(5, 21), ((0, 0), (0, 3)))
    assert np.array_equal(decode_image('rgb8', 5, 7, 24, padded.tobytes()), RGB)


def test_bgra_becomes_rgb() -> None:
    bgra = np.dstack([RGB[..., ::-1], np.full((5, 7), 9, np.uint8)])
    assert np.array_equal(decode_image('bgra8', 5, 7, 28, bgra.tobytes()), RGB)


@pytest.mark.parametrize(
    ('args', 'match'),
    [
        (('yuv422', 5, 7, 14, bytes(70)), "unsupported image encoding 'yuv422'"),
        (('rgb8', 0, 7, 21, b''), r'zero size \(0×7\)'),
        (('rgb8', 5, 7, 21, bytes(100)), r'100 bytes, expected step × height = 21 × 5 = 105'),
        (('rgb8', 5, 7, 20, bytes(100)), 'step 20 is less than width × channels = 21'),
    ],
)
def test_bad_raw_images_are_clear_errors(
    args: tuple[str, int, int, int, bytes], match: str
) -> None:
    with pytest.raises(ImageError, match=match):
        decode_image(*args)


def test_compressed_png_and_jpeg_decode_to_rgb_and_mono() -> None:
    png = cv2.imencode('.png', cv2.cvtColor(RGB, cv2.COLOR_RGB2BGR))[1].tobytes()
    assert np.array_equal(decode_compressed('png', png), RGB)
    mono = cv2.imencode('.png', RGB[..., 0])[1].tobytes()
    assert np.array_equal(decode_compressed('mono8; png compressed', mono), RGB[..., 0])
    jpeg = cv2.imencode('.jpg', np.full((8, 8, 3), 128, np.uint8))[1].tobytes()
    assert decode_compressed('jpeg', jpeg).shape == (8, 8, 3)


def test_bad_compressed_images_are_clear_errors() -> None:
    jpeg = cv2.imencode('.jpg', RGB)[1].tobytes()
    with pytest.raises(ImageError, match='corrupt or truncated'):
        decode_compressed('jpeg', jpeg[:20])
    with pytest.raises(ImageError, match="unsupported compressed image format 'tiff'"):
        decode_compressed('tiff', jpeg)
    with pytest.raises(ImageError, match='no data'):
        decode_compressed('png', b'')
    deep = cv2.imencode('.png', np.zeros((4, 4), np.uint16))[1].tobytes()
    with pytest.raises(ImageError, match='uint16 pixels, expected 8-bit'):
        decode_compressed('png', deep)


def test_encode_rejects_what_no_encoding_holds() -> None:
    with pytest.raises(ImageError, match='uint8 array'):
        encode_image(np.zeros((4, 4), np.float32))
    with pytest.raises(ImageError, match='3 colour channels'):
        encode_image(np.zeros((4, 4, 4), np.uint8))


def huge_png(width: int, height: int) -> bytes:
    """A PNG whose header claims ``width × height`` (a few bytes on the wire)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = struct.pack('>I', zlib.crc32(kind + data))
        return struct.pack('>I', len(data)) + kind + data + crc

    ihdr = struct.pack('>IIBBBBB', width, height, 8, 0, 0, 0, 0)
    return b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', ihdr) + chunk(b'IDAT', zlib.compress(b'\0'))


@pytest.mark.parametrize('ext', ['.png', '.jpg'])
def test_the_size_is_read_from_the_header(ext: str) -> None:
    data = cv2.imencode(ext, np.zeros((37, 53, 3), np.uint8))[1].tobytes()
    assert compressed_size(data) == (37, 53)


def test_a_huge_header_is_refused_before_decoding() -> None:
    with pytest.raises(ImageError, match='60000×60000 = 3600000000 pixels, more than max_image'):
        decode_compressed('png', huge_png(60000, 60000))
    jpeg = cv2.imencode('.jpg', RGB)[1].tobytes()
    with pytest.raises(ImageError, match='7×5 = 35 pixels, more than max_image_pixels = 34'):
        decode_compressed('jpeg', jpeg, max_pixels=34)
    assert decode_compressed('jpeg', jpeg, max_pixels=35).shape == (5, 7, 3)
    with pytest.raises(ImageError, match='image is 7×5 = 35 pixels, more than max_image'):
        decode_image('rgb8', 5, 7, 21, RGB.tobytes(), max_pixels=34)
    with pytest.raises(ImageError, match='neither PNG nor JPEG'):
        decode_compressed('png', b'GIF89a' + bytes(30))
    with pytest.raises(ImageError, match='zero size'):
        decode_compressed('png', huge_png(0, 5))
