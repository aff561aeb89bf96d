# mypy: disable-error-code="no-untyped-call"
# (rclpy leaves Node.get_logger and the lifecycle node's methods unannotated.)
"""The managed (lifecycle) node shared by segmentation_node, planner_node and mapping_node."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.client import Client
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode, LifecyclePublisher, LifecycleState
from rclpy.lifecycle import TransitionCallbackReturn as Return
from rclpy.publisher import Publisher
from rclpy.service import Service
from rclpy.subscription import Subscription
from rclpy.timer import Timer

from riskaware_nav.nodes.counts import unexpected
from riskaware_nav.nodes.parameter_spec import ParameterError, Spec
from riskaware_nav.nodes.parameters import declare_table

Entity = Publisher | Subscription | Service | Client | Timer


class ManagedNode(LifecycleNode):
    """A lifecycle node: configure reads and checks parameters and allocates, activate connects.

    A subclass implements :meth:`configure` (load, allocate, create publishers and timers),
    :meth:`activate` (create subscriptions and services), :meth:`deactivate` (undo what
    activate made beyond those) and :meth:`release` (free what configure made beyond those
    interfaces; idempotent). What ``configure`` creates,
    ``cleanup`` and ``shutdown`` destroy; what ``activate`` creates, ``deactivate`` destroys;
    lifecycle publishers send only while active. State kept outside interfaces (models, maps,
    poses) survives a deactivation. A ValueError or OSError (a bad parameter, a bad
    checkpoint) fails the transition with its reason in one ERROR line and the node stays in
    its state; another exception, a bug, is logged with its traceback and ends in
    ``unconfigured`` (rclpy's error processing).
    """

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self._failure: str | None = None  # why the last transition failed (one line)
        self._report_failures = True  # log a failed transition (autostart's caller reports it)
        self._refused: dict[str, str] = {}
        self._configured: set[Entity] = set()
        self._activated: set[Entity] = set()

    def declare_table(
        self, specs: Sequence[Spec], extra: Callable[[str, Any], str | None] | None = None
    ) -> None:
        """Declare a parameter table; a refused start-up value fails the next configure."""
        declare_table(self, specs, extra, refused=self._refused)

    def create_diagnostics(self, publish: Callable[[], None]) -> LifecyclePublisher:
        """The /diagnostics publisher, and a timer calling ``publish`` every diagnostics_period."""
        diagnostics: LifecyclePublisher = self.create_lifecycle_publisher(
            DiagnosticArray, '/diagnostics', 10
        )
        self.create_timer(float(self.get_parameter('diagnostics_period').value), publish)
        return diagnostics

    # -- what a node does in each state -----------------------------------------------------

    def configure(self) -> None:
        """Load and allocate, create the publishers and timers; raise ValueError or OSError."""

    def activate(self) -> None:
        """Create the subscriptions and services."""

    def deactivate(self) -> None:
        """Undo what :meth:`activate` made beyond its interfaces (idempotent)."""

    def release(self) -> None:
        """Free what :meth:`configure` made beyond its interfaces (threads, models, maps)."""

    # -- the transitions --------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> Return:
        """Check the start-up parameter values, then :meth:`configure`."""
        created = self._creating(self._configure, 'configure')
        if created is None:
            return Return.FAILURE if self._failure else Return.ERROR
        self._configured = created
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> Return:
        """:meth:`activate`, then enable the lifecycle publishers."""
        created = self._creating(self.activate, 'activate')
        if created is None:
            return Return.FAILURE if self._failure else Return.ERROR
        self._activated = created
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> Return:
        """Disable the lifecycle publishers, destroy what :meth:`activate` created."""
        result = super().on_deactivate(state)
        self.deactivate()
        self._destroy(self._activated)
        return result

    def on_cleanup(self, state: LifecycleState) -> Return:
        """Destroy what :meth:`configure` created and :meth:`release`."""
        self._destroy(self._configured)
        self.release()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> Return:
        """Destroy every interface of the states and :meth:`release`."""
        self.deactivate()
        self._destroy(self._activated, self._configured)
        self.release()
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> Return:
        """After a bug in a transition: destroy and release everything, to ``unconfigured``."""
        self.deactivate()
        self._destroy(self._activated, self._configured)
        self.release()
        return super().on_error(state)

    @property
    def active(self) -> bool:
        """Whether the node is in the ``active`` state."""
        return bool(self._state_machine.current_state[1] == 'active')

    def destroy_node(self) -> None:
        """Deactivate and release, then destroy the node (in any state)."""
        self.deactivate()
        self.release()
        super().destroy_node()

    def autostart(self) -> str | None:
        """Configure and activate if ``autostart`` is true: why that failed (one line), or None.

        A failure is not logged: the caller reports it. Raises ExternalShutdownException if ROS
        was shut down meanwhile (SIGTERM while the models load).
        """
        if not self.get_parameter('autostart').value:
            return None
        self._report_failures = False
        try:
            started = (
                self.trigger_configure() == Return.SUCCESS
                and self.trigger_activate() == Return.SUCCESS
            )
        except _rclpy.RCLError:  # the transition event cannot go out once ROS shut down
            if self.context.ok():
                raise
            started = False
        finally:
            self._report_failures = True
        if not self.context.ok():
            raise ExternalShutdownException
        return None if started else self._failure or 'a transition failed (logged above)'

    def _configure(self) -> None:
        if self._refused:  # the first refused start-up value
            raise ParameterError(next(iter(self._refused.values())))
        self.configure()

    def _creating(self, action: Callable[[], None], transition: str) -> set[Entity] | None:
        """Run ``action``: the interfaces it created, or None after a failure (undone)."""
        before = self._entities()
        self._failure = None
        try:
            action()
        except (ValueError, OSError) as exc:
            self._failure = str(exc)
            if self._report_failures:
                self.get_logger().error(f'{transition} failed: {exc}')
        except Exception as exc:  # ERROR: rclpy's error processing releases all (on_error)
            if self.context.ok():  # else a signal shut ROS down meanwhile: nothing to report
                self.get_logger().error(unexpected(f'{transition} failed', exc))
        else:
            return self._entities() - before
        self._destroy(self._entities() - before)
        if transition == 'configure':
            self.release()
        else:
            self.deactivate()
        return None

    def _entities(self) -> set[Entity]:
        return {*self.publishers, *self.subscriptions, *self.services, *self.clients, *self.timers}

    def _destroy(self, *groups: set[Entity]) -> None:
        """Destroy interfaces of this node (each once: the sets are emptied)."""
        for entity in (entity for group in groups for entity in group):
            if isinstance(entity, LifecyclePublisher):
                self.destroy_lifecycle_publisher(entity)
            elif isinstance(entity, Publisher):
                self.destroy_publisher(entity)
            elif isinstance(entity, Subscription):
                self.destroy_subscription(entity)
            elif isinstance(entity, Service):
                self.destroy_service(entity)
            elif isinstance(entity, Client):
                self.destroy_client(entity)
            else:
                self.destroy_timer(entity)
        for group in groups:
            group.clear()
