"""End-to-end latency of the graph over DDS, nodes in separate processes, shipped weights.

image published → /risk_costmap received → /plan received, for deterministic, dropout T=5 and
bootstrap K=5 at 360×480, a goal across the map. Prints the median latency of each stage, the
inference time (reported by the node), the A* time on the same map (measured here), and the rest
(total − inference − A*, frame by frame): decoding, message conversion and DDS transport.
After each of the node's frames it times the same ``Segmenter.segment`` call on the same image
here (``segment``: the shipped weights and the node's defaults, on a thread placed as the
node's inference thread, with the node's OpenMP spin cap and allocator), and the node's
inference over it frame by frame (``node/segment``).

The bench publishes the frames serialized, as rosbag2's player does, and takes its arrival
times from raw (serialized) messages, reading only their stamps; it deserializes the maps
afterwards. Python (de)serialization in the measuring probe is not graph latency: rclpy needs
about 9 ms to deserialize a 600-pose nav_msgs/Path, which a C++ consumer such as Nav2 does in
well under 1 ms.

Run: scripts/with_env.sh python bench/bench_graph.py [--frames 10]
     [--one-process [--no-intra-process]] [--map-source auto|full|compact|grid]
     [--compression zlib|none] [--methods deterministic dropout bootstrap] [--stages [--no-full]]

``--one-process`` runs both nodes in one ``riskaware-nav graph`` process instead, the planner
taking the full map in the process (``use_intra_process_comms``; ``--no-intra-process``: over DDS).
``--map-source`` is the planner's (default ``full``: the RiskCostMap, as before the compact
map existed); ``--compression`` the compact map's (``compact_compression``).
``--stages`` has the nodes write their stage timestamps (``riskaware_nav.nodes.stages``, one
monotonic clock with the bench's) and prints, per setting, the median of each stage of the
planner's map from image to plan, and when the other maps were sent after the frame's maps
were handed to their threads. ``--no-full``: the bench does not subscribe to the full map (so
it is not made for the bench alone), takes the node's inference from its stages and times A* on
the C it makes from its own ``segment`` of the frame with the node's defaults.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import itertools
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import cast

import numpy as np
import numpy.typing as npt
import rclpy
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Image
from std_msgs.msg import Header

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
from riskaware_nav.msg import RiskCostMap

from riskaware_nav.maps.costmap import risk_aware_cost
from riskaware_nav.maps.grid import MapGeometry, point_to_pixel
from riskaware_nav.nodes._main import cap_openmp_spinning
from riskaware_nav.nodes.cdr import CdrReader, RiskCostMapFields, read_risk_costmap
from riskaware_nav.nodes.messages import (
    MAP_QOS,
    costmap_layer,
    geometry_of,
    image_msg,
    image_qos,
)
from riskaware_nav.nodes.tables import SEGMENTATION_PARAMETERS
from riskaware_nav.planning.planner import plan
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES
from riskaware_nav.synthesis.synth import render_scene
from ros_harness import NodeProcess, Probe

cap_openmp_spinning()  # before torch loads, as the node's entry point does

from riskaware_nav.nodes.allocator import keep_freed_memory  # noqa: E402
from riskaware_nav.perception.sampler import Segmentation, Segmenter  # noqa: E402
from riskaware_nav.perception.threads import pin_thread_pool  # noqa: E402

START = (1.0, 1.0)
CHAIN = (
    'sent',
    'image_callback',
    'inference_start',
    'inference_end',
    'maps_queued',
    '{map}_serialized',
    '{map}_published',
    '{map}_callback',
    'map_read',
    'search_start',
    'search_end',
    'planned',
    'plan_published',
    'plan_received',
)
"""A frame's stages on the planner's map, in order ('{map}': the planner's map_source)."""
INTRA_PROCESS_CHAIN = (*CHAIN[:4], 'full_intra_process', *CHAIN[7:])
"""The same with the full map handed over in the process (``--one-process``)."""
SIDE = ('full', 'compact', 'grid')
"""The maps whose serialization and publishing are timed from ``maps_queued``."""
SETTINGS = {
    'deterministic': {'method': 'deterministic'},
    'dropout T=5': {'method': 'dropout', 'num_samples': 5},
    'bootstrap K=5': {'method': 'bootstrap', 'num_bootstraps': 5},
}


def own_cost(seg: Segmentation) -> npt.NDArray[np.float32]:
    """C of the bench's own ``segment`` result, as the node makes it with its defaults."""
    defaults = {spec.name: spec.default for spec in SEGMENTATION_PARAMETERS}
    names = cast('list[str]', defaults['non_traversable'])
    blocked = [AEROSCAPES_CLASSES.index(name) for name in names if name]
    weight = cast('float', defaults['risk_weight'])
    return risk_aware_cost(
        seg.class_cost, seg.uncertainty, weight, labels=seg.labels, non_traversable=blocked
    )


def planning_ms(geometry: MapGeometry, cost: npt.NDArray[np.float32], goal: PoseStamped) -> float:
    """Time of the planner's A* on this map between the bench's start and goal, run here."""
    start = point_to_pixel(geometry, *START)
    end = point_to_pixel(geometry, goal.pose.position.x, goal.pose.position.y)
    began = time.perf_counter()
    plan(cost, start, end)
    return 1000 * (time.perf_counter() - began)


def stage_times(path: Path) -> dict[tuple[str, int], float]:
    """(stage, frame) → its time in s, from the stage stamps of bench and nodes in ``path``."""
    times: dict[tuple[str, int], float] = {}
    for line in path.read_text().splitlines():
        stage, sec, seconds = line.split()
        times.setdefault((stage, int(sec)), float(seconds))  # a frame's first time there
    return times


def spans(path: Path, frames: list[int], first: str, then: str) -> list[float]:
    """ms from stage ``first`` to ``then`` of each of ``frames`` (stamps in ``path``)."""
    times = stage_times(path)
    return [1000 * (times[then, sec] - times[first, sec]) for sec in frames]


def stage_table(path: Path, frames: list[int], map_source: str) -> list[str]:
    """Median ms between consecutive stages of ``frames`` (bench and node stamps in ``path``)."""
    times = stage_times(path)
    stages = INTRA_PROCESS_CHAIN if ('full_intra_process', frames[0]) in times else CHAIN
    chain = [stage.format(map='full' if map_source == 'auto' else map_source) for stage in stages]
    rows = []

    def row(label: str, first: str, then: str) -> None:
        spans = [
            1000 * (times[then, sec] - times[first, sec])
            for sec in frames
            if (first, sec) in times and (then, sec) in times
        ]
        if spans:
            rows.append(f'  {label:<44}{statistics.median(spans):>8.2f}  ({len(spans)} frames)')

    for first, then in itertools.pairwise(chain):
        row(f'{first} → {then}', first, then)
    row('sum: sent → plan_received', 'sent', 'plan_received')
    for name in SIDE:
        for step in ('serialized', 'published'):
            row(f'(maps_queued → {name}_{step})', 'maps_queued', f'{name}_{step}')
    return rows


def ros_params(values: dict[str, object]) -> list[str]:
    """``-p name:=value`` arguments."""
    return [arg for k, v in values.items() for arg in ('-p', f'{k}:={json.dumps(v)}')]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--frames', type=int, default=10)
    parser.add_argument('--one-process', action='store_true', help='riskaware-nav graph')
    parser.add_argument(
        '--no-intra-process',
        action='store_true',
        help='with --one-process: the planner takes the full map over DDS',
    )
    parser.add_argument(
        '--map-source', choices=('auto', 'full', 'compact', 'grid'), default='full'
    )
    parser.add_argument('--compression', choices=('zlib', 'none'), default='zlib')
    parser.add_argument('--stages', action='store_true', help='time each stage (module doc)')
    parser.add_argument(
        '--no-full',
        action='store_true',
        help='do not subscribe to /risk_costmap/full (module doc)',
    )
    parser.add_argument(
        '--methods',
        nargs='+',
        choices=[values['method'] for values in SETTINGS.values()],
        default=[values['method'] for values in SETTINGS.values()],
    )
    args = parser.parse_args()
    if args.no_full and not args.stages:
        parser.error('--no-full needs --stages (the node-side inference and A* times)')
    keep_freed_memory()  # as the node does, for the in-process segment
    # Every torch call here on one thread, as in the node (one OpenMP pool, pinned the same way).
    here_thread = concurrent.futures.ThreadPoolExecutor(1, initializer=pin_thread_pool)
    # The node's defaults: device auto, float32, seed 0.
    segmenter = here_thread.submit(Segmenter.default).result()
    seg_params = {'image_reliability': 'reliable', 'compact_compression': args.compression}
    planner_params = {
        'start': list(START),
        'map_source': args.map_source,
        'use_intra_process_comms': not args.no_intra_process,
    }
    stages = Path(tempfile.mkdtemp(prefix='bench_graph-')) / 'stages.txt'
    if args.stages:  # the nodes' environment is this process's (ros_harness.ros_env)
        os.environ['RISKAWARE_NAV_STAGES'] = str(stages)
        stages.touch()
    rclpy.init()
    probe = Probe('bench_graph')
    if args.one_process:
        params = tempfile.NamedTemporaryFile('w', suffix='.yaml')  # noqa: SIM115 - closed below
        params.write(
            json.dumps(
                {
                    'segmentation_node': {'ros__parameters': seg_params},
                    'planner_node': {'ros__parameters': planner_params},
                }
            )
        )
        params.flush()
        cli = Path(shutil.which('riskaware-nav') or 'riskaware-nav')
        seg = planner = NodeProcess.python(cli, 'graph', '--params-file', params.name)
    else:
        seg = NodeProcess.ros2_run('segmentation_node', '--ros-args', *ros_params(seg_params))
        planner = NodeProcess.ros2_run('planner_node', '--ros-args', *ros_params(planner_params))
    try:
        images = probe.node.create_publisher(Image, '/uav/camera/image_raw', image_qos('reliable'))
        goal = probe.node.create_publisher(PoseStamped, '/goal_pose', 10)
        arrivals: dict[str, dict[int, float]] = {'grid': {}, 'plan': {}, 'full': {}}
        maps: dict[int, RiskCostMapFields] = {}
        sent_at: dict[int, float] = {}
        raw_maps: list[bytes] = []

        grids: dict[int, bytes] = {}  # for the map's geometry with --no-full

        def arrival(kind: str) -> Callable[[bytes], None]:
            def record(raw: bytes) -> None:
                sec = CdrReader(raw).scalar('<i')  # header.stamp.sec, the first field
                arrivals[kind].setdefault(sec, time.monotonic())  # the nodes' stage clock
                if kind == 'grid':
                    grids.setdefault(sec, raw)

            return record

        def map_of(sec: int) -> RiskCostMapFields:
            """The full map of frame ``sec``, reading what arrived (after the timing)."""
            while raw_maps:
                msg = read_risk_costmap(raw_maps.pop())
                maps.setdefault(msg.header.stamp.sec, msg)
            return maps[sec]

        node = probe.node
        node.create_subscription(
            OccupancyGrid, '/risk_costmap', arrival('grid'), MAP_QOS, raw=True
        )
        record_full = arrival('full')

        def on_full(raw: bytes) -> None:  # the bench's copy, for inference_ms and A*
            record_full(raw)
            raw_maps.append(raw)

        if not args.no_full:
            node.create_subscription(RiskCostMap, '/risk_costmap/full', on_full, MAP_QOS, raw=True)
        awaited = ('plan', 'grid') if args.no_full else ('plan', 'grid', 'full')
        node.create_subscription(PathMsg, '/plan', arrival('plan'), 10, raw=True)
        probe.wait_for_node('segmentation_node', seg, timeout=120)
        probe.wait_for_subscriber(images, seg)
        probe.wait_for_node('planner_node', planner)
        probe.wait_for_subscriber(goal, planner)
        target = PoseStamped()
        target.header.frame_id = 'map'
        target.pose.position.x, target.pose.position.y = 46.0, 34.0
        goal.publish(target)
        client = probe.node.create_client(SetParameters, '/segmentation_node/set_parameters')
        scenes = [render_scene(0, k).image for k in range(3)]
        print(
            f'{"setting":<16}{"→ map":>8}{"→ plan":>8}{"inference":>11}{"A*":>7}'
            f'{"rest":>7}{"inference share":>17}{"rest share":>12}{"segment":>9}'
            f'{"node/segment":>14}   (medians over frames, ms)'
        )
        sec = 0
        for name, values in SETTINGS.items():
            if values['method'] not in args.methods:
                continue
            request = SetParameters.Request(
                parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
            )
            probe.call(client, request, seg)
            to_map, to_plan, infer, astar, here = [], [], [], [], []
            timed: list[int] = []  # the stamps of the timed frames
            for k in range(args.frames + 1):  # the first frame warms up
                sec += 1
                msg = image_msg(Header(), scenes[k % 3], 'rgb8')
                msg.header.stamp.sec = sec
                frame = serialize_message(msg)
                sent = sent_at[sec] = time.monotonic()
                images.publish(frame)
                probe.spin_until(
                    lambda s=sec: all(s in arrivals[k] for k in awaited),
                    120,
                    f'map and plan of frame {sec}',
                    seg,
                    planner,
                )
                # The same call here, the node idle (the first frame warms up both sides).
                seg_here = here_thread.submit(segmenter.segment, scenes[k % 3], **values).result()
                here.append(seg_here.inference_ms)
                if k:
                    timed.append(sec)
                    to_map.append(1000 * (arrivals['grid'][sec] - sent))
                    to_plan.append(1000 * (arrivals['plan'][sec] - sent))
                    if args.no_full:  # A* on the same C made here; the node's inference
                        grid = deserialize_message(grids[sec], OccupancyGrid)
                        astar.append(
                            planning_ms(geometry_of(grid.info), own_cost(seg_here), target)
                        )
                    else:
                        full = map_of(sec)
                        infer.append(full.inference_ms)
                        astar.append(
                            planning_ms(
                                geometry_of(full.info), costmap_layer(full, 'cost'), target
                            )
                        )
            if args.no_full:  # the node's inference from its marks (written by now)
                infer = spans(stages, timed, 'inference_start', 'inference_end')
            # The rest frame by frame: A* takes 2.5 to 8 ms on the three scenes, so medians of
            # the parts would subtract one frame's A* from another frame's total.
            rest = [t - i - a for t, i, a in zip(to_plan, infer, astar, strict=True)]
            median = statistics.median
            total = median(to_plan)
            print(
                f'{name:<16}{median(to_map):>8.1f}{total:>8.1f}{median(infer):>11.1f}'
                f'{median(astar):>7.1f}{median(rest):>7.1f}'
                f'{median(i / t for i, t in zip(infer, to_plan, strict=True)):>17.0%}'
                f'{median(r / t for r, t in zip(rest, to_plan, strict=True)):>12.0%}'
                f'{median(here[1:]):>9.1f}'
                f'{median(i / h for i, h in zip(infer, here[1:], strict=True)):>14.2f}'
            )
            if args.stages:
                with stages.open('a') as file:  # the bench's own stages, on the same clock
                    for sec in timed:
                        file.write(f'sent {sec} {sent_at[sec]:.6f}\n')
                        file.write(f'plan_received {sec} {arrivals["plan"][sec]:.6f}\n')
                print('\n'.join(stage_table(stages, timed, args.map_source)))
    finally:
        for process in {seg, planner}:
            process.stop()
        if args.one_process:
            params.close()
        probe.node.destroy_node()
        rclpy.try_shutdown()
        here_thread.shutdown()
        shutil.rmtree(stages.parent, ignore_errors=True)


if __name__ == '__main__':
    main()
