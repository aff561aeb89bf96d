# mypy: disable-error-code="no-untyped-call"
# (rclpy leaves Node.get_logger, Node.destroy_node, QoSProfile and Timer.reset unannotated.)
"""planner_node's compute_path_to_pose action server: goals, their stop flags, final states."""

from __future__ import annotations

import itertools
import threading
import time
from typing import TYPE_CHECKING, Any

from nav_msgs.msg import Path
from rclpy.action.server import ActionServer, CancelResponse, GoalResponse, ServerGoalHandle
from rclpy.duration import Duration

from riskaware_nav.action import (  # type: ignore[attr-defined]  # generated, no __all__
    ComputePathToPose,
)
from riskaware_nav.planning import PlanningError, StopFlag

if TYPE_CHECKING:
    from collections.abc import Callable

    from rclpy.node import Node

    from riskaware_nav.nodes.counts import Counts


class PlanAction:
    """The compute_path_to_pose server of a node: it plans each goal with ``plan_goal``.

    ``plan_goal(request, stop)`` returns the path or raises PlanningError; its ``failure``
    is the result's error code (``on_failure`` counts and logs it). A cancel request, or a
    newer goal (preemption, as Nav2's planner_server), sets the goal's stop flag: the search
    ends within 1024 expansions, CANCELLED. Cancels are served while a goal plans only if the
    node's executor has another thread.
    """

    def __init__(
        self,
        node: Node,
        plan_goal: Callable[[Any, StopFlag], Path],
        on_failure: Callable[[PlanningError], None],
        counts: Counts,
        active: Callable[[], bool],
    ) -> None:
        self._node, self._plan_goal, self._on_failure = node, plan_goal, on_failure
        self._active = active
        self._counts = counts
        # The goals being planned: their order of acceptance, stop flags and handles.
        self._goals: dict[bytes, tuple[int, StopFlag, ServerGoalHandle]] = {}
        self._goals_changed = threading.Condition()
        self._accepted: dict[bytes, int] = {}  # goals accepted, not yet planned: their order
        self._order = itertools.count()
        self._server = ActionServer(
            node,
            ComputePathToPose,
            'compute_path_to_pose',
            self._execute,
            goal_callback=self._goal,
            cancel_callback=self._cancel,
            handle_accepted_callback=self._accept,
        )

    def _goal(self, _request: Any) -> GoalResponse:
        """Accept a goal while the node is active (a lifecycle node plans only then)."""
        if self._active():
            return GoalResponse.ACCEPT
        self._node.get_logger().error('rejecting a compute_path_to_pose goal: not active')
        return GoalResponse.REJECT

    def _accept(self, goal_handle: ServerGoalHandle) -> None:
        """Number an accepted goal (the newest one wins) and start planning it."""
        with self._goals_changed:
            self._accepted[bytes(goal_handle.goal_id.uuid)] = next(self._order)
        goal_handle.execute()

    def _cancel(self, goal_handle: ServerGoalHandle) -> CancelResponse:
        """Accept a cancel request: the goal's search stops within 1024 expansions."""
        with self._goals_changed:
            _, stop, _ = self._goals.get(bytes(goal_handle.goal_id.uuid), (0, None, None))
        if stop is not None:
            stop.set()
        return CancelResponse.ACCEPT

    def _execute(self, goal_handle: ServerGoalHandle) -> Any:
        """Plan a goal; of two being planned the older is stopped (aborted, CANCELLED).

        Accepted goals may start planning in any order (executor threads): the order of
        acceptance decides which is preempted.
        """
        stop, key = StopFlag(), bytes(goal_handle.goal_id.uuid)
        with self._goals_changed:
            order = self._accepted.pop(key)
            for other_order, other, _ in self._goals.values():
                (other if other_order < order else stop).set()
            self._goals[key] = (order, stop, goal_handle)
        try:
            return self._plan_and_finish(goal_handle, stop)
        finally:
            with self._goals_changed:
                del self._goals[key]
                self._goals_changed.notify_all()

    def _plan_and_finish(self, goal_handle: ServerGoalHandle, stop: StopFlag) -> Any:
        """Plan a goal, set its final state and return its result."""
        result = ComputePathToPose.Result()
        began = time.perf_counter()
        try:
            if goal_handle.is_cancel_requested:  # before its stop flag was known
                stop.set()
            result.path = self._plan_goal(goal_handle.request, stop)
        except PlanningError as exc:
            self._on_failure(exc)
            result.error_code = getattr(ComputePathToPose.Result, exc.failure.name)
            result.error_msg = str(exc)
        except Exception as exc:  # a bug, or out of memory: UNKNOWN, logged with its traceback
            result.error_code = ComputePathToPose.Result.UNKNOWN
            result.error_msg = f'{type(exc).__name__}: {exc}'
            if (line := self._counts.failure('plan', 'planning a goal failed', exc)) is not None:
                self._node.get_logger().error(line)
        result.planning_time = Duration(seconds=time.perf_counter() - began).to_msg()
        if goal_handle.is_cancel_requested:
            result.path = Path()
            result.error_code = ComputePathToPose.Result.CANCELLED
            result.error_msg = 'cancelled'
            goal_handle.canceled()
        elif result.error_code == ComputePathToPose.Result.NONE:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result

    def stop(self, timeout: float) -> bool:
        """Stop the goals being planned and wait for them; False if one did not end in time.

        Their handles are destroyed first: after SIGINT the context is shut down, and no goal
        state can be published.
        """
        with self._goals_changed:
            for _, stop, goal_handle in self._goals.values():
                goal_handle.destroy()
                stop.set()
            return self._goals_changed.wait_for(lambda: not self._goals, timeout=timeout)

    def destroy(self, timeout: float) -> bool:
        """Stop the goals being planned, then destroy the server; False as :meth:`stop`."""
        stopped = self.stop(timeout)
        self._server.destroy()
        return stopped
