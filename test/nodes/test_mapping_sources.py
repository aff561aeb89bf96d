"""mapping_node on link-sized maps: compact frames with 4-bit probabilities, several UAVs."""

from __future__ import annotations

import math
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.serialization import deserialize_message
from riskaware_nav.msg import CompactRiskCostMap, RiskCostMap
from sensor_msgs.msg import CameraInfo
from test_mapping_node import (
    NORTH_UP,
    camera_info,
    camera_inputs,
    count_of,
    fuse_one,
    fused_when,
    header,
    mapping_params,
    pose_msg,
    publish_counted,
    publish_handled,
)
from test_segmentation_node import Graph, image_msg, scene, start

from riskaware_nav.io.bags import read_frames
from riskaware_nav.maps.compact import PROBABILITY_LEVELS, decode_probabilities
from riskaware_nav.maps.fusion import quantise_probabilities
from riskaware_nav.maps.grid import MapGeometry, grid_to_image
from riskaware_nav.nodes.cdr import compact_risk_costmap_cdr, read_compact_risk_costmap
from riskaware_nav.nodes.messages import MAP_QOS
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, DEFAULT_CLASS_COSTS
from riskaware_nav.synthesis.flight import (
    Waypoint,
    World,
    make_world,
    pinhole,
    read_flight,
    write_flight_bag,
)
from ros_harness import Probe, Processes, diagnostics_of

CLASSES = len(AEROSCAPES_CLASSES)


def compact_cdr(
    labels: np.ndarray,
    sec: float,
    probabilities: np.ndarray | None = None,
    geometry: MapGeometry | None = None,
) -> bytes:
    """A compact per-frame map of ``labels`` (image-shaped), V̂ = 1, zlib."""
    return compact_risk_costmap_cdr(
        header(sec),
        geometry or MapGeometry(*labels.shape, 0.1, 0.0, 0.0),
        method='dropout',
        measure='cost_std',
        num_samples=5,
        risk_weight=8.0,
        uncertainty=np.ones(labels.shape, np.float32),
        labels=labels,
        class_names=AEROSCAPES_CLASSES,
        class_costs=np.asarray(DEFAULT_CLASS_COSTS, np.float32),
        compression='zlib',
        inference_ms=1.0,
        class_probabilities=probabilities,
    )


def road_labels() -> np.ndarray:
    """60 × 80 labels: road (10) with vegetation (9) on the left."""
    labels = np.full((60, 80), 10, np.uint8)
    labels[:, :20] = 9
    return labels


def with_probabilities(data: bytes, encoded: bytes) -> CompactRiskCostMap:
    """A compact map's message with its class_probabilities replaced by ``encoded``."""
    msg = deserialize_message(data, CompactRiskCostMap)
    msg.class_probabilities = encoded
    return msg


def test_compact_frames_fuse_their_4_bit_probabilities_and_bad_ones_are_skipped_in_one_line(
    probe: Probe, processes: Processes, tmp_path: Path
) -> None:
    params = mapping_params(
        tmp_path, fusion='log_probability', view_weight=0.5, map_source='compact'
    )
    node = processes.ros2_run('mapping_node', '--ros-args', '--params-file', str(params))
    fused = probe.collect(RiskCostMap, '/fused/risk_costmap/full', MAP_QOS)
    frames, poses, diagnostics = camera_inputs(probe, node, compact=True)
    probabilities = np.zeros((60, 80, CLASSES), np.float32)
    probabilities[..., 10], probabilities[..., 9] = 0.7, 0.3  # road, some say vegetation
    labels = road_labels()
    spreads = []
    for sec in (1, 2):
        pose, frame = (
            pose_msg(sec, (20.0, 20.0, 30.0), NORTH_UP),
            compact_cdr(labels, sec, probabilities),
        )
        last = fuse_one(probe, node, (frames, poses, diagnostics), fused, pose, frame, sec)
        fused_labels = grid_to_image(np.asarray(last.labels), 80, 80)
        assert (fused_labels[10:70, 10:70] == 10).all()  # the probabilities' class
        spreads.append(float(grid_to_image(np.asarray(last.uncertainty), 80, 80)[40, 40]))
    # V̂ under the posterior ∝ q^(τ n), q the 4-bit quanta decoded from the compact map:
    # round(15 p) = 10 and 4 for 0.7 and 0.3 (uint8 would be 178 and 76), the other classes'
    # 0 a quarter quantum.
    q = np.maximum(quantise_probabilities(probabilities[0, 0], PROBABILITY_LEVELS), 0.25)
    costs = DEFAULT_CLASS_COSTS.astype(np.float64)
    for n, spread in enumerate(spreads, 1):
        p = q ** (0.5 * n) / (q ** (0.5 * n)).sum()
        assert spread == pytest.approx(math.sqrt(p @ (costs - p @ costs) ** 2), rel=1e-4)
    assert spreads[0] > spreads[1]

    good = compact_cdr(labels, 3, probabilities)
    bomb = zlib.compress(bytes(50_000_000), 9)  # 50 MB of zeros in ~50 KB
    bad: list[tuple[Any, str, str]] = [
        (compact_cdr(labels, 3), 'bad_values', 'compact_class_probabilities:=true'),
        (with_probabilities(good, bomb), 'bad_values', 'inflates to more than'),
        (
            compact_cdr(labels, 3, probabilities, MapGeometry(60, 81, 0.1, 0.0, 0.0)),
            'malformed',
            'labels inflates to 4800 cells, expected 81 × 60',
        ),
        (
            compact_cdr(labels, 3, geometry=MapGeometry(5000, 5000, 0.1, 0.0, 0.0)),
            'malformed',
            'a 5000 × 5000 compact map has more than 16777216 cells',
        ),
    ]
    for data, reason, text in bad:
        before = count_of(diagnostics, f'skipped_{reason}')
        publish_handled(probe, node, diagnostics, frames, data)
        counts = diagnostics_of(diagnostics)
        assert int(counts[f'skipped_{reason}']) == before + 1, counts
        assert text in counts['last_skip_reason'] and '\n' not in counts['last_skip_reason']
    assert count_of(diagnostics, 'fused') == 2
    pose = pose_msg(3, (20.0, 20.0, 30.0), NORTH_UP)
    publish_counted(probe, node, diagnostics, poses, pose, 'poses')
    frames.publish(good)
    fused_when(probe, node, diagnostics, 3)  # the map was kept and goes on
    assert node.alive()


def two_flights(tmp_path: Path) -> tuple[World, list[Path]]:
    """A 60 × 40 m world and two flights at 20 m along y = 20 m: x 12–24 m and 30–42 m.

    Each frame spans about 28 × 21 m: the flights overlap over x 16–38 m. Both have the same
    stamps (one start, 2 Hz), so only separate pose buffers place both.
    """
    world = make_world(5, (60.0, 40.0), 0.25)
    legs = [[Waypoint(x, 20.0, 20.0, 0.0, 0.0) for x in xs] for xs in ((12, 18, 24), (30, 36, 42))]
    bags = []
    for k, waypoints in enumerate(legs):
        bag = tmp_path / f'uav{k + 1}'
        write_flight_bag(bag, world, pinhole(48, 64, 70.0), waypoints, seed=k)
        bags.append(bag)
    return world, bags


def test_two_uavs_over_overlapping_ground_fuse_into_one_area_map(
    probe: Probe, processes: Processes, tmp_path: Path
) -> None:
    world, bags = two_flights(tmp_path)
    params = mapping_params(
        tmp_path,
        area_size=[60.0, 40.0],
        fusion='log_probability',
        view_weight=0.5,
        map_source='compact',
        sources=['uav1', 'uav2'],
        publish_rate=5.0,
    )
    node = processes.ros2_run('mapping_node', '--ros-args', '--params-file', str(params))
    fused = probe.collect(RiskCostMap, '/fused/risk_costmap/full', MAP_QOS)
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    inputs = []
    for name in ('uav1', 'uav2'):
        topics = (
            (CompactRiskCostMap, f'/{name}/risk_costmap/compact', MAP_QOS),
            (PoseStamped, f'/{name}/uav/camera/pose', 10),
            (CameraInfo, f'/{name}/uav/camera/camera_info', 1),
        )
        publishers = [probe.node.create_publisher(*topic) for topic in topics]
        for publisher in publishers:
            probe.wait_for_subscriber(publisher, node)
        inputs.append(publishers)
    camera = pinhole(48, 64, 70.0)
    for k, (_, _, infos) in enumerate(inputs):
        info = camera_info(camera.height, camera.width, camera.fx)
        publish_counted(probe, node, diagnostics, infos, info, 'camera_infos')
        assert count_of(diagnostics, 'camera_infos') == k + 1
    flights = [list(read_frames(bag)) for bag in bags]
    flown = [read_flight(bag).poses for bag in bags]
    for step in range(3):  # the two UAVs in turn, their frames at the same stamps
        for (frames, poses, _), flight, at in zip(inputs, flights, flown, strict=True):
            frame = flight[step]
            assert frame.labels is not None and frame.stamp_ns is not None
            sec, (xyz, q) = frame.stamp_ns / 1e9, at[frame.stamp_ns]
            publish_counted(probe, node, diagnostics, poses, pose_msg(sec, xyz, q), 'poses')
            data = compact_cdr(frame.labels, sec, sure(frame.labels))
            publish_handled(probe, node, diagnostics, frames, data)
    counts = diagnostics_of(diagnostics)
    assert (counts['fused'], counts['fused_uav1'], counts['fused_uav2']) == ('6', '3', '3'), counts
    last_stamp = flights[1][2].stamp_ns

    def columns_seen() -> np.ndarray:
        """The last map's 0.5 m columns seen by some frame."""
        return (grid_to_image(np.asarray(fused[-1].labels), 80, 120) != 255).any(axis=0)

    def both_flights() -> bool:
        # Both UAVs' last frames share a stamp: the maps of that stamp made before the second
        # one's last frame may still arrive, so wait for the map that has it.
        stamp = fused[-1].header.stamp if fused else None
        at_last = stamp is not None and stamp.sec * 10**9 + stamp.nanosec == last_stamp
        return at_last and bool(columns_seen()[2 * 5 : 2 * 50].all())

    probe.spin_until(both_flights, 10, 'the map of both flights', node)
    labels = grid_to_image(np.asarray(fused[-1].labels), 80, 120)
    known = labels != 255
    columns = known.any(axis=0)  # 0.5 m columns seen by some frame
    # Only uav1 sees x < 16 m, only uav2 x > 38 m: both are in the one map.
    assert columns[: 2 * 10].any() and columns[2 * 45 :].any()
    truth = world.labels[1::2, 1::2]  # the world at the centres of the 0.5 m cells
    scored = known & (truth != 255)
    assert (labels[scored] == truth[scored]).mean() > 0.85


def sure(labels: np.ndarray) -> np.ndarray:
    """Probabilities 0.9 on each pixel's label (uniform where it has none)."""
    p = np.full((*labels.shape, CLASSES), 0.1 / (CLASSES - 1), np.float32)
    valid = labels < CLASSES
    p[valid, labels[valid]] = 0.9
    p[~valid] = 1.0 / CLASSES
    return p


def test_segmentation_node_sends_4_bit_class_probabilities_in_the_compact_map_when_asked(
    probe: Probe, processes: Processes, segmentation_params: Path
) -> None:
    graph = Graph(probe, start(processes, segmentation_params))
    assert graph.set_parameters(compact_class_probabilities=True)[0].successful

    def compact_of(sec: int) -> Any:
        full = graph.result(lambda: graph.images.publish(image_msg(scene(), 'rgb8', sec)), sec)
        probe.spin_until(
            lambda: any(
                read_compact_risk_costmap(c).header.stamp.sec == sec for c in graph.compacts
            ),
            10,
            f'the compact map of frame {sec}',
            graph.node,
        )
        maps = [read_compact_risk_costmap(c) for c in graph.compacts]
        return full, next(m for m in maps if m.header.stamp.sec == sec)

    full, compact = compact_of(1)
    assert len(full.class_probabilities) == 0  # the full map only with class_probabilities
    quanta = decode_probabilities(
        compact.class_probabilities, compact.layers.compression, 48, 64, CLASSES
    )
    # each p within 1/30 of the mean softmax: the 12 quanta of a cell sum to 15 ± 6
    sums = quanta.sum(axis=-1, dtype=np.int64)
    assert quanta.shape == (48, 64, CLASSES) and (abs(sums - PROBABILITY_LEVELS) <= 6).all()
    assert graph.set_parameters(compact_class_probabilities=False)[0].successful
    _, compact = compact_of(2)
    assert compact.class_probabilities == b''
