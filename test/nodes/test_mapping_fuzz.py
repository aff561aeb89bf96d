"""Fuzz mapping_node's inputs over DDS: each odd one is received, then refused or survived.

Every example sends one odd pose, odometry message, CameraInfo or per-frame map, waits until
/diagnostics counts it as received (so the test knows it arrived), then checks that the next
good frame is still fused. Inputs that cannot be right (NaN anywhere) must be refused.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from hypothesis import example, given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from riskaware_nav.msg import RiskCostMap
from sensor_msgs.msg import CameraInfo
from test_hardening import FLOAT32, FUZZ, INTS, WILD_FLOATS
from test_mapping_node import (
    MAPPING_PARAMS,
    NORTH_UP,
    camera_info,
    diagnostics_of,
    frame_cdr,
    pose_msg,
)

from ros_harness import NodeProcess, Probe

GOOD = (20.0, 20.0, 30.0)
QUEUE = QoSProfile(
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""The probe keeps an odd input queued behind the good one that follows it."""
MAPPING_FUZZ = settings(FUZZ, max_examples=10)
"""Each example waits for two /diagnostics (1 Hz): fewer examples than the other nodes'."""
STAMPS = st.integers(0, 2**32 - 1) | st.sampled_from([0, 1, 2**31 - 1, 1000, 1001])
NANOSECS = st.integers(0, 2**32 - 1) | st.sampled_from([0, 10**9 - 1, 10**9])


class Mapping:
    """One mapping_node (pose source ``pose`` or ``odometry``) and the probe's publishers."""

    def __init__(self, probe: Probe, node: NodeProcess, ns: str, odometry: bool) -> None:
        self.probe, self.node, self.odometry = probe, node, odometry
        self.frames = probe.node.create_publisher(RiskCostMap, f'{ns}/risk_costmap/full', QUEUE)
        self.poses = (
            probe.node.create_publisher(Odometry, f'{ns}/uav/odom', QUEUE)
            if odometry
            else probe.node.create_publisher(PoseStamped, f'{ns}/uav/camera/pose', QUEUE)
        )
        self.infos = probe.node.create_publisher(CameraInfo, f'{ns}/uav/camera/camera_info', QUEUE)
        self.diagnostics = probe.collect(DiagnosticArray, f'{ns}/diagnostics')
        for publisher in (self.frames, self.poses, self.infos):
            probe.wait_for_subscriber(publisher, node)
        self.infos.publish(camera_info(60, 80, 50.0))
        self.sec = 1000.0  # the good frames' stamps: one a second apart

    def counts(self) -> dict[str, int]:
        """The node's last /diagnostics counts."""
        counts = diagnostics_of(self.diagnostics)
        return {k: int(v) for k, v in counts.items() if v.isdigit()}

    def count(self, key: str) -> int:
        return self.counts().get(key, 0)

    def received(self, key: str, before: int) -> None:
        """Wait until /diagnostics counts more ``key`` than ``before``: the input arrived."""
        self.probe.spin_until(lambda: self.count(key) > before, 20, f'{key} counted', self.node)

    def good_pose(self, sec: float) -> Any:
        msg = pose_msg(sec, GOOD, NORTH_UP)
        if not self.odometry:
            return msg
        odometry = Odometry(header=msg.header, child_frame_id='base_link')
        p = odometry.pose.pose.position
        p.x, p.y, p.z = GOOD
        odometry.pose.pose.orientation.w = 1.0
        return odometry

    def now(self) -> float:
        return self.probe.node.get_clock().now().nanoseconds / 1e9

    def answers(self) -> None:
        """A good pose and frame are still fused (sent again each 2 s until they are).

        The frame goes once /diagnostics counts the pose received.
        """
        fused = self.count('fused')
        resend = [0.0]

        def fused_again() -> bool:
            if self.now() > resend[0]:
                self.sec += 1.0
                poses = self.count('poses')
                self.poses.publish(self.good_pose(self.sec))
                self.received('poses', poses)
                self.frames.publish(frame_cdr(self.sec))
                resend[0] = self.now() + 2.0
            return self.count('fused') > fused

        self.probe.spin_until(fused_again, 30, 'a good frame fused', self.node)
        assert self.node.alive()


def start(tmp: Path, ns: str, *args: str) -> NodeProcess:
    path = tmp / 'mapping_node.yaml'
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': MAPPING_PARAMS}}))  # namespaced
    node = NodeProcess.ros2_run(
        'mapping_node',
        '--ros-args',
        '--params-file',
        str(path),
        '-r',
        f'__ns:={ns}',
        '-r',
        f'/diagnostics:={ns}/diagnostics',  # each module node its own
        *args,
    )
    return node


def mapping_fixture(ns: str, odometry: bool) -> Any:
    @pytest.fixture(scope='module')
    def fixture(
        rclpy_session: None, tmp_path_factory: pytest.TempPathFactory
    ) -> Iterator[Mapping]:
        args = ('-p', 'pose_source:=odometry') if odometry else ()
        node = start(tmp_path_factory.mktemp(ns.strip('/')), ns, *args)
        probe = Probe(f'fuzz_probe_{ns.strip("/")}')
        try:
            graph = Mapping(probe, node, ns, odometry)
            graph.answers()
        except AssertionError:
            node.stop()
            probe.node.destroy_node()
            raise
        yield graph
        status = node.stop()
        probe.node.destroy_node()
        assert status == 0 and 'Traceback' not in node.output, node.output
        assert 'terminate called' not in node.output, node.output

    return fixture


mapping = mapping_fixture('/fuzz_pose', odometry=False)
odometry_mapping = mapping_fixture('/fuzz_odom', odometry=True)


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


@MAPPING_FUZZ
@given(
    xyz=st.tuples(WILD_FLOATS, WILD_FLOATS, WILD_FLOATS),
    q=st.tuples(WILD_FLOATS, WILD_FLOATS, WILD_FLOATS, WILD_FLOATS) | st.just(NORTH_UP),
    sec=STAMPS,
    nanosec=NANOSECS,
    frame_id=st.sampled_from(['map', 'odom', '']),
)
def test_fuzz_mapping_poses(
    mapping: Mapping,
    xyz: tuple[float, ...],
    q: tuple[float, ...],
    sec: int,
    nanosec: int,
    frame_id: str,
) -> None:
    odd = pose_msg(0, GOOD, NORTH_UP)
    p, o = odd.pose.position, odd.pose.orientation
    p.x, p.y, p.z = xyz
    o.x, o.y, o.z, o.w = q
    odd.header.stamp.sec, odd.header.stamp.nanosec, odd.header.frame_id = sec, nanosec, frame_id
    poses, refused = mapping.count('poses'), mapping.count('bad_poses')
    mapping.poses.publish(odd)
    mapping.received('poses', poses)
    if not finite(*xyz, *q) or frame_id != 'map' or nanosec >= 10**9 or sec == nanosec == 0:
        assert mapping.count('bad_poses') == refused + 1
    mapping.answers()


@MAPPING_FUZZ
@given(
    xyz=st.tuples(WILD_FLOATS, WILD_FLOATS, WILD_FLOATS),
    q=st.tuples(WILD_FLOATS, WILD_FLOATS, WILD_FLOATS, WILD_FLOATS),
    sec=STAMPS,
    frame_id=st.sampled_from(['map', 'odom']),
)
def test_fuzz_mapping_odometry(
    odometry_mapping: Mapping,
    xyz: tuple[float, ...],
    q: tuple[float, ...],
    sec: int,
    frame_id: str,
) -> None:
    graph = odometry_mapping
    odd = graph.good_pose(0)
    odd.header.stamp.sec, odd.header.frame_id = sec, frame_id
    p, o = odd.pose.pose.position, odd.pose.pose.orientation
    p.x, p.y, p.z = xyz
    o.x, o.y, o.z, o.w = q
    poses, refused = graph.count('poses'), graph.count('bad_poses')
    graph.poses.publish(odd)
    graph.received('poses', poses)
    if not finite(*xyz, *q) or frame_id != 'map' or sec == 0:
        assert graph.count('bad_poses') == refused + 1
    graph.answers()


@MAPPING_FUZZ
@given(
    k=st.lists(WILD_FLOATS, min_size=9, max_size=9),
    height=st.integers(0, 2**32 - 1) | st.just(60),
    width=st.integers(0, 2**32 - 1) | st.just(80),
)
def test_fuzz_mapping_camera_info(
    mapping: Mapping, k: list[float], height: int, width: int
) -> None:
    odd = CameraInfo(height=height, width=width)
    odd.k = k
    infos, bad = mapping.count('camera_infos'), mapping.count('bad_camera_infos')
    mapping.infos.publish(odd)
    mapping.received('camera_infos', infos)
    if not finite(k[0], k[4], k[2], k[5]) or min(height, width) == 0:
        assert mapping.count('bad_camera_infos') == bad + 1
    mapping.infos.publish(camera_info(60, 80, 50.0))
    mapping.received('camera_infos', infos + 1)
    mapping.answers()


@MAPPING_FUZZ
@given(
    risk_weight=FLOAT32,
    class_costs=st.lists(FLOAT32, max_size=14) | st.none(),
    height=st.integers(0, 2**32 - 1) | st.just(60),
    width=st.integers(0, 2**32 - 1) | st.just(80),
    resolution=FLOAT32,
    cells=st.integers(0, 60 * 80 + 1) | st.just(60 * 80),
    label=INTS.map(lambda v: v % 256),
    uncertainty=FLOAT32,
    sec=STAMPS | st.none(),
    truncate=st.integers(0, 400) | st.just(0),
)
@example(math.nan, None, 60, 80, 0.1, 4800, 10, 1.0, None, 0)  # the red team's cases
@example(math.inf, None, 60, 80, 0.1, 4800, 10, 1.0, None, 0)
@example(8.0, [math.nan] * 12, 60, 80, 0.1, 4800, 10, 1.0, None, 0)
def test_fuzz_mapping_frames(
    mapping: Mapping,
    risk_weight: float,
    class_costs: list[float] | None,
    height: int,
    width: int,
    resolution: float,
    cells: int,
    label: int,
    uncertainty: float,
    sec: int | None,
    truncate: int,
) -> None:
    """``sec`` None: stamped like a good pose sent with it, so that it reaches the fusion."""
    msg = deserialize_message(frame_cdr(mapping.sec + 0.5), RiskCostMap)
    msg.risk_weight = risk_weight
    if class_costs is not None:
        msg.class_costs = class_costs
    msg.info.height, msg.info.width, msg.info.resolution = height, width, resolution
    msg.labels = np.resize(np.uint8(label), cells).tolist()
    msg.uncertainty = np.resize(np.float32(uncertainty), cells).tolist()
    if sec is None:
        poses = mapping.count('poses')
        mapping.poses.publish(mapping.good_pose(mapping.sec + 0.5))
        mapping.received('poses', poses)
    else:
        msg.header.stamp.sec = sec
    data = serialize_message(msg)
    received, fused = mapping.count('received'), mapping.count('fused')
    mapping.frames.publish(data[: len(data) - truncate])
    mapping.received('received', received)
    impossible = not finite(risk_weight, uncertainty, *(class_costs or [0.0]))
    if truncate or impossible:
        assert mapping.count('fused') == fused  # refused
    mapping.answers()
