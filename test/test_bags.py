"""rosbag2 bags: make-bag, the round trip, every frame accounted for, clear errors."""

from __future__ import annotations

import contextlib
import io
import json
import sqlite3
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import Phase, given, settings
from hypothesis import strategies as st
from rosbags.rosbag2 import Reader, Writer
from rosbags.typesys.stores.ros2_jazzy import builtin_interfaces__msg__Time as Time
from rosbags.typesys.stores.ros2_jazzy import sensor_msgs__msg__CompressedImage as Compressed
from rosbags.typesys.stores.ros2_jazzy import sensor_msgs__msg__Image as Image
from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__Header as Header

from riskaware_nav.cli import main
from riskaware_nav.io.bags import (
    CAMERA_INFO_TOPIC,
    IMAGE_TOPIC,
    LABEL_TOPIC,
    STORAGES,
    TYPESTORE,
    BagError,
    LabelledImage,
    check_bag,
    read_frames,
    write_bag,
)
from test_images import huge_png

REPO = Path(__file__).resolve().parents[1]
FIXTURES = sorted(p for p in (REPO / 'test' / 'fixtures' / 'rosbag2').iterdir())
CLI = ('-c', 'import sys; from riskaware_nav.cli import main; sys.exit(main())')


def cli(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, *CLI, *map(str, args)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )


def labelled(count: int, height: int = 12, width: int = 16) -> list[LabelledImage]:
    rng = np.random.default_rng(7)
    return [
        LabelledImage(
            rng.integers(0, 256, (height, width, 3), dtype=np.uint8),
            rng.integers(0, 12, (height, width), dtype=np.uint8),
        )
        for _ in range(count)
    ]


def header(stamp_ns: int) -> Header:
    return Header(stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id='cam')


def raw_image(stamp_ns: int, pixels: np.ndarray, encoding: str, step_pad: int = 0) -> memoryview:
    height, width = pixels.shape[:2]
    rows = pixels.reshape(height, -1)
    rows = np.pad(rows, ((0, 0), (0, step_pad)))
    message = Image(
        header=header(stamp_ns),
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=0,
        step=rows.shape[1],
        data=rows.ravel(),
    )
    return TYPESTORE.serialize_cdr(message, 'sensor_msgs/msg/Image')


def raw_compressed(stamp_ns: int, fmt: str, data: bytes) -> memoryview:
    message = Compressed(header=header(stamp_ns), format=fmt, data=np.frombuffer(data, np.uint8))
    return TYPESTORE.serialize_cdr(message, 'sensor_msgs/msg/CompressedImage')


def write_raw(
    path: Path, messages: list[tuple[str, str, int, memoryview]], storage: str = 'sqlite3'
) -> Path:
    """Write (topic, msgtype, bag time, payload) messages as they are."""
    with Writer(path, version=9, storage_plugin=STORAGES[storage]) as writer:
        connections = {}
        for topic, msgtype, time_ns, data in messages:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=TYPESTORE)
            writer.write(connections[topic], time_ns, data)
    return path


def aeroscapes_folder(root: Path, frames: list[LabelledImage], split: str = 'val') -> Path:
    for sub in ('JPEGImages', 'SegmentationClass', 'ImageSets'):
        (root / sub).mkdir(parents=True)
    names = [f'{k:06d}' for k in range(len(frames))]
    for name, frame in zip(names, frames, strict=True):
        bgr = cv2.cvtColor(frame.image, cv2.COLOR_RGB2BGR)
        cv2.imwrite(str(root / 'JPEGImages' / f'{name}.jpg'), bgr)
        cv2.imwrite(str(root / 'SegmentationClass' / f'{name}.png'), frame.labels)
    (root / 'ImageSets' / f'{split}.txt').write_text('\n'.join(names) + '\n')
    return root


@pytest.mark.parametrize('storage', sorted(STORAGES))
@pytest.mark.parametrize('version', [8, 9])
def test_written_bag_reads_back_every_frame_exactly(
    tmp_path: Path, storage: str, version: int
) -> None:
    frames = labelled(5)
    bag = tmp_path / 'bag'
    assert write_bag(bag, frames, storage=storage, version=version, focal_px=50.0) == 5
    read = list(read_frames(bag))
    assert [f.index for f in read] == list(range(5))
    assert all(f.skip_reason is None for f in read)
    for original, frame in zip(frames, read, strict=True):
        assert frame.image is not None and frame.labels is not None
        np.testing.assert_array_equal(frame.image, original.image)
        np.testing.assert_array_equal(frame.labels, original.labels)
    stamps = [f.stamp_ns for f in read]
    assert stamps == sorted(set(stamps))
    assert check_bag(bag) == 5
    reader = Reader(bag)
    reader.open()
    topics = reader.topics
    reader.close()
    assert {t: topics[t].msgcount for t in (IMAGE_TOPIC, LABEL_TOPIC, CAMERA_INFO_TOPIC)} == {
        IMAGE_TOPIC: 5,
        LABEL_TOPIC: 5,
        CAMERA_INFO_TOPIC: 5,
    }
    assert f'version: {version}' in (bag / 'metadata.yaml').read_text()


@pytest.mark.parametrize('fixture', FIXTURES, ids=lambda p: p.name)
def test_real_rosbag2_fixtures_without_images_give_a_clear_error(fixture: Path) -> None:
    with pytest.raises(BagError, match=f'lacks {IMAGE_TOPIC} and {LABEL_TOPIC}; its topics: '):
        read_frames(fixture)


def test_the_error_lists_the_topics_the_bag_has() -> None:
    talker = next(p for p in FIXTURES if p.name == 'sqlite3_talker')
    with pytest.raises(BagError, match=r'/topic \(std_msgs/msg/String\)'):
        read_frames(talker)


def test_image_topics_can_be_renamed_and_compressed_images_are_decoded(tmp_path: Path) -> None:
    rgb = np.zeros((8, 10, 3), np.uint8)
    rgb[:, 5:] = (200, 40, 10)
    labels = np.arange(80, dtype=np.uint8).reshape(8, 10) % 12
    png = cv2.imencode('.png', cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))[1].tobytes()
    jpeg = cv2.imencode('.jpg', cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))[1].tobytes()
    compressed = 'sensor_msgs/msg/CompressedImage'
    bag = write_raw(
        tmp_path / 'bag',
        [
            ('/cam/compressed', compressed, 1, raw_compressed(1, 'png', png)),
            (
                '/cam/compressed',
                compressed,
                2,
                raw_compressed(2, 'rgb8; jpeg compressed bgr8', jpeg),
            ),
            ('/gt', 'sensor_msgs/msg/Image', 1, raw_image(1, labels, 'mono8')),
            ('/gt', 'sensor_msgs/msg/Image', 2, raw_image(2, labels, 'mono8')),
        ],
        storage='mcap',
    )
    first, second = read_frames(bag, image_topic='/cam/compressed', label_topic='/gt')
    assert first.skip_reason is None and second.skip_reason is None
    np.testing.assert_array_equal(first.image, rgb)
    np.testing.assert_allclose(second.image[:, 8:].mean(axis=(0, 1)), (200, 40, 10), atol=15)
    np.testing.assert_array_equal(second.labels, labels)


@pytest.mark.parametrize('encoding', ['rgb8', 'bgr8', 'rgba8', 'bgra8', 'mono8'])
def test_every_image_encoding_reads_as_rgb(tmp_path: Path, encoding: str) -> None:
    rgb = np.random.default_rng(1).integers(0, 256, (6, 9, 3), dtype=np.uint8)
    pixels = {
        'rgb8': rgb,
        'bgr8': rgb[..., ::-1],
        'rgba8': np.dstack([rgb, np.full((6, 9), 255, np.uint8)]),
        'bgra8': np.dstack([rgb[..., ::-1], np.zeros((6, 9), np.uint8)]),
        'mono8': rgb[..., 0],
    }[encoding]
    labels = np.ones((6, 9), np.uint8)
    bag = write_raw(
        tmp_path / 'bag',
        [
            (IMAGE_TOPIC, 'sensor_msgs/msg/Image', 5, raw_image(5, pixels, encoding, step_pad=3)),
            (LABEL_TOPIC, 'sensor_msgs/msg/Image', 5, raw_image(5, labels, 'mono8')),
        ],
    )
    (frame,) = read_frames(bag)
    assert frame.skip_reason is None
    np.testing.assert_array_equal(frame.image, rgb[..., [0, 0, 0]] if encoding == 'mono8' else rgb)


def test_every_frame_is_accounted_for_with_the_reason_it_is_skipped(tmp_path: Path) -> None:
    image = np.zeros((4, 6, 3), np.uint8)
    labels = np.zeros((4, 6), np.uint8)
    img, lbl = 'sensor_msgs/msg/Image', 'sensor_msgs/msg/Image'
    bag = write_raw(
        tmp_path / 'bag',
        [
            (IMAGE_TOPIC, img, 10, raw_image(10, image, 'rgb8')),  # good
            (LABEL_TOPIC, lbl, 10, raw_image(10, labels, 'mono8')),
            (IMAGE_TOPIC, img, 20, raw_image(20, image, 'rgb8')),  # no label
            (IMAGE_TOPIC, img, 30, raw_image(30, image, 'rgb8')),  # label of the wrong size
            (LABEL_TOPIC, lbl, 30, raw_image(30, labels[:3], 'mono8')),
            (IMAGE_TOPIC, img, 40, raw_image(40, image, 'yuv422')),  # unsupported encoding
            (LABEL_TOPIC, lbl, 40, raw_image(40, labels, 'mono8')),
            (IMAGE_TOPIC, img, 50, raw_image(50, image, 'rgb8')),  # colour label
            (LABEL_TOPIC, lbl, 50, raw_image(50, image, 'rgb8')),
            (IMAGE_TOPIC, img, 55, raw_image(10, image, 'rgb8')),  # a second image, same stamp
            (LABEL_TOPIC, lbl, 60, raw_image(60, labels, 'mono8')),  # label without image
            (IMAGE_TOPIC, img, 70, memoryview(b'\x00\x01\x00\x00garbage')),  # not CDR Image
        ],
    )
    frames = list(read_frames(bag))
    assert [(f.index, f.stamp_ns) for f in frames] == [
        (0, 10),
        (1, 20),
        (2, 30),
        (3, 40),
        (4, 50),
        (5, 10),
        (6, None),
        (7, 60),
    ]
    reasons = [f.skip_reason for f in frames]
    assert reasons[0] is None
    assert reasons[1] == f'no label on {LABEL_TOPIC} with this stamp'
    assert reasons[2] == 'label is 3×6, image is 4×6'
    assert reasons[3] is not None and "unsupported image encoding 'yuv422'" in reasons[3]
    assert reasons[4] == 'label: colour image, expected mono8 class indices'
    assert reasons[5] == 'image: another image has the same stamp'
    assert reasons[6] is not None and 'undecodable sensor_msgs/msg/Image message' in reasons[6]
    assert reasons[7] == 'label without an image of the same stamp (60 ns)'


def test_messages_missing_from_the_storage_are_reported_not_dropped(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    write_bag(bag, labelled(4))
    with sqlite3.connect(bag / 'bag.db3') as db:  # cut the recording short: last two frames
        last = db.execute('SELECT MAX(timestamp) FROM messages').fetchone()[0]
        db.execute('DELETE FROM messages WHERE timestamp >= ?', (last - 500_000_000,))
    frames = list(read_frames(bag))
    assert len(frames) == 4
    assert [f.skip_reason is None for f in frames] == [True, True, False, False]
    assert all('missing from the storage file' in str(f.skip_reason) for f in frames[2:])


@pytest.mark.parametrize('storage', sorted(STORAGES))
def test_a_truncated_bag_is_a_clear_error(tmp_path: Path, storage: str) -> None:
    bag = tmp_path / 'bag'
    write_bag(bag, labelled(3), storage=storage)
    (data,) = (p for p in bag.iterdir() if p.name != 'metadata.yaml')
    data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    with pytest.raises(BagError, match='corrupt or truncated'):
        list(read_frames(bag))


def test_a_missing_bag_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(BagError, match='does not exist'):
        read_frames(tmp_path / 'nothing')


def test_write_bag_refuses_an_existing_path_and_leaves_nothing_on_failure(tmp_path: Path) -> None:
    (tmp_path / 'exists').mkdir()
    with pytest.raises(BagError, match='exists already'):
        write_bag(tmp_path / 'exists', labelled(1))
    bad = [LabelledImage(np.zeros((4, 4, 3), np.uint8), np.zeros((3, 4), np.uint8))]
    with pytest.raises(BagError, match='do not fit'):
        write_bag(tmp_path / 'bad', bad)
    assert not (tmp_path / 'bad').exists()


def test_make_bag_writes_an_aeroscapes_folder_as_a_bag(tmp_path: Path) -> None:
    frames = labelled(3, 10, 14)
    data = aeroscapes_folder(tmp_path / 'data', frames)
    bag = tmp_path / 'bag'
    result = cli('make-bag', '--data', data, '--out', bag, '--storage', 'mcap', '--limit', '2')
    assert result.returncode == 0, result.stderr
    read = list(read_frames(bag))
    assert len(read) == 2
    small = tmp_path / 'small'
    result = cli('make-bag', '--data', data, '--out', small, '--size', '5x7')
    assert result.returncode == 0, result.stderr
    assert [f.labels.shape for f in read_frames(small)] == [(5, 7)] * 3
    for k, (original, frame) in enumerate(zip(frames, read, strict=False)):
        np.testing.assert_array_equal(frame.labels, original.labels)
        jpeg = cv2.imread(str(data / 'JPEGImages' / f'{k:06d}.jpg'))
        np.testing.assert_array_equal(frame.image, cv2.cvtColor(jpeg, cv2.COLOR_BGR2RGB))


def test_make_bag_errors_are_one_line_and_exit_status_2(tmp_path: Path) -> None:
    result = cli('make-bag', '--data', tmp_path / 'none', '--out', tmp_path / 'bag')
    assert result.returncode == 2
    assert 'Traceback' not in result.stderr
    assert result.stderr.count('\n') == 1
    assert 'not an Aeroscapes-layout data set' in result.stderr
    assert not (tmp_path / 'bag').exists()


def test_evaluate_skips_a_frame_whose_header_claims_a_huge_image(tmp_path: Path) -> None:
    image, labels = np.zeros((4, 6, 3), np.uint8), np.zeros((4, 6), np.uint8)
    img, cmp = 'sensor_msgs/msg/Image', 'sensor_msgs/msg/CompressedImage'
    bag = write_raw(
        tmp_path / 'bag',
        [
            (IMAGE_TOPIC, img, 10, raw_image(10, image, 'rgb8')),
            (LABEL_TOPIC, img, 10, raw_image(10, labels, 'mono8')),
            (
                IMAGE_TOPIC + '/compressed',
                cmp,
                20,
                raw_compressed(20, 'png', huge_png(60000, 60000)),
            ),
            (LABEL_TOPIC, img, 20, raw_image(20, labels, 'mono8')),
        ],
    )
    frames = list(read_frames(bag, image_topic=IMAGE_TOPIC + '/compressed'))
    assert (
        frames[0].skip_reason is not None and 'more than max_image_pixels' in frames[0].skip_reason
    )
    run = cli(
        'evaluate',
        bag,
        '--out',
        tmp_path / 'out',
        '--methods',
        'ground_truth',
        '--image-topic',
        IMAGE_TOPIC + '/compressed',
    )
    assert run.returncode == 0 and 'Traceback' not in run.stderr, run.stderr
    report = (tmp_path / 'out' / 'report.md').read_text()
    assert '60000×60000 = 3600000000 pixels, more than max_image_pixels' in report


def test_evaluate_refuses_a_bag_without_messages(tmp_path: Path) -> None:
    with Writer(tmp_path / 'empty', version=9, storage_plugin=STORAGES['sqlite3']) as writer:
        for topic in (IMAGE_TOPIC, LABEL_TOPIC):
            writer.add_connection(topic, 'sensor_msgs/msg/Image', typestore=TYPESTORE)
    run = cli(
        'evaluate', tmp_path / 'empty', '--out', tmp_path / 'out', '--methods', 'ground_truth'
    )
    assert run.returncode == 2 and run.stdout == '', run
    assert run.stderr.strip().count('\n') == 0 and 'has no messages on' in run.stderr, run.stderr


@settings(
    max_examples=15, deadline=None, derandomize=True, phases=[Phase.explicit, Phase.generate]
)
@given(
    encoding=st.sampled_from(['rgb8', 'mono8', 'bgra8', 'yuv422', '']),
    height=st.integers(0, 2**32 - 1),
    width=st.integers(0, 2**32 - 1),
    step=st.integers(0, 2**32 - 1),
    data=st.binary(max_size=48),
    compressed=st.binary(max_size=48),
    fmt=st.sampled_from(['png', 'jpeg', 'tiff']),
)
def test_fuzz_evaluate_on_bad_bag_contents(
    encoding: str, height: int, width: int, step: int, data: bytes, compressed: bytes, fmt: str
) -> None:
    """Every frame is evaluated or skipped with its reason (exit 0), or one line and exit 2."""
    image, labels = np.zeros((4, 6, 3), np.uint8), np.zeros((4, 6), np.uint8)
    odd = Image(
        header=header(20),
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=0,
        step=step,
        data=np.frombuffer(data, np.uint8),
    )
    img, cmp = 'sensor_msgs/msg/Image', 'sensor_msgs/msg/CompressedImage'
    with tempfile.TemporaryDirectory() as folder:
        bag = write_raw(
            Path(folder) / 'bag',
            [
                (IMAGE_TOPIC, img, 10, raw_image(10, image, 'rgb8')),
                (LABEL_TOPIC, img, 10, raw_image(10, labels, 'mono8')),
                (IMAGE_TOPIC, img, 20, TYPESTORE.serialize_cdr(odd, img)),
                (LABEL_TOPIC, img, 20, raw_image(20, labels, 'mono8')),
                (IMAGE_TOPIC, cmp, 30, raw_compressed(30, fmt, compressed)),
                (LABEL_TOPIC, img, 30, raw_image(30, labels, 'mono8')),
            ],
        )
        stderr = io.StringIO()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(stderr):
            status = main(
                ['evaluate', str(bag), '--out', f'{folder}/out', '--methods', 'ground_truth']
            )
        assert status in (0, 2), stderr.getvalue()
        if status == 2:
            assert stderr.getvalue().count('\n') == 1
            return
        report = json.loads((Path(folder) / 'out' / 'report.json').read_text())
        frames = report['frames']
        assert (
            frames['total'] >= 3
            and frames['evaluated'] + len(frames['skipped']) == frames['total']
        )
