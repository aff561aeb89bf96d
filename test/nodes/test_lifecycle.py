"""The managed nodes over DDS: a probe drives them through the lifecycle_msgs services."""

from __future__ import annotations

from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from nav_msgs.msg import OccupancyGrid
from nav_msgs.msg import Path as PathMsg
from nav_msgs.srv import GetPlan
from test_hardening import set_parameters
from test_mapping_node import (
    NORTH_UP,
    camera_inputs,
    frame_cdr,
    mapping_params,
    pose_msg,
    publish_counted,
)
from test_planner_node import GEOMETRY, header, pose, wall_map
from test_segmentation_node import Graph, image_msg, scene

from riskaware_nav.maps.grid import cell_centre, cost_to_occupancy
from riskaware_nav.nodes.messages import MAP_QOS, occupancy_grid_msg
from ros_harness import NodeProcess, Probe, Processes

MANAGED = ('-p', 'autostart:=false')


class Managed:
    """The lifecycle services of one node, called from the probe."""

    def __init__(self, probe: Probe, node: NodeProcess, name: str) -> None:
        self.probe, self.node, self.name = probe, node, name
        self._change = probe.node.create_client(ChangeState, f'/{name}/change_state')
        self._get = probe.node.create_client(GetState, f'/{name}/get_state')

    def state(self) -> str:
        """The node's state, as get_state answers it."""
        response = self.probe.call(self._get, GetState.Request(), self.node)
        return str(response.current_state.label)

    def change(self, transition: int, timeout: float = 60.0) -> bool:
        """Ask for a transition (once: a repeated request would be another transition)."""
        request = ChangeState.Request(transition=Transition(id=transition))
        response = self.probe.call(
            self._change, request, self.node, timeout=timeout, resend_after=timeout
        )
        return bool(response.success)

    def go(self, transition: int, state: str) -> None:
        """A transition that must succeed and end in ``state``."""
        assert self.change(transition), self.node.output
        assert self.state() == state

    def publishes(self, topic: str) -> bool:
        return self.probe.node.count_publishers(topic) > 0

    def subscribes(self, topic: str) -> bool:
        return self.probe.node.count_subscribers(topic) > 0

    def serves(self, service: str) -> bool:
        return self.probe.node.count_services(service) > 0

    def until(self, condition: object, what: str) -> None:
        self.probe.spin_until(condition, 20, what, self.node)  # type: ignore[arg-type]


def test_segmentation_node_loads_on_configure_and_segments_only_while_active(
    probe: Probe, processes: Processes, segmentation_params: Path
) -> None:
    node = processes.ros2_run(
        'segmentation_node', '--ros-args', '--params-file', str(segmentation_params), *MANAGED
    )
    managed = Managed(probe, node, 'segmentation_node')
    assert managed.state() == 'unconfigured'
    assert 'ready' not in node.output  # no model loaded before configure

    managed.go(Transition.TRANSITION_CONFIGURE, 'inactive')
    assert node.output.count('ready:') == 1
    # Inactive: the map publishers exist, the camera subscriptions do not.
    managed.until(lambda: managed.publishes('/risk_costmap/full'), 'the map publishers')
    assert not managed.subscribes('/uav/camera/image_raw')

    managed.go(Transition.TRANSITION_ACTIVATE, 'active')
    graph = Graph(probe, node)
    graph.result(lambda: graph.images.publish(image_msg(scene(), 'rgb8', 1)), 1)

    managed.go(Transition.TRANSITION_DEACTIVATE, 'inactive')
    managed.until(lambda: not managed.subscribes('/uav/camera/image_raw'), 'no camera input')
    graph.images.publish(image_msg(scene(), 'rgb8', 2))  # nobody takes it

    managed.go(Transition.TRANSITION_ACTIVATE, 'active')
    graph.probe.wait_for_subscriber(graph.images, node)
    graph.result(lambda: graph.images.publish(image_msg(scene(), 'rgb8', 3)), 3)
    assert 2 not in {m.header.stamp.sec for m in graph.maps}
    assert node.output.count('ready:') == 1  # the models were kept

    managed.go(Transition.TRANSITION_DEACTIVATE, 'inactive')
    managed.go(Transition.TRANSITION_CLEANUP, 'unconfigured')
    managed.until(lambda: not managed.publishes('/risk_costmap/full'), 'no map publisher')
    managed.go(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN, 'finalized')
    assert 'Traceback' not in node.output


def test_a_bad_checkpoint_fails_configure_with_its_reason_and_the_node_stays_unconfigured(
    probe: Probe, processes: Processes, segmentation_params: Path, tmp_path: Path
) -> None:
    missing = tmp_path / 'nope.pt'
    node = processes.ros2_run(
        'segmentation_node',
        '--ros-args',
        '--params-file',
        str(segmentation_params),
        '-p',
        f'dropout_checkpoint:={missing}',
        *MANAGED,
    )
    managed = Managed(probe, node, 'segmentation_node')
    assert not managed.change(Transition.TRANSITION_CONFIGURE)
    assert managed.state() == 'unconfigured'
    (line,) = [line for line in node.output.splitlines() if 'configure failed' in line]
    assert '[ERROR]' in line and str(missing) in line
    assert 'Traceback' not in node.output
    assert not managed.change(Transition.TRANSITION_CONFIGURE)  # again, the same reason
    assert managed.state() == 'unconfigured' and node.alive()


def test_planner_node_answers_and_publishes_only_while_active_and_keeps_its_map(
    probe: Probe, processes: Processes
) -> None:
    x, y = cell_centre(GEOMETRY, 2, 2)
    node = processes.ros2_run(
        'planner_node',
        '--ros-args',
        '-p',
        'map_source:=grid',
        '-p',
        f'start:=[{x}, {y}]',
        *MANAGED,
    )
    managed = Managed(probe, node, 'planner_node')
    plan_path = probe.node.create_client(GetPlan, '/plan_path')
    paths = probe.collect(PathMsg, '/plan')
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    request = GetPlan.Request(start=pose(2, 2), goal=pose(2, 27))
    assert managed.state() == 'unconfigured'

    managed.go(Transition.TRANSITION_CONFIGURE, 'inactive')
    managed.until(lambda: managed.publishes('/plan'), 'the /plan publisher')
    assert not managed.serves('/plan_path') and not managed.subscribes('/risk_costmap')

    managed.go(Transition.TRANSITION_ACTIVATE, 'active')
    grids = probe.node.create_publisher(OccupancyGrid, '/risk_costmap', MAP_QOS)
    goals = probe.node.create_publisher(PoseStamped, '/goal_pose', 10)
    probe.wait_for_subscriber(grids, node)
    grids.publish(
        occupancy_grid_msg(header(), GEOMETRY, cost_to_occupancy(wall_map(), max_cost=150.0))
    )
    managed.until(lambda: len(probe.call(plan_path, request, node).plan.poses) > 0, 'a plan')
    probe.node.destroy_publisher(grids)  # transient local: the map would come again
    probe.wait_for_subscriber(goals, node)
    goals.publish(pose(2, 27))
    probe.wait_for_messages(paths, 1, node)
    # /diagnostics is a lifecycle publisher like the other nodes': it reports while active.
    probe.wait_for_messages(diagnostics, 1, node)
    assert diagnostics[-1].status[0].name == 'riskaware_nav: planner_node'

    managed.go(Transition.TRANSITION_DEACTIVATE, 'inactive')
    managed.until(lambda: not managed.serves('/plan_path'), 'plan_path withdrawn')
    assert not managed.subscribes('/goal_pose') and not managed.subscribes('/risk_costmap')

    managed.go(Transition.TRANSITION_ACTIVATE, 'active')
    assert len(probe.call(plan_path, request, node).plan.poses) > 0  # the map was kept
    managed.go(Transition.TRANSITION_DEACTIVATE, 'inactive')
    managed.go(Transition.TRANSITION_CLEANUP, 'unconfigured')
    managed.until(lambda: not managed.publishes('/plan'), 'no /plan publisher')

    # A new configuration starts without the old map.
    managed.go(Transition.TRANSITION_CONFIGURE, 'inactive')
    managed.go(Transition.TRANSITION_ACTIVATE, 'active')
    assert len(probe.call(plan_path, request, node).plan.poses) == 0
    managed.go(Transition.TRANSITION_ACTIVE_SHUTDOWN, 'finalized')
    assert 'cannot plan: no map received yet' in node.output


def test_a_refused_parameter_fails_configure_until_a_good_value_is_set(
    probe: Probe, processes: Processes
) -> None:
    node = processes.ros2_run('planner_node', '--ros-args', '-p', 'connectivity:=5', *MANAGED)
    managed = Managed(probe, node, 'planner_node')
    assert not managed.change(Transition.TRANSITION_CONFIGURE)
    assert managed.state() == 'unconfigured'
    (line,) = [line for line in node.output.splitlines() if 'configure failed' in line]
    assert 'connectivity: must be 4 or 8, got 5' in line
    (result,) = set_parameters(probe, node, 'planner_node', connectivity=4)
    assert result.successful, result.reason
    managed.go(Transition.TRANSITION_CONFIGURE, 'inactive')


def test_mapping_node_fuses_only_while_active_and_sends_its_kept_map_on_activate(
    probe: Probe, processes: Processes, tmp_path: Path
) -> None:
    params = mapping_params(tmp_path)
    node = processes.ros2_run('mapping_node', '--ros-args', '--params-file', str(params), *MANAGED)
    managed = Managed(probe, node, 'mapping_node')
    grids = probe.collect(OccupancyGrid, '/fused/risk_costmap', MAP_QOS)
    assert managed.state() == 'unconfigured'

    managed.go(Transition.TRANSITION_CONFIGURE, 'inactive')
    managed.until(lambda: managed.publishes('/fused/risk_costmap'), 'the fused map publisher')
    assert not managed.subscribes('/risk_costmap/full')

    managed.go(Transition.TRANSITION_ACTIVATE, 'active')
    frames, poses, diagnostics = camera_inputs(probe, node)
    publish_counted(
        probe, node, diagnostics, poses, pose_msg(1, (20.0, 20.0, 30.0), NORTH_UP), 'poses'
    )
    frames.publish(frame_cdr(1))
    managed.until(lambda: bool(grids), 'a fused map')
    probe.node.destroy_publisher(frames)  # transient local: it would come again

    managed.go(Transition.TRANSITION_DEACTIVATE, 'inactive')
    managed.until(lambda: not managed.subscribes('/risk_costmap/full'), 'no frame input')
    sent = len(grids)
    managed.go(Transition.TRANSITION_ACTIVATE, 'active')
    managed.until(lambda: len(grids) > sent, 'the kept map sent again')
    assert grids[-1].data == grids[0].data

    managed.go(Transition.TRANSITION_DEACTIVATE, 'inactive')
    managed.go(Transition.TRANSITION_CLEANUP, 'unconfigured')
    managed.until(lambda: not managed.publishes('/fused/risk_costmap'), 'no fused publisher')
    managed.go(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN, 'finalized')
