"""mapping_node over DDS: a replayed flight becomes one fused map, bad frames are skipped."""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from nav_msgs.msg import Path as PathMsg
from riskaware_nav.msg import CompactRiskCostMap, RiskCostMap
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header
from test_hardening import refusal_at_start_up, set_parameters

from riskaware_nav.io.bags import Frame, read_frames
from riskaware_nav.maps.fusion import quantise_probabilities
from riskaware_nav.maps.grid import MapGeometry, grid_to_image
from riskaware_nav.maps.projection import look_rotation, quaternion_of
from riskaware_nav.nodes.cdr import read_risk_costmap, risk_costmap_cdr
from riskaware_nav.nodes.mapping_table import MAX_FUSED_CELLS
from riskaware_nav.nodes.messages import MAP_QOS, image_msg, image_qos
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, DEFAULT_CLASS_COSTS
from riskaware_nav.synthesis.flight import (
    lawnmower,
    make_world,
    pinhole,
    read_flight,
    write_flight_bag,
)
from ros_harness import FAST_DIAGNOSTICS, NodeProcess, Probe, Processes, diagnostics_of

NORTH_UP = (1.0, 0.0, 0.0, 0.0)  # a nadir camera, image top towards map +y


def header(sec: float, frame_id: str = 'map') -> Header:
    h = Header(frame_id=frame_id)
    h.stamp.sec, h.stamp.nanosec = int(sec), round((sec % 1) * 1e9)
    return h


def pose_msg(sec: float, xyz: tuple[float, ...], q: tuple[float, ...]) -> PoseStamped:
    msg = PoseStamped(header=header(sec))
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = xyz
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = q
    return msg


def camera_info(height: int, width: int, focal: float) -> CameraInfo:
    msg = CameraInfo(header=header(0, 'camera_optical'), height=height, width=width)
    msg.k = [focal, 0.0, (width - 1) / 2, 0.0, focal, (height - 1) / 2, 0.0, 0.0, 1.0]
    return msg


def frame_cdr(
    sec: float,
    risk_weight: float = 8.0,
    class_costs: list[float] | None = None,
    probabilities: np.ndarray | None = None,
) -> bytes:
    """A 60 × 80 per-frame map: road (label 10) with some vegetation, V̂ = 1.

    ``risk_weight``, ``class_costs`` (default: the default class costs) and the 60 × 80 × 12
    ``probabilities`` (default: none) go into the message as they are; its layers are those of
    the default class costs and λ = 8.
    """
    labels = np.full((60, 80), 10, np.uint8)
    labels[:, :20] = 9
    costs = np.asarray(DEFAULT_CLASS_COSTS)
    class_cost = costs[labels].astype(np.float32)
    return risk_costmap_cdr(
        header(sec),
        MapGeometry(60, 80, 0.1, 0.0, 0.0),
        method='dropout',
        measure='cost_std',
        num_samples=5,
        risk_weight=risk_weight,
        class_cost=class_cost,
        uncertainty=np.ones_like(class_cost),
        cost=class_cost + 8.0,
        labels=labels,
        class_names=AEROSCAPES_CLASSES,
        class_costs=costs if class_costs is None else np.asarray(class_costs, np.float32),
        inference_ms=1.0,
        class_probabilities=probabilities,
    )


MAPPING_PARAMS = {
    'area_origin': [0.0, 0.0],
    'area_size': [40.0, 40.0],
    'resolution': 0.5,
    'diagnostics_period': FAST_DIAGNOSTICS,
}
"""mapping_node's parameters in these tests: a 40 m area of 0.5 m cells, /diagnostics at 0.1 s."""


def mapping_params(tmp_path: Path, **extra: object) -> Path:
    params = {**MAPPING_PARAMS, **extra}
    path = tmp_path / 'mapping_node.yaml'
    path.write_text(yaml.safe_dump({'mapping_node': {'ros__parameters': params}}))
    return path


def count_of(diagnostics: list[DiagnosticArray], key: str) -> int:
    """The node's last /diagnostics count of ``key`` (0 before the first)."""
    return int(diagnostics_of(diagnostics).get(key, 0))


def handled(diagnostics: list[DiagnosticArray]) -> int:
    """Frames the node is done with: fused or skipped (a frame waiting for its pose is neither)."""
    counts = diagnostics_of(diagnostics)
    return sum(int(v) for k, v in counts.items() if k == 'fused' or k.startswith('skipped_'))


def counted(
    probe: Probe, node: NodeProcess, diagnostics: list[DiagnosticArray], key: str, n: int
) -> None:
    """Wait until /diagnostics counts at least ``n`` of ``key``: the node has handled them."""
    probe.spin_until(lambda: count_of(diagnostics, key) >= n, 20, f'{n} {key} counted', node)


def publish_counted(
    probe: Probe,
    node: NodeProcess,
    diagnostics: list[DiagnosticArray],
    publisher: Any,
    msg: Any,
    key: str,
) -> None:
    """Publish ``msg`` and wait until /diagnostics counts one more ``key`` (poses, say).

    Every input before it must have been counted already (each is sent this way), so that
    the last count read is the node's.
    """
    before = count_of(diagnostics, key)
    publisher.publish(msg)
    counted(probe, node, diagnostics, key, before + 1)


def publish_handled(
    probe: Probe, node: NodeProcess, diagnostics: list[DiagnosticArray], frames: Any, data: bytes
) -> None:
    """Publish a frame and wait until /diagnostics counts it fused or skipped."""
    before = handled(diagnostics)
    frames.publish(data)
    probe.spin_until(
        lambda: handled(diagnostics) > before, 20, f'frame {before + 1} fused or skipped', node
    )


def camera_inputs(
    probe: Probe, node: NodeProcess, *, compact: bool = False
) -> tuple[Any, Any, list[DiagnosticArray]]:
    """Publishers of frames (full or compact maps) and poses, matched, a CameraInfo counted,
    and the diagnostics."""
    frames = (
        probe.node.create_publisher(CompactRiskCostMap, '/risk_costmap/compact', MAP_QOS)
        if compact
        else probe.node.create_publisher(RiskCostMap, '/risk_costmap/full', MAP_QOS)
    )
    poses = probe.node.create_publisher(PoseStamped, '/uav/camera/pose', 10)
    infos = probe.node.create_publisher(CameraInfo, '/uav/camera/camera_info', 1)
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    for publisher in (frames, poses, infos):
        probe.wait_for_subscriber(publisher, node)
    publish_counted(probe, node, diagnostics, infos, camera_info(60, 80, 50.0), 'camera_infos')
    return frames, poses, diagnostics


def test_bad_frames_are_skipped_and_counted_by_reason_and_good_ones_still_fuse(
    probe: Probe, processes: Processes, tmp_path: Path
) -> None:
    node = processes.ros2_run(
        'mapping_node', '--ros-args', '--params-file', str(mapping_params(tmp_path))
    )
    frames = probe.node.create_publisher(RiskCostMap, '/risk_costmap/full', MAP_QOS)
    poses = probe.node.create_publisher(PoseStamped, '/uav/camera/pose', 10)
    infos = probe.node.create_publisher(CameraInfo, '/uav/camera/camera_info', 1)
    grids = probe.collect(OccupancyGrid, '/fused/risk_costmap', MAP_QOS)
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    for publisher in (frames, poses, infos):
        probe.wait_for_subscriber(publisher, node)

    def send(sec: float, pose: PoseStamped | None = None) -> None:
        """The pose (once counted), then the frame, until /diagnostics counts it handled."""
        if pose is not None:
            publish_counted(probe, node, diagnostics, poses, pose, 'poses')
        publish_handled(probe, node, diagnostics, frames, frame_cdr(sec))

    good = (20.0, 20.0, 30.0)
    zero_focal = camera_info(60, 80, 0.0)
    publish_counted(probe, node, diagnostics, infos, zero_focal, 'camera_infos')
    send(1, pose_msg(1, good, NORTH_UP))  # bad_camera_info
    publish_counted(probe, node, diagnostics, infos, camera_info(60, 80, 50.0), 'camera_infos')
    send(2, pose_msg(2, good, (math.nan, 0.0, 0.0, 1.0)))  # bad_pose: NaN
    send(3, pose_msg(3, good, (0.0, 0.0, 0.0, 2.0)))  # bad_pose: not a unit quaternion
    send(4, pose_msg(4, good, NORTH_UP))  # fused
    send(5, pose_msg(5, (500.0, 20.0, 30.0), NORTH_UP))  # pose_jump: 480 m in 1 s
    send(10)  # no_pose: the nearest is 5 s away
    sky = tuple(quaternion_of(look_rotation(0.0, math.radians(130))))  # 40° above horizontal
    send(11, pose_msg(11, (20.0, 25.0, 30.0), sky))  # no_ground
    send(20, pose_msg(20, (150.0, 150.0, 30.0), NORTH_UP))  # outside_area

    probe.spin_until(lambda: handled(diagnostics) == 8, 20, 'all 8 frames fused or skipped', node)
    probe.spin_until(lambda: bool(grids), 10, 'a fused map', node)
    counts = diagnostics_of(diagnostics)
    assert counts['fused'] == '1'
    assert counts['skipped_bad_camera_info'] == '1'
    assert counts['skipped_bad_pose'] == '2'
    assert counts['skipped_pose_jump'] == '1'
    assert counts['skipped_no_pose'] == '1'
    assert counts['skipped_no_ground'] == '1'
    assert counts['skipped_outside_area'] == '1'
    assert 'outside the area' in counts['last_skip_reason']
    values = grid_to_image(np.asarray(grids[-1].data), 80, 80)
    # The one frame: 80 × 60 px of 0.6 m, centred on (20, 20), covers x 0..40, y 2..38 m.
    assert (values == -1).any() and (values >= 0).sum() == 80 * 72
    assert node.alive()


def test_a_frame_that_sees_no_cell_within_range_is_skipped_as_no_cells(
    probe: Probe, processes: Processes, tmp_path: Path
) -> None:
    params = mapping_params(tmp_path, max_range=10.0)
    node = processes.ros2_run('mapping_node', '--ros-args', '--params-file', str(params))
    frames, poses, diagnostics = camera_inputs(probe, node)
    # Pitched 53° towards +x+y from 30 m: the nearest ground it sees is 12 m away, inside the
    # 10 m range's bounding box but beyond the range.
    ahead = tuple(quaternion_of(look_rotation(math.pi / 4, math.radians(53))))
    for sec, q in ((1, ahead), (2, NORTH_UP)):
        publish_counted(
            probe, node, diagnostics, poses, pose_msg(sec, (20.0, 20.0, 30.0), q), 'poses'
        )
        publish_handled(probe, node, diagnostics, frames, frame_cdr(sec))
    probe.spin_until(
        lambda: diagnostics_of(diagnostics).get('fused') == '1', 20, 'the nadir frame fused', node
    )
    counts = diagnostics_of(diagnostics)
    assert counts['skipped_no_cells'] == '1'
    assert 'within max_range' in counts['last_skip_reason']
    assert node.alive()


def test_odometry_with_the_default_mount_places_frames_like_a_nadir_camera_pose(
    probe: Probe, processes: Processes, tmp_path: Path
) -> None:
    params = mapping_params(tmp_path, pose_source='odometry')
    node = processes.ros2_run('mapping_node', '--ros-args', '--params-file', str(params))
    frames = probe.node.create_publisher(RiskCostMap, '/risk_costmap/full', MAP_QOS)
    odometry = probe.node.create_publisher(Odometry, '/uav/odom', 10)
    infos = probe.node.create_publisher(CameraInfo, '/uav/camera/camera_info', 1)
    grids = probe.collect(OccupancyGrid, '/fused/risk_costmap', MAP_QOS)
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    for publisher in (frames, odometry, infos):
        probe.wait_for_subscriber(publisher, node)
    publish_counted(probe, node, diagnostics, infos, camera_info(60, 80, 50.0), 'camera_infos')
    body = Odometry(header=header(4), child_frame_id='base_link')
    position = body.pose.pose.position
    position.x, position.y, position.z = 20.0, 20.0, 30.0
    body.pose.pose.orientation.z = body.pose.pose.orientation.w = math.sqrt(0.5)  # nose at +y
    publish_counted(probe, node, diagnostics, odometry, body, 'poses')  # odometry counts as poses
    frames.publish(frame_cdr(4))
    probe.spin_until(lambda: bool(grids), 20, 'a fused map', node)
    values = grid_to_image(np.asarray(grids[-1].data), 80, 80)
    # The same footprint as a north-up nadir pose at (20, 20, 30): x 0..40, y 2..38 m; the
    # frame's vegetation (its 20 left columns, 12 m) lies on the west side.
    assert (values >= 0).sum() == 80 * 72
    vegetation = 99 * (5 + 8) / 250  # C = L + λ·V̂ = 5 + 8 · 1, as published
    assert (values[4:76, :16] == round(vegetation)).all()
    assert node.alive()


def test_bad_parameters_are_refused_at_start_up_as_at_run_time_and_the_node_goes_on(
    probe: Probe, processes: Processes, tmp_path: Path
) -> None:
    node = processes.ros2_run(
        'mapping_node', '--ros-args', '--params-file', str(mapping_params(tmp_path))
    )
    start_up = {
        'resolution:=0': 'resolution must be a finite number in [0.001, 1000] m',
        'fusion:=magic': (
            "fusion must be one of latest, min_uncertainty, bayesian, log_probability, got 'magic'"
        ),
        'view_weight:=0.0': 'view_weight must be a finite number in [0.001, 1], got 0.0',
        'area_size:=[1e9, 1e9]': 'area_size must be 2 values, each a finite number in [0.001',
        'area_size:=[10000.0, 10000.0]': (
            f'is 50000 × 50000 cells, must be 1..{MAX_FUSED_CELLS} cells (73 bytes a cell'
        ),
        'max_range:=-1.0': 'max_range must be a finite number in [0.001, 100000] m, got -1.0',
        'area_origin:=[1e300, 1e300]': (
            'area_origin must be 2 values, each a finite number in [-1e+07, 1e+07] m, got'
        ),
        'map_source:=grid': "map_source must be one of full, compact, got 'grid'",
        'sources:=[uav1, uav1]': "sources: 'uav1' is named twice, got ['uav1', 'uav1']",
        "sources:=['uav 1']": "sources: 'uav 1' is not a namespace (letters, digits, _ and /",
    }
    with ThreadPoolExecutor(len(start_up)) as pool:  # each refusal starts a process
        lines = dict(
            zip(
                start_up,
                pool.map(lambda a: refusal_at_start_up('mapping_node', '-p', a), start_up),
                strict=True,
            )
        )
    for arg, text in start_up.items():
        assert text in lines[arg], (arg, lines[arg])

    # Run time: the same table refuses, read-only ones are refused, good values are taken.
    cases = {
        'max_range': (-1.0, lines['max_range:=-1.0'].partition('error: ')[2]),
        'mount_rotation': ([1.0, 1.0, 0.0, 0.0], 'mount_rotation: orientation quaternion'),
        'unknown_cost': (0.0, 'unknown_cost: must be < 0 (+inf) or >= 0.001, got 0.0'),
        'fusion': ('latest', 'read-only parameter: fusion'),
        'resolution': (0.1, 'read-only parameter: resolution'),
        'pose_source': ('odometry', 'read-only parameter: pose_source'),
    }
    for name, (value, reason) in cases.items():
        (result,) = set_parameters(probe, node, 'mapping_node', **{name: value})
        assert not result.successful and reason in result.reason, (name, result.reason)
    results = set_parameters(
        probe, node, 'mapping_node', max_range=40.0, publish_rate=5.0, pose_tolerance=0.2
    )
    assert all(r.successful for r in results), results
    # The new pose_tolerance is applied: a frame 0.15 s from its pose (0.05 s at start-up) fuses.
    frames, poses, diagnostics = camera_inputs(probe, node)
    publish_counted(
        probe, node, diagnostics, poses, pose_msg(1.0, (20.0, 20.0, 30.0), NORTH_UP), 'poses'
    )
    frames.publish(frame_cdr(1.15))
    probe.spin_until(
        lambda: diagnostics_of(diagnostics).get('fused') == '1', 20, 'the frame fused', node
    )
    assert node.alive()


def flight_bag(tmp_path: Path) -> Path:
    world = make_world(3, (40.0, 40.0), 0.25)
    waypoints = lawnmower(world, altitude=20.0, spacing=14.0, step=10.0, margin=12.0, pitch=10.0)
    bag = tmp_path / 'flight'
    write_flight_bag(bag, world, pinhole(48, 64, 70.0), waypoints, seed=3)
    return bag


def test_the_graph_turns_a_replayed_flight_into_a_fused_map_and_a_long_plan(
    probe: Probe, processes: Processes, tmp_path: Path, segmentation_params: Path
) -> None:
    bag = flight_bag(tmp_path)
    flight = read_flight(bag)
    params = yaml.safe_load(segmentation_params.read_text())
    params['segmentation_node']['ros__parameters']['method'] = 'deterministic'
    params['planner_node'] = {'ros__parameters': {'start': [5.0, 30.0], 'map_source': 'full'}}
    params['mapping_node'] = {
        'ros__parameters': {
            'area_origin': [0.0, 0.0],
            'area_size': [40.0, 40.0],
            'resolution': 0.25,
            'fusion': 'bayesian',
            'publish_rate': 5.0,
        }
    }
    params_file = tmp_path / 'graph.yaml'
    params_file.write_text(yaml.safe_dump(params))
    ros_args = ['--ros-args', '--params-file', str(params_file)]
    segmentation = processes.ros2_run('segmentation_node', *ros_args)
    mapping = processes.ros2_run('mapping_node', *ros_args)
    planner = processes.ros2_run(
        'planner_node',
        *ros_args,
        '-r',
        'risk_costmap/full:=fused/risk_costmap/full',
        '-r',
        'risk_costmap:=fused/risk_costmap',
    )
    nodes = (segmentation, mapping, planner)
    images = probe.node.create_publisher(Image, '/uav/camera/image_raw', image_qos('reliable'))
    poses = probe.node.create_publisher(PoseStamped, '/uav/camera/pose', 100)
    infos = probe.node.create_publisher(CameraInfo, '/uav/camera/camera_info', 1)
    goals = probe.node.create_publisher(PoseStamped, '/goal_pose', 10)
    per_frame = probe.collect(RiskCostMap, '/risk_costmap/full', MAP_QOS)
    fused: list[bytes] = []
    probe.node.create_subscription(
        RiskCostMap, '/fused/risk_costmap/full', fused.append, MAP_QOS, raw=True
    )
    plans = probe.collect(PathMsg, '/plan')
    for publisher in (images, poses, infos, goals):
        probe.wait_for_subscriber(publisher, *nodes, timeout=60)
    probe.spin_until(  # the probe and mapping_node: no frame is published before it listens
        lambda: probe.node.count_subscribers('/risk_costmap/full') >= 2, 20, 'mapping_node', *nodes
    )
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    camera = flight.camera
    info = camera_info(camera.height, camera.width, camera.fx)
    publish_counted(probe, mapping, diagnostics, infos, info, 'camera_infos')
    frames = list(read_frames(bag))

    def send(frame: Frame) -> None:
        assert frame.image is not None and frame.stamp_ns is not None
        (x, y, z), q = flight.poses[frame.stamp_ns]
        sec = frame.stamp_ns / 1e9
        poses.publish(pose_msg(sec, (x, y, z), q))
        images.publish(image_msg(header(sec, 'camera_optical'), frame.image, 'rgb8'))

    # The first frame, until mapping_node counts its map received: segmentation_node →
    # mapping_node is matched (DDS discovery; the map is transient local, so it arrives once
    # they are); then every frame, one at a time.
    send(frames[0])
    probe.spin_until(
        lambda: count_of(diagnostics, 'received') >= 1, 60, 'the first map received', *nodes
    )
    for count, frame in enumerate(frames, start=len(per_frame) + 1):
        send(frame)
        probe.spin_until(lambda n=count: len(per_frame) >= n, 30, f'frame {count}', *nodes)

    def coverage() -> float:
        if not fused:
            return 0.0
        last = read_risk_costmap(fused[-1])
        return float(np.isfinite(np.asarray(last.cost)).mean())

    probe.spin_until(lambda: coverage() > 0.8, 20, 'the fused map to cover the area', *nodes)
    last = read_risk_costmap(fused[-1])
    assert (last.info.width, last.info.height) == (160, 160)
    assert last.header.stamp.sec * 10**9 + last.header.stamp.nanosec == frames[-1].stamp_ns
    goal = PoseStamped(header=header(0))
    goal.pose.position.x, goal.pose.position.y = 35.0, 8.0  # 37 m: more than a frame spans
    goal.pose.orientation.w = 1.0
    goals.publish(goal)
    probe.spin_until(lambda: bool(plans), 20, 'a plan on the fused map', *nodes)
    path = plans[-1]
    first, end = path.poses[0].pose.position, path.poses[-1].pose.position
    assert math.dist((first.x, first.y), (5.0, 30.0)) < 0.5
    assert math.dist((end.x, end.y), (35.0, 8.0)) < 0.5
    assert all(n.alive() for n in nodes)


def fused_when(
    probe: Probe, node: NodeProcess, diagnostics: list[DiagnosticArray], n: int
) -> None:
    """Wait until /diagnostics counts ``n`` frames fused."""
    probe.spin_until(
        lambda: diagnostics_of(diagnostics).get('fused') == str(n), 20, f'{n} frames fused', node
    )


def fuse_one(
    probe: Probe,
    node: NodeProcess,
    inputs: tuple[Any, Any, list[DiagnosticArray]],
    fused: list[Any],
    pose: Any,
    frame: bytes,
    n: int,
) -> Any:
    """Send a pose (once counted) and its frame; the fused map once it is the ``n``-th fused."""
    frames, poses, diagnostics = inputs
    publish_counted(probe, node, diagnostics, poses, pose, 'poses')
    frames.publish(frame)
    fused_when(probe, node, diagnostics, n)
    sec = pose.header.stamp.sec
    probe.spin_until(
        lambda: bool(fused) and fused[-1].header.stamp.sec == sec,
        10,
        f'the fused map of frame {n}',
        node,
    )
    return fused[-1]


def first_fused(probe: Probe, node: NodeProcess, inputs: tuple[Any, Any, Any]) -> dict[str, str]:
    """Send a good pose and (once it is counted) frame at 1 s; the /diagnostics once it is fused.

    camera_inputs has had its CameraInfo counted: the frame is placed.
    """
    frames, poses, diagnostics = inputs
    publish_counted(
        probe, node, diagnostics, poses, pose_msg(1, (20.0, 20.0, 30.0), NORTH_UP), 'poses'
    )
    frames.publish(frame_cdr(1))
    probe.spin_until(
        lambda: diagnostics_of(diagnostics).get('fused') == '1', 30, 'the first frame fused', node
    )
    return diagnostics_of(diagnostics)


BAD_FRAMES: dict[str, tuple[list[dict[str, Any]], str]] = {
    'risk_weight': (
        [{'risk_weight': math.nan}, {'risk_weight': -1.0}, {'risk_weight': math.inf}],
        'risk_weight must be a finite number in [0, 1e+06], got nan',
    ),
    'class_costs': (
        [{'class_costs': [math.nan] * 12}],
        'class cost 0 must be in (0, 1e+06] or +inf (not traversable), got nan (12 of 12 bad)',
    ),
}


@pytest.mark.parametrize('field', sorted(BAD_FRAMES))
def test_a_frame_with_a_bad_risk_weight_or_class_costs_is_refused_and_the_map_kept(
    probe: Probe, processes: Processes, tmp_path: Path, field: str
) -> None:
    node = processes.ros2_run(
        'mapping_node', '--ros-args', '--params-file', str(mapping_params(tmp_path))
    )
    fused: list[bytes] = []
    probe.node.create_subscription(
        RiskCostMap, '/fused/risk_costmap/full', fused.append, MAP_QOS, raw=True
    )
    frames, poses, diagnostics = inputs = camera_inputs(probe, node)
    good = (20.0, 20.0, 30.0)

    def send(sec: float, **fields: Any) -> None:
        """The pose (once counted), then the frame, until /diagnostics counts it handled."""
        publish_counted(probe, node, diagnostics, poses, pose_msg(sec, good, NORTH_UP), 'poses')
        publish_handled(probe, node, diagnostics, frames, frame_cdr(sec, **fields))

    first_fused(probe, node, inputs)
    bad, reason = BAD_FRAMES[field]
    for sec, fields in enumerate(bad, start=2):
        send(sec, **fields)
    probe.spin_until(
        lambda: diagnostics_of(diagnostics).get('skipped_bad_values') == str(len(bad)),
        20,
        'the bad frames refused',
        node,
    )
    send(10)
    fused_when(probe, node, diagnostics, 2)
    probe.spin_until(
        lambda: bool(fused) and read_risk_costmap(fused[-1]).header.stamp.sec == 10,
        20,
        'the map of frame 10',
        node,
    )
    last = read_risk_costmap(fused[-1])
    assert last.risk_weight == 8.0
    assert not np.isnan(np.asarray(last.cost)).any()
    assert not np.isnan(np.asarray(last.class_costs)).any()
    assert reason in node.output
    assert node.alive()


def test_poses_in_another_frame_or_with_bad_stamps_are_refused_and_jumps_still_caught(
    probe: Probe, processes: Processes, tmp_path: Path
) -> None:
    params = mapping_params(tmp_path, area_size=[200.0, 200.0])
    node = processes.ros2_run('mapping_node', '--ros-args', '--params-file', str(params))
    frames, poses, diagnostics = inputs = camera_inputs(probe, node)
    good = (20.0, 20.0, 30.0)
    before = first_fused(probe, node, inputs)
    future = pose_msg(0, good, NORTH_UP)
    future.header.stamp.sec = 2**31 - 1
    unset = pose_msg(0, good, NORTH_UP)
    malformed = pose_msg(3, good, NORTH_UP)
    malformed.header.stamp.nanosec = 10**9
    odom = pose_msg(3, good, NORTH_UP)
    odom.header.frame_id = 'odom'
    for msg in (future, unset, malformed, odom):
        publish_counted(probe, node, diagnostics, poses, msg, 'poses')
    jump = pose_msg(1.1, (100.0, 20.0, 30.0), NORTH_UP)  # 80 m in 0.1 s
    publish_counted(probe, node, diagnostics, poses, jump, 'poses')
    frames.publish(frame_cdr(1.1))
    probe.spin_until(
        lambda: diagnostics_of(diagnostics).get('skipped_pose_jump') == '1',
        20,
        'the frame on the jump skipped',
        node,
    )
    publish_counted(probe, node, diagnostics, poses, pose_msg(5, good, NORTH_UP), 'poses')
    frames.publish(frame_cdr(5))
    fused_when(probe, node, diagnostics, 2)
    counts = diagnostics_of(diagnostics)
    assert counts['refused_pose_bad_stamp'] == '3'
    assert counts['refused_pose_wrong_frame'] == '1'
    assert counts['refused_pose_pose_jump'] == '1'
    assert int(counts['poses']) - int(before['poses']) == 6
    assert int(counts['bad_poses']) - int(before['bad_poses']) == 5
    out = node.output
    assert "in frame 'odom', the area is in 'map'" in out
    assert 's after the clock' in out and 'more than 30 s' in out
    assert node.alive()


def test_diagnostics_come_every_diagnostics_period(
    probe: Probe, processes: Processes, tmp_path: Path
) -> None:
    node = processes.ros2_run(
        'mapping_node', '--ros-args', '--params-file', str(mapping_params(tmp_path))
    )
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')

    def stamps() -> list[float]:
        """The stamps (the node's clock) of mapping_node's statuses, in s."""
        return [
            d.header.stamp.sec + 1e-9 * d.header.stamp.nanosec
            for d in diagnostics
            if any(s.name == 'riskaware_nav: mapping_node' for s in d.status)
        ]

    probe.spin_until(lambda: len(stamps()) >= 8, 20, 'eight /diagnostics', node)
    gaps = np.diff(stamps()[:8])  # at the 1 s default: 1 s
    assert np.median(gaps) == pytest.approx(FAST_DIAGNOSTICS, abs=0.05), gaps


def test_a_skipped_frame_turns_diagnostics_warn_for_the_window_then_a_fused_one_makes_it_ok(
    probe: Probe, processes: Processes, tmp_path: Path
) -> None:
    params = mapping_params(tmp_path, diagnostics_window=2.0)
    node = processes.ros2_run('mapping_node', '--ros-args', '--params-file', str(params))
    frames, poses, diagnostics = camera_inputs(probe, node)

    def level_after(seen: int, level: bytes) -> dict[str, str] | None:
        """The values of the first mapping_node status at ``level`` after ``seen`` arrays."""
        return next(
            (
                {kv.key: kv.value for kv in s.values}
                for d in diagnostics[seen:]
                for s in d.status
                if s.name == 'riskaware_nav: mapping_node' and s.level == level
            ),
            None,
        )

    assert level_after(0, DiagnosticStatus.OK) is not None  # the CameraInfo's status
    seen = len(diagnostics)
    publish_handled(probe, node, diagnostics, frames, frame_cdr(1, risk_weight=math.nan))
    probe.spin_until(
        lambda: level_after(seen, DiagnosticStatus.WARN) is not None, 20, 'WARN', node
    )
    warn = level_after(seen, DiagnosticStatus.WARN)
    assert warn is not None and warn['skipped_bad_values'] == '1' and warn['recent_skipped'] == '1'
    seen = len(diagnostics)
    publish_counted(
        probe, node, diagnostics, poses, pose_msg(2, (20.0, 20.0, 30.0), NORTH_UP), 'poses'
    )
    publish_handled(probe, node, diagnostics, frames, frame_cdr(2))
    probe.spin_until(lambda: level_after(seen, DiagnosticStatus.OK) is not None, 20, 'OK', node)
    ok = level_after(seen, DiagnosticStatus.OK)
    assert ok is not None and ok['skipped_bad_values'] == '1' and ok['recent_skipped'] == '0'
    probe.spin_until(lambda: count_of(diagnostics, 'fused') == 1, 20, 'the frame fused', node)


def test_log_probability_fusion_grows_sure_over_agreeing_frames_and_skips_a_frame_without_them(
    probe: Probe, processes: Processes, tmp_path: Path
) -> None:
    params = mapping_params(tmp_path, fusion='log_probability', view_weight=0.5)
    node = processes.ros2_run('mapping_node', '--ros-args', '--params-file', str(params))
    fused = probe.collect(RiskCostMap, '/fused/risk_costmap/full', MAP_QOS)
    frames, poses, diagnostics = camera_inputs(probe, node)
    probabilities = np.zeros((60, 80, 12), np.float32)
    probabilities[..., 10], probabilities[..., 9] = 0.7, 0.3  # road, some say vegetation
    spreads = []
    for sec in (1, 2, 3):
        pose = pose_msg(sec, (20.0, 20.0, 30.0), NORTH_UP)
        frame = frame_cdr(sec, probabilities=probabilities)
        last = fuse_one(probe, node, (frames, poses, diagnostics), fused, pose, frame, sec)
        labels = grid_to_image(np.asarray(last.labels), 80, 80)
        assert (labels[10:70, 10:70] == 10).all()  # the probabilities' class, not the labels'
        spreads.append(float(grid_to_image(np.asarray(last.uncertainty), 80, 80)[40, 40]))
    # V̂ = std of the class cost under the posterior ∝ q^(τ n): q the quanta of 0.7 and 0.3,
    # the other classes' 0 counting as a quarter quantum.
    q = np.maximum(quantise_probabilities(probabilities[0, 0]), 0.25)
    costs = DEFAULT_CLASS_COSTS.astype(np.float64)
    for n, spread in enumerate(spreads, 1):
        p = q ** (0.5 * n) / (q ** (0.5 * n)).sum()
        expected = math.sqrt(p @ (costs - p @ costs) ** 2)
        assert spread == pytest.approx(expected, rel=1e-4)
    assert spreads[0] > spreads[1] > spreads[2]

    publish_counted(
        probe, node, diagnostics, poses, pose_msg(4, (20.0, 20.0, 30.0), NORTH_UP), 'poses'
    )
    publish_handled(probe, node, diagnostics, frames, frame_cdr(4))  # without probabilities
    counts = diagnostics_of(diagnostics)
    assert counts['skipped_bad_values'] == '1' and counts['fused'] == '3'
    assert (
        '0 class_probabilities, log_probability fusion needs one per cell'
        in (counts['last_skip_reason'])
    )
    assert node.alive()


def test_a_rolling_window_follows_the_uav_beyond_area_origin_and_keeps_its_size(
    probe: Probe, processes: Processes, tmp_path: Path
) -> None:
    params = mapping_params(tmp_path, rolling_window=True, fusion='log_probability')
    node = processes.ros2_run('mapping_node', '--ros-args', '--params-file', str(params))
    fused = probe.collect(RiskCostMap, '/fused/risk_costmap/full', MAP_QOS)
    frames, poses, diagnostics = camera_inputs(probe, node)
    probabilities = np.zeros((60, 80, 12), np.float32)
    probabilities[..., 10] = 1.0
    # Far outside the fixed area [0, 40] m: a fixed map would skip both as outside_area.
    for n, (sec, x, y) in enumerate([(1, 100.0, 100.0), (20, 300.0, -50.0)], 1):  # 13 m/s
        pose, frame = (
            pose_msg(sec, (x, y, 30.0), NORTH_UP),
            frame_cdr(sec, probabilities=probabilities),
        )
        info = fuse_one(probe, node, (frames, poses, diagnostics), fused, pose, frame, n).info
        assert (info.width, info.height, info.resolution) == (80, 80, 0.5)
        # Centred on the UAV: its cell is the window's centre cell.
        assert (info.origin.position.x, info.origin.position.y) == (x - 20.0, y - 20.0)
        labels = grid_to_image(np.asarray(fused[-1].labels), 80, 80)
        assert (labels[10:70, 10:70] == 10).all()
    assert count_of(diagnostics, 'skipped_outside_area') == 0 and node.alive()
