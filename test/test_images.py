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


def segment(marker: int, payload: bytes) -> bytes:
    """A JPEG segment: the marker, its length and its payload."""
    return struct.pack('>BBH', 0xFF, marker, len(payload) + 2) + payload


def sof0(height: int, width: int) -> bytes:
    """A one-component baseline frame header (SOF0) of that size."""
    return segment(0xC0, struct.pack('>BHHB3B', 8, height, width, 1, 1, 0x11, 0))


def lying_jpeg(height: int, width: int) -> bytes:
    """A real 8×8 JPEG whose frame header says ``width × height``.

    Before it: a TEM marker (which has no length) and an APP1 segment that holds a fake 16×16
    frame header.
    """
    real = cv2.imencode('.jpg', np.full((8, 8), 128, np.uint8))[1].tobytes()
    at = real.index(b'\xff\xc0')
    patched = real[: at + 5] + struct.pack('>HH', height, width) + real[at + 9 :]
    return b'\xff\xd8\xff\x01' + segment(0xE1, b'Exif\0\0' + sof0(16, 16)) + patched[2:]


def test_a_jpeg_is_sized_by_the_frame_header_libjpeg_reads() -> None:
    assert compressed_size(lying_jpeg(100, 100)) == (100, 100)
    with pytest.raises(ImageError, match='100×100 = 10000 pixels, more than max_image_pixels'):
        decode_compressed('jpeg', lying_jpeg(100, 100), max_pixels=2500)
    with pytest.raises(ImageError, match='60000×60000 = 3600000000 pixels, more than max_image'):
        decode_compressed('jpeg', lying_jpeg(60000, 60000))
    with pytest.raises(ImageError, match='16000×16000 = 256000000 pixels, more than max_image'):
        decode_compressed('jpeg', lying_jpeg(16000, 16000))
    assert decode_compressed('jpeg', lying_jpeg(8, 8), max_pixels=64).shape == (8, 8)


@pytest.mark.parametrize(
    ('data', 'match'),
    [
        (b'\xff\xd8' + sof0(8, 8) + sof0(9000, 9000) + b'\xff\xda', 'a second frame header'),
        (b'\xff\xd8' + segment(0xE1, sof0(8, 8)) + b'\xff\xda', r'no frame size \(SOF\)'),
        (b'\xff\xd8' + segment(0xF3, b'') + sof0(8, 8), 'marker 0xFFF3 at byte 2'),
        (b'\xff\xd8' + sof0(8, 8)[:-3], 'segment 0xFFC0 at byte 2'),
        (b'\xff\xd8' + segment(0xC0, b'\x08\x00\x08'), 'a 5-byte frame header'),
        (b'\xff\xd8' + sof0(8, 8), 'ends before a scan'),
    ],
)
def test_a_jpeg_header_libjpeg_could_read_otherwise_is_refused(data: bytes, match: str) -> None:
    with pytest.raises(ImageError, match=match):
        compressed_size(data)


def test_a_png_header_must_be_a_sound_first_ihdr() -> None:
    png = huge_png(5, 7)
    assert compressed_size(png) == (7, 5)
    with pytest.raises(ImageError, match='IHDR CRC mismatch'):
        compressed_size(png[:29] + bytes(4) + png[33:])
    text = struct.pack('>I', 2) + b'tEXt' + b'ab' + struct.pack('>I', zlib.crc32(b'tEXtab'))
    with pytest.raises(ImageError, match='first chunk is not a 13-byte IHDR'):
        compressed_size(png[:8] + text + png[8:])
    with pytest.raises(ImageError, match='first chunk is not a 13-byte IHDR'):
        compressed_size(png[:24])
