"""No input or parameter kills, hangs or silently stops a node (issue 14), over real DDS."""

from __future__ import annotations

import math
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from nav_msgs.msg import OccupancyGrid
from nav_msgs.msg import Path as PathMsg
from nav_msgs.srv import GetPlan
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters, SetParameters
from rclpy.parameter import Parameter
from riskaware_nav.msg import RiskCostMap
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from test_planner_node import GEOMETRY, full_map, header, pose, wall_map
from test_segmentation_node import Graph, compressed_msg, image_msg, scene

from riskaware_nav.maps.grid import cost_to_occupancy
from riskaware_nav.nodes.messages import MAP_QOS, image_qos, occupancy_grid_msg
from riskaware_nav.nodes.parameter_spec import Spec, check
from riskaware_nav.nodes.tables import PLANNER_PARAMETERS, SEGMENTATION_PARAMETERS
from ros_harness import NodeProcess, Probe, Processes, resolve_executable, ros_env
from test_images import huge_png


def isolated_env() -> dict[str, str]:
    """No discovery: a node that refuses to start must not be seen by the running ones' peers."""
    return {**ros_env(), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}


def refusal_at_start_up(executable: str, *args: str) -> str:
    """Start a node with ``args``; it must exit non-zero with one line and no traceback."""
    run = subprocess.run(
        [str(resolve_executable(executable)), '--ros-args', *args],
        env=isolated_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    lines = (run.stdout + run.stderr).strip().splitlines()
    assert run.returncode != 0, (args, lines)
    assert len(lines) == 1 and 'Traceback' not in lines[0], (args, lines)
    return lines[0]


def set_parameters(probe: Probe, node: NodeProcess, name: str, **values: Any) -> list[Any]:
    client = probe.node.create_client(SetParameters, f'/{name}/set_parameters')
    request = SetParameters.Request(
        parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
    )
    results = list(probe.call(client, request, node).results)
    probe.node.destroy_client(client)
    return results


# -- planner_node -------------------------------------------------------------------------


NS = '/hardening'
"""The planner's namespace: it must not plan on the segmentation node's maps."""
REFUSED_MAP = ('ignoring malformed RiskCostMap:', 'refusing the full map:')
"""How planner_node's log begins the line of a refused full map."""


class Planner:
    """The probe's publishers and client around one planner_node with the wall map."""

    def __init__(self, probe: Probe, node: NodeProcess) -> None:
        self.probe, self.node = probe, node
        self.full = probe.node.create_publisher(RiskCostMap, f'{NS}/risk_costmap/full', MAP_QOS)
        self.grid = probe.node.create_publisher(OccupancyGrid, f'{NS}/risk_costmap', MAP_QOS)
        self.goal = probe.node.create_publisher(PoseStamped, f'{NS}/goal_pose', 10)
        self.start = probe.node.create_publisher(
            PoseWithCovarianceStamped, f'{NS}/initialpose', 10
        )
        self.paths = probe.collect(PathMsg, f'{NS}/plan')
        self.client = probe.node.create_client(GetPlan, f'{NS}/plan_path')
        for pub in (self.full, self.grid, self.goal, self.start):
            probe.wait_for_subscriber(pub, node)

    def request(self, start: PoseStamped, goal: PoseStamped, tolerance: float = 0.0) -> PathMsg:
        req = GetPlan.Request(start=start, goal=goal, tolerance=tolerance)
        return self.probe.call(self.client, req, self.node).plan

    def answers(self) -> bool:
        """A good request is still answered with a path (on the last good map)."""
        return bool(self.request(pose(2, 2), pose(2, 27)).poses) and self.node.alive()

    def plan_stamp(self) -> int:
        """The stamp (s) of the map the planner plans on: its answer has that map's header."""
        return int(self.request(pose(2, 2), pose(2, 27)).header.stamp.sec)

    def refused_maps(self) -> int:
        """How many maps the planner has refused so far (each refusal is one logged line)."""
        output = self.node.output
        return sum(output.count(f'{what} ') for what in REFUSED_MAP)

    def goal_answered(self) -> None:
        """A good start and goal on the topics still give a /plan."""
        start = PoseWithCovarianceStamped()
        start.header.frame_id = 'map'
        start.pose.pose = pose(2, 2).pose
        self.start.publish(start)
        count = len(self.paths)
        self.goal.publish(pose(2, 27))
        self.probe.wait_for_messages(self.paths, count + 1, self.node)


@pytest.fixture(scope='module')
def planner(rclpy_session: None) -> Iterator[Planner]:
    """One planner_node for the module (the fuzz tests reuse it), with the wall map."""
    node = NodeProcess.ros2_run(
        'planner_node', '--ros-args', '-r', f'__ns:={NS}', '-p', 'map_source:=auto'
    )
    probe = Probe('hardening_planner_probe')
    graph = Planner(probe, node)
    graph.full.publish(full_map(wall_map()))
    try:
        probe.spin_until(graph.answers, 20, 'a plan on the wall map', node)
    except AssertionError:
        node.stop()  # not left running into the next test module
        probe.node.destroy_node()
        raise
    yield graph
    status = node.stop()
    probe.node.destroy_node()
    assert status == 0 and 'Traceback' not in node.output, node.output
    assert 'terminate called' not in node.output, node.output


def test_planner_survives_infinite_coordinates_everywhere(planner: Planner) -> None:
    inf_goal = pose(2, 27)
    inf_goal.pose.position.x = math.inf
    planner.goal.publish(inf_goal)
    inf_start = PoseWithCovarianceStamped()
    inf_start.header.frame_id = 'map'
    inf_start.pose.pose.position.x = math.inf
    planner.start.publish(inf_start)
    planner.goal.publish(pose(2, 27))
    assert planner.request(pose(2, 2), inf_goal).poses == []
    nan_start = pose(2, 2)
    nan_start.pose.position.y = math.nan
    assert planner.request(nan_start, pose(2, 27)).poses == []
    assert planner.request(pose(2, 2), pose(2, 27), tolerance=math.inf).poses == []
    out = planner.node.output
    assert 'refusing /goal_pose: point (inf, ' in out
    assert 'refusing /initialpose' in out and 'is not finite' in out
    planner.probe.spin_until(planner.answers, 20, 'a plan after infinite inputs', planner.node)
    planner.goal_answered()  # the infinite /initialpose was not kept


def test_planner_keeps_its_last_good_map(planner: Planner) -> None:
    bad_origin = full_map(wall_map())
    bad_origin.info.origin.position.x = math.inf
    nan_cell = wall_map()
    nan_cell[3, 3] = math.nan
    for msg, reason in (
        (bad_origin, 'map origin must be finite, got (inf, 1.0) m'),
        (
            full_map(nan_cell),
            'refusing the full map: cost map contains NaN; keeping the last good',
        ),
        (full_map(np.zeros_like(wall_map())), 'zero or negative costs (minimum 0.0)'),
    ):
        planner.full.publish(msg)  # maps are keep-last 1: one at a time
        planner.probe.spin_until(
            lambda r=reason: r in planner.node.output, 20, reason, planner.node
        )
        assert planner.answers()
    planner.goal.publish(pose(2, 27))  # a goal after the map with an infinite origin
    assert planner.answers()
    off_map = PoseWithCovarianceStamped()
    off_map.header.frame_id = 'map'
    off_map.pose.pose.position.x = 1000.0
    planner.start.publish(off_map)
    planner.probe.spin_until(
        lambda: 'is outside the 30 × 20 map' in planner.node.output, 20, 'off-map start refused'
    )
    planner.goal_answered()


def test_planner_tolerance_errors_are_in_metres(planner: Planner) -> None:
    blocked = pose(2, 15)  # inside the wall
    cost = wall_map()
    cost[:, 15] = math.inf  # a closed wall: nothing reachable on the far side
    planner.full.publish(full_map(cost))
    planner.probe.spin_until(
        lambda: not planner.request(pose(2, 2), pose(2, 27)).poses, 20, 'the closed wall'
    )
    planner.request(pose(2, 2), blocked, tolerance=0.4)
    planner.probe.spin_until(
        lambda: 'within 0.4 m of' in planner.node.output, 20, 'tolerance in metres'
    )
    assert 'cells' not in planner.node.output.split('within 0.4 m of')[0].splitlines()[-1]
    planner.full.publish(full_map(wall_map()))
    planner.probe.spin_until(planner.answers, 20, 'the open wall again', planner.node)


PLANNER_BAD = {
    'start': [1.0],
    'connectivity': 5,
    'diagonal': 'x',
    'unknown_cost': math.nan,
}


@pytest.mark.parametrize('name', sorted(PLANNER_BAD))
def test_planner_refuses_a_bad_parameter_at_start_up_as_at_run_time(
    planner: Planner, name: str
) -> None:
    value = PLANNER_BAD[name]
    (result,) = set_parameters(
        planner.probe, planner.node, f'{NS[1:]}/planner_node', **{name: value}
    )
    assert not result.successful and name in result.reason
    text = value if isinstance(value, str) else str(value).lower()
    line = refusal_at_start_up('planner_node', '-p', f'{name}:={text}')
    assert line.endswith(result.reason), (line, result.reason)
    assert planner.answers()


def test_planner_map_source_is_checked_at_start_up_and_read_only_after(planner: Planner) -> None:
    # It decides the subscriptions, so it cannot change at run time.
    line = refusal_at_start_up('planner_node', '-p', 'map_source:=foo')
    assert "map_source must be one of auto, full, compact, grid, got 'foo'" in line
    (result,) = set_parameters(
        planner.probe, planner.node, f'{NS[1:]}/planner_node', map_source='grid'
    )
    assert not result.successful and 'read-only parameter: map_source' in result.reason
    assert planner.answers()


# -- segmentation_node --------------------------------------------------------------------


@pytest.fixture(scope='module')
def segmentation(
    rclpy_session: None, tmp_path_factory: pytest.TempPathFactory, tiny_weights: dict[str, Any]
) -> Iterator[Graph]:
    """One segmentation_node with tiny weights for the module (reused by the fuzz tests)."""
    import yaml

    params = {**tiny_weights, 'num_bootstraps': 3, 'image_reliability': 'reliable'}
    path = tmp_path_factory.mktemp('hardening') / 'params.yaml'
    path.write_text(yaml.safe_dump({'segmentation_node': {'ros__parameters': params}}))
    node = NodeProcess.ros2_run('segmentation_node', '--ros-args', '--params-file', str(path))
    probe = Probe('hardening_segmentation_probe')
    graph = Graph(probe, node)
    graph.params_file = path  # type: ignore[attr-defined]
    graph.diagnostics = probe.collect(DiagnosticArray, '/diagnostics')  # type: ignore[attr-defined]
    yield graph
    status = node.stop()
    probe.node.destroy_node()
    assert status == 0 and 'Traceback' not in node.output, node.output
    assert 'terminate called' not in node.output, node.output


def reported(graph: Graph, text: str) -> None:
    """Wait until the node logs ``text`` or reports it in /diagnostics (logs are rate-limited)."""
    diagnostics = graph.diagnostics  # type: ignore[attr-defined]
    graph.probe.spin_until(
        lambda: (
            text in graph.node.output
            or any(text in s.message for array in diagnostics for s in array.status)
        ),
        20,
        text,
        graph.node,
    )


def answered(graph: Graph) -> None:
    """A good frame still gives a cost map."""
    sec = 1000 + len(graph.maps)
    graph.result(lambda: graph.images.publish(image_msg(scene(), 'rgb8', sec)), sec)


def test_a_huge_png_header_is_refused_before_decoding(segmentation: Graph) -> None:
    for width, height in ((60000, 60000), (30000, 30000)):
        segmentation.compressed.publish(
            CompressedImage(format='png', data=huge_png(width, height))
        )
        reported(
            segmentation, f'is {width}×{height} = {width * height} pixels, more than max_image'
        )
    answered(segmentation)
    assert segmentation.set_parameters(max_image_pixels=100)[0].successful
    segmentation.compressed.publish(compressed_msg(scene(), 'jpeg', 77))
    reported(segmentation, 'jpeg) is 64×48 = 3072 pixels, more than max_image_pixels = 100')
    segmentation.images.publish(image_msg(scene(), 'rgb8', 78))
    reported(segmentation, 'image is 64×48 = 3072 pixels, more than max_image_pixels = 100')
    assert segmentation.set_parameters(max_image_pixels=4096**2)[0].successful
    answered(segmentation)


SEGMENTATION_BAD: list[tuple[str, Any]] = [
    ('non_traversable', 5),
    ('non_traversable', 'Person'),
    ('num_samples', 1000000),
    ('num_bootstraps', 70000),
    ('risk_weight', math.inf),
    ('class_costs', [math.nan] * 12),
    ('class_costs', [math.inf] * 12),
    ('class_costs', [0.0] * 12),
    ('map_size', [5]),
    ('map_size', [1, 2, 3]),
    ('map_size', [20000, 20000]),
    ('origin', [1.0]),
    ('origin', [math.nan, 0.0]),
    ('resolution', 0.0),
    ('resolution', -1.0),
    ('resolution', math.nan),
    ('resolution', math.inf),
    ('occupancy_max_cost', math.inf),
    ('max_image_pixels', 0),
]


@pytest.mark.parametrize(('name', 'value'), SEGMENTATION_BAD)
def test_segmentation_refuses_a_bad_parameter_at_run_time(
    segmentation: Graph, name: str, value: Any
) -> None:
    (result,) = segmentation.set_parameters(**{name: value})
    assert not result.successful and result.reason.startswith(name), result.reason
    assert '\n' not in result.reason


def test_seed_and_other_start_up_parameters_are_read_only(segmentation: Graph) -> None:
    for name, value in (('seed', 3), ('device', 'cpu'), ('image_reliability', 'reliable')):
        (result,) = segmentation.set_parameters(**{name: value})
        assert not result.successful and f'read-only parameter: {name}' in result.reason


def test_segmentation_refuses_bad_start_up_values_in_one_line(segmentation: Graph) -> None:
    (runtime,) = segmentation.set_parameters(non_traversable=5)
    params = str(segmentation.params_file)  # type: ignore[attr-defined]
    cases = {
        ('non_traversable:=5',): runtime.reason,
        ('num_samples:=1000000',): 'num_samples must be an integer in [1, 100], got 1000000',
        ('device:=cuda:7',): "device 'cuda:7' is not available",
        ('device:=foo',): "device: must be auto, cpu, cuda or cuda:N, got 'foo'",
        ('dropout_checkpoint:=/etc/passwd',): 'checkpoint /etc/passwd: unreadable',
    }
    processes = {
        args: subprocess.Popen(
            [
                str(resolve_executable('segmentation_node')),
                '--ros-args',
                '--params-file',
                params,
                *(a for arg in args for a in ('-p', arg)),
            ],
            env=isolated_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for args in cases
    }
    for args, expected in cases.items():
        out, _ = processes[args].communicate(timeout=120)
        lines = out.strip().splitlines()
        assert processes[args].returncode != 0 and len(lines) == 1, (args, lines)
        assert expected in lines[0], (args, lines)
    answered(segmentation)


def test_camera_info_with_an_infinite_focal_length_is_ignored(segmentation: Graph) -> None:
    info_pub = segmentation.probe.node.create_publisher(CameraInfo, '/uav/camera/camera_info', 1)
    segmentation.probe.wait_for_subscriber(info_pub, segmentation.node)
    assert segmentation.set_parameters(altitude=30.0)[0].successful
    info = CameraInfo(width=64, height=48)
    info.k[0] = math.inf
    info_pub.publish(info)
    segmentation.probe.spin_until(
        lambda: 'ignoring CameraInfo with fx=inf' in segmentation.node.output,
        20,
        'the CameraInfo refused',
        segmentation.node,
    )
    answered(segmentation)
    assert math.isclose(segmentation.maps[-1].info.resolution, 0.1, rel_tol=1e-6)
    assert segmentation.set_parameters(altitude=0.0)[0].successful


def test_the_watchdog_reports_an_inference_longer_than_its_bound(segmentation: Graph) -> None:
    diagnostics = segmentation.probe.collect(DiagnosticArray, '/diagnostics')

    def reported(level: bytes, text: str) -> bool:
        return any(
            s.level == level and text in s.message for array in diagnostics for s in array.status
        )

    assert segmentation.set_parameters(max_inference_time=1e-3)[0].successful
    answered(segmentation)
    segmentation.probe.spin_until(
        lambda: reported(DiagnosticStatus.WARN, 'took'), 20, 'the watchdog WARN', segmentation.node
    )
    assert reported(DiagnosticStatus.WARN, 'more than max_inference_time = 0.001 s')
    # T = 100 keeps the inference thread busy: the 1 Hz status catches one running too long
    assert segmentation.set_parameters(num_samples=100)[0].successful
    segmentation.probe.spin_until(
        lambda: (
            segmentation.images.publish(image_msg(scene(), 'rgb8', 9))
            or reported(DiagnosticStatus.ERROR, 'inference has been running for')
        ),
        30,
        'the watchdog ERROR',
        segmentation.node,
    )
    assert segmentation.set_parameters(num_samples=5, max_inference_time=5.0)[0].successful
    answered(segmentation)


def test_sigint_during_a_long_inference_exits_cleanly(
    probe: Probe, processes: Processes, segmentation_params: Path
) -> None:
    node = processes.ros2_run(
        'segmentation_node',
        '--ros-args',
        '--params-file',
        str(segmentation_params),
        '-p',
        'num_samples:=100',
        '-p',
        'max_inference_time:=0.0015',  # a bound of its own: its watchdog says it is busy
        '-r',
        '__ns:=/sigint',
    )
    images = probe.node.create_publisher(
        Image, '/sigint/uav/camera/image_raw', image_qos('reliable')
    )
    maps = probe.collect(RiskCostMap, '/sigint/risk_costmap/full', MAP_QOS)
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    probe.wait_for_subscriber(images, node, timeout=60)
    probe.spin_until(
        lambda: images.publish(image_msg(scene(), 'rgb8', 1)) or bool(maps), 60, 'a map', node
    )
    busy = 'inference has been running for'
    probe.spin_until(  # an inference is under way
        lambda: (
            any(
                busy in s.message and 'max_inference_time = 0.0015 s' in s.message
                for array in diagnostics
                for s in array.status
            )
            or bool(images.publish(image_msg(scene(), 'rgb8', 2)))
        ),
        60,
        'the watchdog seeing an inference under way',
        node,
    )
    assert node.stop() == 0
    assert 'terminate called' not in node.output, node.output


def test_planner_refuses_a_grid_with_a_nan_resolution(planner: Planner) -> None:
    grid = occupancy_grid_msg(header(), GEOMETRY, cost_to_occupancy(wall_map(), max_cost=150.0))
    grid.info.resolution = math.nan
    planner.grid.publish(grid)
    planner.probe.spin_until(
        lambda: (
            'map resolution must be a finite number > 0 m/cell, got nan' in planner.node.output
        ),
        20,
        'the NaN-resolution grid refused',
        planner.node,
    )
    assert planner.answers()  # still the last good (full) map


# -- fuzz: random field values at every subscription and parameter ------------------------

FUZZ = settings(
    max_examples=25,
    phases=[Phase.explicit, Phase.generate],  # no shrinking: a failure prints its example
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
WILD_FLOATS = st.floats(width=64) | st.sampled_from([math.inf, -math.inf, math.nan, 1e308, -0.0])
FLOAT32 = st.floats(width=32)
INTS = st.integers(-1000, 300) | st.sampled_from([2**31, 2**63 - 1, -(2**63)])
VALUES = st.one_of(
    st.booleans(),
    INTS,
    WILD_FLOATS,
    st.text(max_size=12),
    st.lists(INTS, max_size=4),
    st.lists(WILD_FLOATS, max_size=13),
    st.lists(st.text(max_size=8), max_size=3),
)


@FUZZ
@given(x=WILD_FLOATS, y=WILD_FLOATS, tolerance=FLOAT32, to_goal=st.booleans())
def test_fuzz_planner_poses(
    planner: Planner, x: float, y: float, tolerance: float, to_goal: bool
) -> None:
    odd = pose(2, 27)
    odd.pose.position.x, odd.pose.position.y = x, y
    planner.request(pose(2, 2), odd, tolerance) if to_goal else planner.request(odd, odd)
    if to_goal:
        planner.goal.publish(odd)
    else:
        start = PoseWithCovarianceStamped()
        start.pose.pose = odd.pose
        start.header.frame_id = 'map'
        planner.start.publish(start)
    planner.goal_answered()
    assert planner.answers()


ODD_STAMP, WALL_STAMP = 11, 7
"""Stamps (s) of the fuzz test's odd map and of the wall map (test_planner_node.full_map)."""


@FUZZ
@given(
    height=st.integers(0, 6),
    width=st.integers(0, 6),
    resolution=FLOAT32,
    origin=WILD_FLOATS,
    costs=st.lists(WILD_FLOATS, max_size=40),
)
def test_fuzz_planner_maps(
    planner: Planner,
    height: int,
    width: int,
    resolution: float,
    origin: float,
    costs: list[float],
) -> None:
    msg = full_map(wall_map())
    msg.header.stamp.sec = ODD_STAMP  # a plan on the odd map says it was taken
    msg.info.height, msg.info.width, msg.info.resolution = height, width, resolution
    msg.info.origin.position.x = origin
    with np.errstate(over='ignore'):  # 1e308 becomes inf in float32, as intended
        cells = np.resize(np.asarray(costs or [1.0]).astype(np.float32), height * width)
    msg.cost = cells.tolist()
    refused = planner.refused_maps()
    planner.full.publish(msg)
    # Maps are keep-last 1: the odd one is seen (refused, or planned on) before the good one.
    planner.probe.spin_until(
        lambda: planner.refused_maps() > refused or planner.plan_stamp() == ODD_STAMP,
        20,
        'the odd map refused or taken',
        planner.node,
    )
    planner.full.publish(full_map(wall_map()))
    planner.probe.spin_until(
        lambda: planner.plan_stamp() == WALL_STAMP and planner.answers(),
        20,
        'a plan on the wall map again',
        planner.node,
    )


@FUZZ
@given(
    fmt=st.sampled_from(['png', 'jpeg', 'rgb8; jpeg compressed bgr8', 'gif', '']),
    data=st.binary(max_size=64),
    header_of=st.sampled_from([b'', b'\x89PNG\r\n\x1a\n', b'\xff\xd8\xff\xc0\x00\x11\x08']),
)
def test_fuzz_segmentation_compressed_images(
    segmentation: Graph, fmt: str, data: bytes, header_of: bytes
) -> None:
    segmentation.compressed.publish(CompressedImage(format=fmt, data=header_of + data))
    answered(segmentation)


@FUZZ
@given(
    encoding=st.sampled_from(['rgb8', 'bgra8', 'mono8', '16UC1', 'yuv422', '']),
    height=st.integers(0, 2**32 - 1),
    width=st.integers(0, 2**32 - 1),
    step=st.integers(0, 2**32 - 1),
    data=st.binary(max_size=64),
)
def test_fuzz_segmentation_raw_images(
    segmentation: Graph, encoding: str, height: int, width: int, step: int, data: bytes
) -> None:
    msg = image_msg(scene(), 'rgb8', 5)
    msg.encoding, msg.height, msg.width, msg.step, msg.data = encoding, height, width, step, data
    segmentation.images.publish(msg)
    answered(segmentation)


@FUZZ
@given(fx=WILD_FLOATS, width=st.integers(0, 2**32 - 1), altitude=st.sampled_from([0.0, 30.0]))
def test_fuzz_segmentation_camera_info(
    segmentation: Graph, fx: float, width: int, altitude: float
) -> None:
    info_pub = segmentation.probe.node.create_publisher(CameraInfo, '/uav/camera/camera_info', 1)
    segmentation.probe.wait_for_subscriber(info_pub, segmentation.node)
    assert segmentation.set_parameters(altitude=altitude)[0].successful
    info = CameraInfo(width=width, height=48)
    info.k[0] = fx
    info_pub.publish(info)
    answered(segmentation)
    segmentation.probe.node.destroy_publisher(info_pub)
    assert segmentation.set_parameters(altitude=0.0)[0].successful


@FUZZ
@given(spec=st.sampled_from([s for s in SEGMENTATION_PARAMETERS if not s.read_only]), value=VALUES)
def test_fuzz_segmentation_parameters(segmentation: Graph, spec: Spec, value: Any) -> None:
    (result,) = segmentation.set_parameters(**{spec.name: value})
    assert result.successful == (
        check(spec, value) is None and (spec.name != 'num_bootstraps' or value <= 3)
    ), (spec.name, value, result.reason)
    start = 3 if spec.name == 'num_bootstraps' else spec.default  # the module node loads 3
    (restored,) = segmentation.set_parameters(**{spec.name: start})
    assert restored.successful
    answered(segmentation)


@FUZZ
@given(spec=st.sampled_from([s for s in PLANNER_PARAMETERS if not s.read_only]), value=VALUES)
def test_fuzz_planner_parameters(planner: Planner, spec: Spec, value: Any) -> None:
    results = set_parameters(
        planner.probe, planner.node, f'{NS[1:]}/planner_node', **{spec.name: value}
    )
    assert results[0].successful == (check(spec, value) is None), (spec.name, value)
    if spec.default is not None:
        set_parameters(
            planner.probe, planner.node, f'{NS[1:]}/planner_node', **{spec.name: spec.default}
        )
    assert planner.answers()


def test_parameters_are_described_with_type_range_and_read_only(segmentation: Graph) -> None:
    client = segmentation.probe.node.create_client(
        DescribeParameters, '/segmentation_node/describe_parameters'
    )
    request = DescribeParameters.Request(names=['num_samples', 'seed', 'resolution'])
    samples, seed, resolution = segmentation.probe.call(
        client, request, segmentation.node
    ).descriptors
    assert samples.type == ParameterType.PARAMETER_INTEGER and not samples.read_only
    assert samples.additional_constraints == 'an integer in [1, 100]'
    assert seed.read_only
    assert resolution.type == ParameterType.PARAMETER_DOUBLE
    assert 'm/pixel' in resolution.additional_constraints
