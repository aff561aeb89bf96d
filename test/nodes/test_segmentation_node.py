"""segmentation_node over DDS, in its own process, with real (tiny) checkpoints."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import OccupancyGrid
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import serialize_message
from riskaware_nav.msg import CompactRiskCostMap, RiskCostMap
from sensor_msgs.msg import CameraInfo, CompressedImage, Image

from riskaware_nav.maps.compact import cost_error_bound
from riskaware_nav.maps.grid import grid_to_image
from riskaware_nav.nodes.cdr import read_compact_risk_costmap
from riskaware_nav.nodes.messages import MAP_QOS, compact_costmap_cost, costmap_layer, image_qos
from ros_harness import NodeProcess, Probe, Processes, resolve_executable, ros_env

FIXTURE_FRAME = Path(__file__).resolve().parents[1] / 'fixtures/aeroscapes/frame_852x480.jpg'


def scene(height: int = 48, width: int = 64, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    image = np.zeros((height, width, 3), np.uint8)
    image[:, : width // 2] = (60, 140, 50)
    image[:, width // 2 :] = (120, 120, 120)
    return np.clip(image + rng.integers(0, 30, image.shape), 0, 255).astype(np.uint8)


def image_msg(pixels: np.ndarray, encoding: str, sec: int) -> Image:
    converted = {
        'rgb8': pixels,
        'bgr8': cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR),
        'rgba8': cv2.cvtColor(pixels, cv2.COLOR_RGB2RGBA),
        'bgra8': cv2.cvtColor(pixels, cv2.COLOR_RGB2BGRA),
        'mono8': cv2.cvtColor(pixels, cv2.COLOR_RGB2GRAY),
    }[encoding]
    msg = Image(encoding=encoding, height=pixels.shape[0], width=pixels.shape[1])
    msg.header.stamp = Time(sec=sec, nanosec=17)
    msg.step = int(converted.strides[0])
    msg.data = np.ascontiguousarray(converted).tobytes()
    return msg


def compressed_msg(pixels: np.ndarray, fmt: str, sec: int) -> CompressedImage:
    ok, data = cv2.imencode(f'.{fmt}', cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR))
    assert ok
    msg = CompressedImage(format=fmt, data=data.tobytes())
    msg.header.stamp = Time(sec=sec)
    return msg


class Graph:
    """The probe's publishers and subscriptions around one segmentation_node."""

    def __init__(self, probe: Probe, node: NodeProcess, qos: Any = None) -> None:
        self.probe, self.node = probe, node
        qos = qos or image_qos('reliable', depth=10)
        self.images = probe.node.create_publisher(Image, '/uav/camera/image_raw', qos)
        self.compressed = probe.node.create_publisher(
            CompressedImage, '/uav/camera/image_raw/compressed', qos
        )
        self.maps = probe.collect(RiskCostMap, '/risk_costmap/full', MAP_QOS)
        self.grids = probe.collect(OccupancyGrid, '/risk_costmap', MAP_QOS)
        self.compacts: list[bytes] = []
        probe.node.create_subscription(
            CompactRiskCostMap, '/risk_costmap/compact', self.compacts.append, MAP_QOS, raw=True
        )
        probe.wait_for_node('segmentation_node', node, timeout=60)
        probe.wait_for_subscriber(self.images, node)
        probe.wait_for_subscriber(self.compressed, node)

    def result(self, publish: Any, sec: int, timeout: float = 30.0) -> RiskCostMap:
        """Publish until the map with that stamp comes back (input is depth 1, lossy)."""
        for _ in range(int(timeout)):
            publish()
            try:
                self.probe.spin_until(
                    lambda: any(m.header.stamp.sec == sec for m in self.maps), 1.0, '', self.node
                )
                break
            except AssertionError:
                if not self.node.alive():
                    raise
        return next(m for m in self.maps if m.header.stamp.sec == sec)

    def set_parameters(self, **values: Any) -> list[Any]:
        client = self.probe.node.create_client(SetParameters, '/segmentation_node/set_parameters')
        request = SetParameters.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        )
        response = self.probe.call(client, request, self.node)
        return list(response.results)


def segmentation_counts(diagnostics: list[DiagnosticArray]) -> dict[str, int]:
    """The counts of the last segmentation_node status received ({} before the first)."""
    statuses = [s for d in diagnostics for s in d.status if s.name.endswith('segmentation_node')]
    if not statuses:
        return {}
    return {kv.key: int(kv.value) for kv in statuses[-1].values if kv.key != 'inference_ms'}


def start(processes: Processes, params: Path) -> NodeProcess:
    return processes.ros2_run('segmentation_node', '--ros-args', '--params-file', str(params))


def check_costmap(msg: RiskCostMap, height: int, width: int) -> None:
    assert (msg.info.height, msg.info.width) == (height, width)
    assert msg.header.frame_id == 'map'
    assert msg.info.resolution == pytest.approx(0.5)
    class_cost = np.asarray(msg.class_cost)
    uncertainty = np.asarray(msg.uncertainty)
    cost = np.asarray(msg.cost)
    labels = np.frombuffer(bytes(msg.labels), np.uint8)
    assert class_cost.size == uncertainty.size == cost.size == labels.size == height * width
    assert labels.max() < 12 and np.all(uncertainty >= 0)
    np.testing.assert_allclose(cost, class_cost + msg.risk_weight * uncertainty, rtol=1e-5)
    np.testing.assert_array_equal(class_cost, np.asarray(msg.class_costs)[labels])


def test_every_encoding_and_both_compressed_formats(
    probe: Probe, processes: Processes, segmentation_params: Path
) -> None:
    graph = Graph(probe, start(processes, segmentation_params))
    pixels = scene()
    for sec, encoding in enumerate(('rgb8', 'bgr8', 'rgba8', 'bgra8', 'mono8'), start=1):
        msg = image_msg(pixels, encoding, sec)
        result = graph.result(lambda msg=msg: graph.images.publish(msg), sec)
        assert result.header.stamp.nanosec == 17
        assert result.method == 'dropout' and result.num_samples == 5
        assert result.risk_weight == pytest.approx(8.0)
        check_costmap(result, 48, 64)
    for sec, fmt in ((11, 'jpeg'), (12, 'png')):
        msg = compressed_msg(pixels, 'jpg' if fmt == 'jpeg' else fmt, sec)
        msg.format = fmt
        check_costmap(graph.result(lambda msg=msg: graph.compressed.publish(msg), sec), 48, 64)
    # bgr8 and rgb8 of the same picture give the same map (colour order handled)
    rgb, bgr = (next(m for m in graph.maps if m.header.stamp.sec == s) for s in (1, 2))
    assert bytes(rgb.labels) == bytes(bgr.labels)
    # the OccupancyGrid carries the same stamp, values 0..100, and a late subscriber gets it
    probe.spin_until(lambda: any(g.header.stamp.sec == 12 for g in graph.grids), 10, 'grid')
    late = probe.collect(OccupancyGrid, '/risk_costmap', MAP_QOS)
    probe.wait_for_messages(late, 1, graph.node)
    values = np.asarray(late[0].data)
    assert late[0].header.stamp.sec == 12
    assert values.min() >= 0 and values.max() <= 100
    # the compact map of a frame decodes to its full map's C within the documented bound (each
    # map has its own keep-last-1 publisher and subscription: compare the frames both kept)
    probe.spin_until(lambda: bool(graph.compacts), 10, 'a compact map')
    compacts = {m.header.stamp.sec: m for m in map(read_compact_risk_costmap, graph.compacts)}
    both = [full for full in graph.maps if full.header.stamp.sec in compacts]
    assert both
    for full in both:
        compact = compacts[full.header.stamp.sec]
        assert compact.layers.compression == 'zlib'
        exact, decoded = costmap_layer(full, 'cost'), compact_costmap_cost(compact)
        bound = cost_error_bound(compact.layers.uncertainty_step, compact.risk_weight)
        assert 0 < np.abs(decoded - exact).max() <= bound * (1 + 1e-4) + 1e-4


def test_runtime_parameters_take_effect_and_bad_values_are_rejected(
    probe: Probe, processes: Processes, segmentation_params: Path
) -> None:
    graph = Graph(probe, start(processes, segmentation_params))
    pixels = scene(seed=3)
    results = graph.set_parameters(risk_weight=0.0, method='bootstrap', num_bootstraps=2)
    assert all(r.successful for r in results), results
    m = graph.result(lambda: graph.images.publish(image_msg(pixels, 'rgb8', 1)), 1)
    assert (m.method, m.num_samples, m.risk_weight) == ('bootstrap', 2, 0.0)
    np.testing.assert_array_equal(np.asarray(m.cost), np.asarray(m.class_cost))
    assert np.asarray(m.uncertainty).max() > 0  # two different members disagree somewhere
    results = graph.set_parameters(method='deterministic', risk_weight=4.0)
    assert all(r.successful for r in results)
    m = graph.result(lambda: graph.images.publish(image_msg(pixels, 'rgb8', 2)), 2)
    assert m.method == 'deterministic' and np.asarray(m.uncertainty).max() == 0
    for bad, reason in (
        ({'num_samples': 0}, 'num_samples'),
        ({'risk_weight': -1.0}, 'risk_weight'),
        ({'method': 'guess'}, 'method'),
        ({'num_bootstraps': 9}, 'num_bootstraps'),
        ({'device': 'cpu'}, 'read-only'),
    ):
        (result,) = graph.set_parameters(**bad)
        assert not result.successful and reason in result.reason, (bad, result.reason)
    costs = [float(c) for c in range(1, 13)]
    assert graph.set_parameters(class_costs=costs, non_traversable=['Road'])[0].successful
    m = graph.result(lambda: graph.images.publish(image_msg(pixels, 'rgb8', 3)), 3)
    assert list(m.class_costs)[:10] == costs[:10] and math.isinf(m.class_costs[10])


def test_bad_frames_are_reported_and_the_next_good_frame_works(
    probe: Probe, processes: Processes, segmentation_params: Path
) -> None:
    graph = Graph(probe, start(processes, segmentation_params))
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    info_pub = probe.node.create_publisher(CameraInfo, '/uav/camera/camera_info', 1)
    pixels = scene()
    wrong_encoding = image_msg(pixels, 'rgb8', 1)
    wrong_encoding.encoding = '16UC1'
    short = image_msg(pixels, 'rgb8', 2)
    short.data = short.data[:-5]
    empty = Image(encoding='rgb8', height=0, width=0, step=0)
    corrupt = compressed_msg(pixels, 'jpg', 4)
    corrupt.format = 'jpeg'
    corrupt.data = corrupt.data[: len(corrupt.data) // 3]
    probe.wait_for_subscriber(info_pub, graph.node)
    info_pub.publish(CameraInfo(width=64, height=48))  # fx = 0: wrong
    for msg in (wrong_encoding, short, empty):
        graph.images.publish(msg)
    graph.images.publish(serialize_message(image_msg(pixels, 'rgb8', 3))[:100])  # truncated
    graph.compressed.publish(corrupt)
    good = graph.result(lambda: graph.images.publish(image_msg(pixels, 'rgb8', 9)), 9)
    check_costmap(good, 48, 64)
    assert {m.header.stamp.sec for m in graph.maps} == {9}  # nothing garbage was published

    def bad_count() -> int:
        values = [
            int(kv.value)
            for d in diagnostics
            for s in d.status
            for kv in s.values
            if kv.key == 'bad_input'
        ]
        return max(values, default=0)

    probe.spin_until(lambda: bad_count() >= 6, 10, 'diagnostics: 6 bad inputs', graph.node)
    assert 'unsupported image encoding' in graph.node.output
    assert 'unreadable Image message: message truncated' in graph.node.output
    assert graph.node.alive()


def test_a_bad_frame_turns_diagnostics_warn_for_the_window_then_good_frames_make_it_ok(
    probe: Probe, processes: Processes, segmentation_params: Path
) -> None:
    node = processes.ros2_run(
        'segmentation_node',
        '--ros-args',
        *('--params-file', str(segmentation_params), '-p', 'diagnostics_window:=2.0'),
    )
    graph = Graph(probe, node)
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    pixels = scene()

    def status_after(seen: int, level: bytes) -> DiagnosticStatus | None:
        """The first segmentation_node status at ``level`` received after ``seen`` arrays."""
        return next(
            (
                s
                for d in diagnostics[seen:]
                for s in d.status
                if s.name.endswith('segmentation_node') and s.level == level
            ),
            None,
        )

    graph.result(lambda: graph.images.publish(image_msg(pixels, 'rgb8', 1)), 1)
    probe.spin_until(lambda: status_after(0, DiagnosticStatus.OK) is not None, 20, 'OK', node)
    seen = len(diagnostics)
    wrong_encoding = image_msg(pixels, 'rgb8', 2)
    wrong_encoding.encoding = '16UC1'
    graph.images.publish(wrong_encoding)
    probe.spin_until(
        lambda: status_after(seen, DiagnosticStatus.WARN) is not None, 20, 'WARN', node
    )
    warn = status_after(seen, DiagnosticStatus.WARN)
    assert warn is not None and '1 problems in the last 2 s' in warn.message, warn
    assert 'unsupported image encoding' in warn.message
    seen = len(diagnostics)
    graph.result(lambda: graph.images.publish(image_msg(pixels, 'rgb8', 3)), 3)
    probe.spin_until(
        lambda: status_after(seen, DiagnosticStatus.OK) is not None, 20, 'OK again', node
    )
    ok = status_after(seen, DiagnosticStatus.OK)
    assert ok is not None
    values = {kv.key: kv.value for kv in ok.values}
    assert values['bad_input'] == '1' and values['recent_problems'] == '0'  # counts stay


def test_large_frames_over_best_effort_dds_and_the_real_aeroscapes_frame(
    probe: Probe, processes: Processes, tiny_weights: dict[str, Any], tmp_path: Path
) -> None:
    import yaml

    params = tmp_path / 'params.yaml'
    params.write_text(
        yaml.safe_dump(
            {
                'segmentation_node': {
                    'ros__parameters': {**tiny_weights, 'num_bootstraps': 3, 'resolution': 0.5}
                }
            }
        )
    )
    graph = Graph(probe, start(processes, params), qos=qos_profile_sensor_data)
    big = scene(720, 1280)
    m = graph.result(lambda: graph.images.publish(image_msg(big, 'rgb8', 1)), 1)
    check_costmap(m, 720, 1280)
    real = cv2.cvtColor(cv2.imread(str(FIXTURE_FRAME)), cv2.COLOR_BGR2RGB)
    m = graph.result(lambda: graph.images.publish(image_msg(real, 'rgb8', 2)), 2)
    check_costmap(m, 480, 852)


def test_debug_images_when_subscribed(
    probe: Probe, processes: Processes, segmentation_params: Path
) -> None:
    graph = Graph(probe, start(processes, segmentation_params))
    topics = {
        'labels': 'mono8',
        'colour': 'rgb8',
        'uncertainty': '32FC1',
        'uncertainty/heat_map': 'rgb8',
        'overlay': 'rgb8',
    }
    received = {t: probe.collect(Image, f'/segmentation/{t}') for t in topics}
    # The node publishes a frame's debug images to the subscribers it has matched by then
    # (DDS discovery, which the probe cannot see from its side): a frame, and once its map
    # is back another, until every topic has had an image.
    for sec in range(1, 11):
        graph.result(lambda s=sec: graph.images.publish(image_msg(scene(), 'rgb8', s)), sec)
        if all(received.values()):
            break
    for topic, encoding in topics.items():
        msg = probe.wait_for_messages(received[topic], 1, graph.node)[0]
        assert (msg.encoding, msg.height, msg.width) == (encoding, 48, 64), topic


def test_a_missing_checkpoint_is_a_clear_error_and_a_non_zero_exit(tmp_path: Path) -> None:
    missing = tmp_path / 'nope.pt'
    result = subprocess.run(
        [
            str(resolve_executable('segmentation_node')),
            '--ros-args',
            '-p',
            f'dropout_checkpoint:={missing}',
        ],
        env=ros_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode != 0
    assert str(missing) in result.stderr
    assert 'Traceback' not in result.stderr + result.stdout


def test_occupancy_grid_rows_follow_the_image_rows(
    probe: Probe, processes: Processes, segmentation_params: Path
) -> None:
    graph = Graph(probe, start(processes, segmentation_params))
    m = graph.result(lambda: graph.images.publish(image_msg(scene(), 'rgb8', 1)), 1)
    probe.spin_until(lambda: any(g.header.stamp.sec == 1 for g in graph.grids), 10, 'grid')
    grid = next(g for g in graph.grids if g.header.stamp.sec == 1)
    cost = grid_to_image(np.asarray(m.cost), 48, 64)
    values = grid_to_image(np.asarray(grid.data), 48, 64)
    order = np.argsort(cost, axis=None, kind='stable')
    assert np.all(np.diff(values.reshape(-1)[order].astype(int)) >= 0)  # monotonic in C


def test_a_burst_of_frames_is_dropped_to_the_newest_and_counted(
    probe: Probe, processes: Processes, segmentation_params: Path
) -> None:
    graph = Graph(probe, start(processes, segmentation_params))
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    frames = [image_msg(scene(720, 1280, seed=k), 'rgb8', k + 1) for k in range(12)]
    for msg in frames:
        graph.images.publish(msg)

    def counts() -> dict[str, int]:
        return segmentation_counts(diagnostics[seen:])

    def settled() -> bool:
        if len(diagnostics) <= seen:
            return False
        c = counts()
        return c['received'] >= 2 and c['processed'] + c['dropped'] == c['received']

    # The newest frame is never dropped (keep last, here and in the node's slot): once its map
    # is back, every frame that reaches the node has; a /diagnostics after that counts them all.
    probe.spin_until(
        lambda: any(m.header.stamp.sec == len(frames) for m in graph.maps),
        60,
        'the map of the last frame',
        graph.node,
    )
    seen = len(diagnostics)
    probe.spin_until(settled, 60, 'every frame processed or counted as dropped', graph.node)
    assert counts()['dropped'] >= 1, counts()
    stamps = [m.header.stamp.sec for m in graph.maps]
    assert stamps == sorted(stamps) and len(stamps) == counts()['processed']


def test_resolution_from_camera_info_and_altitude_and_remapped_topics(
    probe: Probe, processes: Processes, segmentation_params: Path
) -> None:
    node = processes.ros2_run(
        'segmentation_node',
        '--ros-args',
        '--params-file',
        str(segmentation_params),
        '-p',
        'altitude:=20.0',
        '-p',
        'map_size:=[24, 32]',
        '-r',
        'uav/camera/camera_info:=/drone/info',
    )
    graph = Graph(probe, node)
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    info_pub = probe.node.create_publisher(CameraInfo, '/drone/info', 1)
    probe.wait_for_subscriber(info_pub, node)
    info = CameraInfo(width=128, height=96)
    info.k[0] = 200.0  # fx for a 128-px-wide image: 100 px at our 64-px width
    info_pub.publish(info)
    probe.spin_until(
        lambda: segmentation_counts(diagnostics).get('camera_infos', 0) >= 1,
        20,
        'the CameraInfo counted',
        node,
    )
    m = graph.result(lambda: graph.images.publish(image_msg(scene(), 'rgb8', 1)), 1)
    assert (m.info.height, m.info.width) == (24, 32)
    # ground sample distance 20 m / 100 px = 0.2 m per image pixel; a map cell is 2 pixels
    assert m.info.resolution == pytest.approx(0.4)


def test_a_map_nobody_subscribes_to_waits_unsent_for_its_first_subscriber(
    probe: Probe, processes: Processes, segmentation_params: Path
) -> None:
    node = start(processes, segmentation_params)
    images = probe.node.create_publisher(Image, '/uav/camera/image_raw', image_qos('reliable'))
    maps = probe.collect(RiskCostMap, '/risk_costmap/full', MAP_QOS)  # no grid, no compact
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    probe.wait_for_node('segmentation_node', node, timeout=60)
    probe.wait_for_subscriber(images, node)
    for sec in (1, 2):  # a map is sent to the subscribers matched by then: until one is back
        images.publish(image_msg(scene(), 'rgb8', sec))
        probe.spin_until(lambda s=sec: any(m.header.stamp.sec == s for m in maps), 30, '', node)
    probe.spin_until(
        lambda: segmentation_counts(diagnostics).get('processed') == 2, 10, 'both counted', node
    )
    counts = segmentation_counts(diagnostics)
    assert counts['bytes_full'] > 0, counts
    assert counts['bytes_compact'] == counts['bytes_grid'] == 0, counts  # never serialized
    # A subscriber that comes later gets the last frame's maps, no new frame needed.
    compacts: list[bytes] = []
    probe.node.create_subscription(
        CompactRiskCostMap, '/risk_costmap/compact', compacts.append, MAP_QOS, raw=True
    )
    grids = probe.collect(OccupancyGrid, '/risk_costmap', MAP_QOS)
    probe.spin_until(lambda: bool(compacts and grids), 20, 'the kept compact map and grid', node)
    assert read_compact_risk_costmap(compacts[-1]).header.stamp.sec == 2
    assert grids[-1].header.stamp.sec == 2
