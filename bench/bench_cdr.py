"""The nodes' CDR writers and readers (rosbags' type store) against the hand-written ones.

For each message at the graph's sizes (RiskCostMap, CompactRiskCostMap and OccupancyGrid at
360×480 and 120×160, a 360×480 rgb8 Image, a 600-pose Path), times writing and reading with the
hand-written numpy code of ``--baseline`` (riskaware_nav/nodes/cdr.py at that git revision) and
with today's riskaware_nav.nodes.cdr (rosbags, but the Path writer), and prints the medians and
the difference; for the Path also rosbags' writer, which today's does not use. Both sides must
give the same bytes and the same fields; the bench stops if they do not.

The process pins glibc's allocator as every node does (riskaware_nav.nodes.allocator);
``--default-malloc`` leaves glibc's defaults, under which the main thread's heap is trimmed
after each 2.2 MB message and refaulted on the next. ``--on-thread`` times on a second thread,
as the segmentation node's publisher threads write.

Run: scripts/with_env.sh python bench/bench_cdr.py [--repeats 200] [--baseline 7fade39]
     [--on-thread] [--default-malloc]
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from rosbags.typesys.stores import ros2_jazzy as bags
from std_msgs.msg import Header

from riskaware_nav.maps.grid import MapGeometry, path_poses
from riskaware_nav.nodes import cdr
from riskaware_nav.nodes.allocator import keep_freed_memory
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, DEFAULT_CLASS_COSTS

ROOT = Path(__file__).resolve().parent.parent


def handwritten(revision: str) -> ModuleType:
    """riskaware_nav/nodes/cdr.py as it was at ``revision``, imported under another name."""
    source = subprocess.run(
        ['git', 'show', f'{revision}:riskaware_nav/nodes/cdr.py'],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    with tempfile.NamedTemporaryFile('w', suffix='.py', delete=False) as file:
        file.write(source)
    spec = importlib.util.spec_from_file_location('handwritten_cdr', file.name)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    Path(file.name).unlink()
    return module


def median_ms(function: Callable[[], Any], repeats: int) -> float:
    """Median wall time of one call, in ms (after one warm-up call)."""
    function()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1000


def costmap_fields(shape: tuple[int, int]) -> dict[str, Any]:
    """A segmentation frame's cost map arguments (random layers, the shipped classes)."""
    rng = np.random.default_rng(0)
    uncertainty = rng.random(shape, dtype=np.float32)
    return {
        'method': 'dropout',
        'measure': 'cost_std',
        'num_samples': 5,
        'risk_weight': 8.0,
        'uncertainty': uncertainty,
        'labels': rng.integers(0, len(AEROSCAPES_CLASSES), size=shape).astype(np.uint8),
        'class_names': AEROSCAPES_CLASSES,
        'class_costs': DEFAULT_CLASS_COSTS,
        'inference_ms': 25.0,
    }


def bags_header(header: Header) -> bags.std_msgs__msg__Header:
    """The rosbags twin of an rclpy Header."""
    stamp = bags.builtin_interfaces__msg__Time(sec=header.stamp.sec, nanosec=header.stamp.nanosec)
    return bags.std_msgs__msg__Header(stamp=stamp, frame_id=header.frame_id)


def serialize(message: object, typename: str) -> bytes:
    """``message`` in CDR by rosbags, as the bytes Publisher.publish takes."""
    return bytes(cdr.TYPESTORE.serialize_cdr(message, typename, little_endian=True))


def bags_path(header: Header, geometry: MapGeometry, path: np.ndarray) -> bytes:
    """:func:`riskaware_nav.nodes.cdr.path_cdr` by rosbags."""
    head = bags_header(header)
    poses = [
        bags.geometry_msgs__msg__PoseStamped(
            header=head,
            pose=bags.geometry_msgs__msg__Pose(
                position=bags.geometry_msgs__msg__Point(x=x, y=y, z=z),
                orientation=bags.geometry_msgs__msg__Quaternion(x=qx, y=qy, z=qz, w=qw),
            ),
        )
        for x, y, z, qx, qy, qz, qw in path_poses(geometry, path).tolist()
    ]
    return serialize(bags.nav_msgs__msg__Path(header=head, poses=poses), 'nav_msgs/msg/Path')


Case = tuple[str, Callable[[], bytes] | None, Callable[[], bytes], Any]


def cases(old: ModuleType) -> list[Case]:
    """(name, hand-written writer or None, rosbags writer, (old reader, new reader) or None)."""
    header = Header(frame_id='map')
    header.stamp.sec, header.stamp.nanosec = 1_797_000_123, 456_789
    rows: list[Case] = []
    for shape in [(360, 480), (120, 160)]:
        geometry = MapGeometry(*shape, resolution=0.1, origin_x=-24.0, origin_y=-18.0)
        fields = costmap_fields(shape)
        cost = fields['uncertainty'] * 8 + 1
        size = f'{shape[0]}×{shape[1]}'
        full = dict(fields, class_cost=fields['uncertainty'] + 1, cost=cost)
        compact = dict(fields, compression='zlib')
        values = np.minimum(cost * 10, 100).astype(np.int8)
        rows += [
            (
                f'RiskCostMap {size}',
                lambda g=geometry, f=full: old.risk_costmap_cdr(header, g, **f),
                lambda g=geometry, f=full: cdr.risk_costmap_cdr(header, g, **f),
                (old.read_risk_costmap, cdr.read_risk_costmap),
            ),
            (
                f'CompactRiskCostMap {size}',
                lambda g=geometry, f=compact: old.compact_risk_costmap_cdr(header, g, **f),
                lambda g=geometry, f=compact: cdr.compact_risk_costmap_cdr(header, g, **f),
                (old.read_compact_risk_costmap, cdr.read_compact_risk_costmap),
            ),
            (
                f'OccupancyGrid {size}',
                lambda g=geometry, v=values: old.occupancy_grid_cdr(header, g, v),
                lambda g=geometry, v=values: cdr.occupancy_grid_cdr(header, g, v),
                None,  # the graph's nodes never read one raw
            ),
        ]
    pixels = np.random.default_rng(1).integers(0, 256, size=(360, 480, 3), dtype=np.uint8)
    image = bags.sensor_msgs__msg__Image(
        header=bags_header(header),
        height=360,
        width=480,
        encoding='rgb8',
        is_bigendian=0,
        step=480 * 3,
        data=pixels.reshape(-1),
    )
    rows.append(
        (
            'Image 360×480 rgb8',
            None,  # the nodes never write a raw image
            lambda: serialize(image, cdr.IMAGE),
            (old.read_image, cdr.read_image),
        )
    )
    geometry = MapGeometry(360, 480, resolution=0.1, origin_x=-24.0, origin_y=-18.0)
    path = np.stack([np.arange(600) // 2, np.arange(600) * 4 // 5], axis=1).astype(np.int64)
    rows.append(
        (
            'Path 600 poses, rosbags (not used)',
            lambda: old.path_cdr(header, geometry, path),
            lambda: bags_path(header, geometry, path),
            None,
        )
    )
    rows.append(
        (
            'Path 600 poses',
            lambda: old.path_cdr(header, geometry, path),
            lambda: cdr.path_cdr(header, geometry, path),
            None,  # the nodes never read one raw
        )
    )
    return rows


def same_fields(a: tuple[Any, ...], b: tuple[Any, ...]) -> bool:
    """Whether two readers' field tuples hold equal values."""
    return all(
        np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y
        for x, y in zip(a, b, strict=True)
    )


def main() -> int:
    """Parse the arguments and time, on this thread or another."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=200)
    parser.add_argument('--baseline', default='7fade39', help='git revision of the hand-written')
    parser.add_argument('--on-thread', action='store_true', help='time on a second thread')
    parser.add_argument(
        '--default-malloc', action='store_true', help="glibc's defaults, not the nodes' pinning"
    )
    args = parser.parse_args()
    if not args.default_malloc:
        keep_freed_memory()
    if not args.on_thread:
        return run(args)
    status: list[int] = []
    thread = threading.Thread(target=lambda: status.append(run(args)))
    thread.start()
    thread.join()
    return status[0]


def run(args: argparse.Namespace) -> int:
    """Time every case and print the table; 1 if the two sides disagree."""
    old = handwritten(args.baseline)
    where = 'a second thread' if args.on_thread else 'the main thread'
    malloc = "glibc's defaults" if args.default_malloc else 'pinned as in the nodes'
    print(f'medians of {args.repeats} calls on {where}, malloc {malloc}, ms')
    print(f'{"message":34} {"op":5} {"hand-written":>12} {"today":>9} {"difference":>10}')
    for name, hand_write, bags_write, readers in cases(old):
        data = bags_write()
        timings = []
        if hand_write is not None:
            if hand_write() != data:
                print(f'{name}: the two writers give different bytes')
                return 1
            timings.append(('write', hand_write, bags_write))
        if readers is not None:
            old_read, new_read = readers
            if not same_fields(old_read(data), new_read(data)):
                print(f'{name}: the two readers give different fields')
                return 1
            timings.append(
                ('read', lambda r=old_read, d=data: r(d), lambda r=new_read, d=data: r(d))
            )
        for op, hand_call, bags_call in timings:
            hand, bag = median_ms(hand_call, args.repeats), median_ms(bags_call, args.repeats)
            print(f'{name:34} {op:5} {hand:12.3f} {bag:9.3f} {bag - hand:+10.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
