"""The managed nodes over DDS: a probe drives them through the lifecycle_msgs services."""

from __future__ import annotations

from pathlib import Path

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from test_segmentation_node import Graph, image_msg, scene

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
