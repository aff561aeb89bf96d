"""evaluator_node: replay a bag through the running graph and score it with the surprise factor.

It runs the evaluation loop of ``riskaware-nav evaluate`` (:func:`run_evaluation`) with the graph
as the map source: for every requested setting (method, λ, T, K, measure, class costs) it sets
the segmentation node's parameters, publishes each frame, waits for that frame's RiskCostMap
(matched by stamp and checked against the settings: a map made with other settings is refused;
resent after a timeout, reported skipped if it never comes) and its confidence image, and plans
the setting's pairs through the planner's plan_path service. Ground truth, controls and the
κ = 0 rows are planned in-process on maps built from those answers; the ground-truth maps go on
``evaluation/ground_truth_map``, never on the live ``risk_costmap/full``. The report is that of
``riskaware-nav evaluate`` for the same bag and seed when the planner plans on the full map
(``map_source: full``; in ``auto`` a frame's compact map, sent first, may answer a request).
"""

from __future__ import annotations

import array
import math
import threading
import time
import traceback
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt
from geometry_msgs.msg import PoseStamped
from nav_msgs.srv import GetPlan
from rcl_interfaces.srv import SetParameters
from rclpy.duration import Duration
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.utilities import ok, try_shutdown
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from riskaware_nav.evaluation import (
    SKIP_CAUSES,
    Evaluation,
    EvaluationConfig,
    FrameSegmentation,
    MapAnswer,
    PreparedFrame,
    Setting,
    map_mismatch,
    prepare_frames,
    run_evaluation,
)
from riskaware_nav.io.bags import check_bag
from riskaware_nav.maps.grid import MapGeometry, cell_centre, point_to_pixel
from riskaware_nav.msg import (  # type: ignore[attr-defined]  # generated, no __all__
    EvaluationSummary,
    MethodResult,
    RiskCostMap,
)
from riskaware_nav.msg import SkippedFrame as SkippedFrameMsg  # type: ignore[attr-defined]
from riskaware_nav.nodes._main import run_node
from riskaware_nav.nodes.cdr import read_image
from riskaware_nav.nodes.messages import (
    MAP_QOS,
    costmap_layer,
    geometry_of,
    image_msg,
    image_qos,
    risk_costmap_msg,
    stamp_ns,
)
from riskaware_nav.nodes.parameters import declare_table
from riskaware_nav.nodes.tables import EVALUATOR_PARAMETERS
from riskaware_nav.planning.planner import NoPathError
from riskaware_nav.report import summary_table, write_report
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES

RESEND_S = 5.0
"""Seconds without a service response before the request is sent again."""
SUMMARY_ACK_TIMEOUT_S = 5.0
"""How long the evaluator waits for its subscribers to acknowledge the summary."""
DISCOVERY_S = 3.0
"""The evaluator lives at least this long: a summary published sooner may precede the discovery
of subscribers that started with it (DDS discovery takes up to a second or so on loopback)."""


RCLError = rclpy_implementation.RCLError

SKIP_REASONS: dict[str, int] = {
    cause: getattr(SkippedFrameMsg, f'REASON_{cause.upper()}') for cause in SKIP_CAUSES
}
"""SkippedFrame's reason code of each cause the evaluation reports."""


class _Logger(Protocol):
    """The calls this node makes on its rclpy logger (whose methods are unannotated)."""

    def info(self, message: str) -> object: ...
    def warning(self, message: str) -> object: ...
    def error(self, message: str) -> object: ...


class EvaluationAbortedError(RuntimeError):
    """The graph did not answer (no segmentation node, no planner) or ROS shut down."""


class EvaluatorNode(Node):
    """Replays a bag into the graph and writes the surprise-factor report."""

    def __init__(self) -> None:
        super().__init__('evaluator_node')
        self._log: _Logger = self.get_logger()  # type: ignore[no-untyped-call]
        declare_table(self, EVALUATOR_PARAMETERS)
        p = {spec.name: self.get_parameter(spec.name).value for spec in EVALUATOR_PARAMETERS}
        p.update({k: list(v) for k, v in p.items() if isinstance(v, (array.array, tuple))})
        if not p['bag']:
            raise ValueError('the bag parameter is required (-p bag:=PATH)')
        self._bag = Path(p['bag'])
        check_bag(self._bag, image_topic=p['image_topic'], label_topic=p['label_topic'])
        self._config = EvaluationConfig.from_parameters(p)
        self._p = p
        self.exit_code = 0
        self._started = time.monotonic()
        self._maps: dict[int, list[RiskCostMap]] = {}
        self._confidence: dict[int, npt.NDArray[np.float32]] = {}
        self._arrived = threading.Condition()
        self._configured: Setting | None = None
        self._image_pub = self.create_publisher(
            Image, 'uav/camera/image_raw', image_qos('reliable')
        )
        self._gt_pub = self.create_publisher(RiskCostMap, 'evaluation/ground_truth_map', MAP_QOS)
        self._summary_pub = self.create_publisher(EvaluationSummary, 'evaluation/summary', MAP_QOS)
        self.create_subscription(RiskCostMap, 'risk_costmap/full', self._on_map, MAP_QOS)
        self.create_subscription(
            Image, 'segmentation/confidence', self._on_confidence, MAP_QOS, raw=True
        )
        self._planner = self.create_client(GetPlan, 'plan_path')
        # Relative: resolved in this node's namespace, and remappable.
        self._segmentation_parameters = self.create_client(
            SetParameters, f'{p["segmentation_node"]}/set_parameters'
        )
        self._worker = threading.Thread(target=self._run, name='evaluation', daemon=True)
        self._worker.start()

    # -- talking to the graph ---------------------------------------------------------------

    def _on_map(self, msg: RiskCostMap) -> None:
        with self._arrived:
            self._maps.setdefault(stamp_ns(msg.header.stamp), []).append(msg)
            self._arrived.notify_all()

    def _on_confidence(self, data: bytes) -> None:
        try:
            msg = read_image(data)
            if msg.encoding != '32FC1' or msg.step < 4 * msg.width:
                raise ValueError(f'{msg.encoding} {msg.width}×{msg.height} step {msg.step}')
            rows = np.frombuffer(msg.data, dtype='<f4', count=msg.height * msg.step // 4)
            confidence = rows.reshape(msg.height, msg.step // 4)[:, : msg.width]
        except ValueError as exc:
            self._log.warning(f'ignoring an unreadable confidence image: {exc}')
            return
        with self._arrived:
            self._confidence[stamp_ns(msg.header.stamp)] = np.asarray(confidence, np.float32)
            self._arrived.notify_all()

    def _call(self, client: Any, request: Any, timeout: float) -> Any:
        """Call a service from the worker thread and wait for the response.

        The request is sent again every RESEND_S without a response: a service that answers
        before it has matched this client's response reader drops the response (Fast DDS:
        "failed to send response"), which happens right after discovery.
        """
        deadline = time.monotonic() + timeout
        try:
            while not client.service_is_ready():
                self._check_alive(deadline, f'service {client.srv_name}')
                time.sleep(0.05)
            while True:
                future = client.call_async(request)
                resend = time.monotonic() + RESEND_S
                while not future.done() and time.monotonic() < resend:
                    self._check_alive(deadline, f'a response of {client.srv_name}')
                    time.sleep(0.002)
                if future.done():
                    return future.result()
                client.remove_pending_request(future)
        except RCLError:  # ROS shut down (SIGINT) between two checks
            self._check_alive(deadline, f'service {client.srv_name}')
            raise

    def _publish(self, publisher: Publisher, msg: Any) -> None:
        """Publish from the evaluation thread; EvaluationAbortedError once ROS shut down."""
        try:
            publisher.publish(msg)
        except RCLError:  # SIGINT between the thread's checks invalidated the context
            if not ok(context=self.context):
                raise EvaluationAbortedError('ROS shut down') from None
            raise

    def _check_alive(self, deadline: float, what: str) -> None:
        if not ok(context=self.context):
            raise EvaluationAbortedError('ROS shut down')
        if time.monotonic() > deadline:
            raise EvaluationAbortedError(f'no {what} within {deadline:.0f} s')

    def _configure(self, request: Setting) -> None:
        """Set the segmentation node's method, T, K, λ, measure, cvar_alpha and class costs."""
        names = [AEROSCAPES_CLASSES[c] for c in self._config.non_traversable]
        values = {
            'method': request.segmenter_method,
            'num_samples': max(request.num_samples, 1),
            'num_bootstraps': max(request.num_bootstraps, 1),
            'risk_weight': request.risk_weight,
            'uncertainty_measure': request.measure,
            'cvar_alpha': request.cvar_alpha or self._config.cvar_alpha,  # 0: not cvar
            'class_costs': list(self._config.class_costs),
            'non_traversable': names or [''],  # [''] is a string array; [] has no type
        }
        request_msg = SetParameters.Request(
            parameters=[
                Parameter(k, value=v).to_parameter_msg()  # type: ignore[no-untyped-call]
                for k, v in values.items()
            ]
        )
        response = self._call(self._segmentation_parameters, request_msg, 60.0)
        rejected = [r.reason for r in response.results if not r.successful]
        if rejected:
            raise EvaluationAbortedError(f'segmentation node rejected {values}: {rejected}')
        with self._arrived:
            self._maps.clear()  # made before the change
        self._configured = request

    # -- the map source of the evaluation loop ----------------------------------------------

    def segment(self, frame: PreparedFrame, request: Setting) -> MapAnswer | str:
        """The graph's map of the frame for ``request`` (resending the frame), or why none."""
        if request != self._configured:
            self._configure(request)
        header = Header(frame_id='uav_camera')
        header.stamp.sec, header.stamp.nanosec = divmod(frame.stamp_ns, 1_000_000_000)
        image = image_msg(header, frame.image, 'rgb8')
        timeout = self._p['result_timeout']
        refused: list[str] = []
        for _ in range(1 + self._p['max_resends']):
            with self._arrived:
                self._confidence.pop(frame.stamp_ns, None)
            self._publish(self._image_pub, image)
            found = self._wait_for_map(frame, request, time.monotonic() + timeout, refused)
            if found is not None:
                return found
            self._log.warning(
                f'no cost map made with {request.label()} for frame {frame.index} in {timeout} s'
            )
        reason = f'timeout: no cost map made with {request.label()}'
        if refused:
            reason += f' (refused {len(refused)} made with {refused[-1]})'
        return reason

    def _wait_for_map(
        self, frame: PreparedFrame, request: Setting, deadline: float, refused: list[str]
    ) -> MapAnswer | None:
        """Wait for the frame's map made with ``request`` and its confidence image."""
        accepted: RiskCostMap | None = None
        with self._arrived:
            while ok(context=self.context) and time.monotonic() < deadline:
                for msg in self._maps.pop(frame.stamp_ns, []):
                    problem = map_mismatch(
                        request,
                        self._config,
                        method=msg.method,
                        measure=msg.uncertainty_measure,
                        num_samples=msg.num_samples,
                        risk_weight=msg.risk_weight,
                        class_costs=msg.class_costs,
                        cvar_alpha=msg.cvar_alpha,
                    )
                    if problem is None:
                        accepted = msg
                    else:
                        refused.append(problem)
                        self._log.warning(
                            f'refusing the cost map of frame {frame.index}: made with {problem}'
                        )
                confidence = self._confidence.get(frame.stamp_ns)
                if accepted is not None and confidence is not None:
                    geometry = geometry_of(accepted.info)
                    plan = self._plan_fn(geometry, accepted.header.frame_id, frame.stamp_ns)
                    return MapAnswer(_segmentation(accepted, confidence), plan)
                self._arrived.wait(0.1)
        return None

    def ground_truth(self, frame: PreparedFrame, cost: npt.NDArray[np.float32]) -> None:
        """Publish the frame's ground-truth cost map on evaluation/ground_truth_map."""
        height, width = frame.labels.shape
        header = Header(frame_id=self._p['frame_id'])
        header.stamp.sec, header.stamp.nanosec = divmod(frame.stamp_ns, 1_000_000_000)
        msg = risk_costmap_msg(
            header,
            MapGeometry(height, width, 1.0, 0.0, 0.0),
            method=RiskCostMap.METHOD_GROUND_TRUTH,
            measure=RiskCostMap.MEASURE_NONE,
            num_samples=0,
            risk_weight=0.0,
            class_cost=cost,
            uncertainty=np.zeros_like(cost),
            cost=cost,
            labels=frame.labels,
            class_names=AEROSCAPES_CLASSES,
            class_costs=self._config.planned_class_costs,
            inference_ms=0.0,
        )
        self._publish(self._gt_pub, msg)

    def _plan_fn(self, geometry: MapGeometry, map_frame: str, stamp: int) -> Any:
        """plan_fn(start, goal) -> path for evaluate_paths, through /plan_path."""

        def pose(cell: tuple[int, int]) -> PoseStamped:
            msg = PoseStamped()
            msg.header.frame_id = map_frame
            msg.pose.position.x, msg.pose.position.y = cell_centre(geometry, *cell)
            msg.pose.orientation.w = 1.0
            return msg

        def plan_fn(start: tuple[int, int], goal: tuple[int, int]) -> npt.NDArray[np.int64]:
            request = GetPlan.Request(start=pose(start), goal=pose(goal), tolerance=0.0)
            deadline = time.monotonic() + self._p['result_timeout']
            while True:  # until the planner plans on this frame's map
                path = self._call(self._planner, request, self._p['result_timeout']).plan
                if stamp_ns(path.header.stamp) == stamp:
                    break
                self._check_alive(deadline, f'plan on the map of stamp {stamp}')
                time.sleep(0.01)
            if not path.poses:
                raise NoPathError(f'planner_node found no path from {start} to {goal}')
            cells = [
                point_to_pixel(geometry, p.pose.position.x, p.pose.position.y) for p in path.poses
            ]
            return np.asarray(cells, dtype=np.int64)

        return plan_fn

    # -- the evaluation ---------------------------------------------------------------------

    def _run(self) -> None:
        """Evaluate; a failure ends the node: one line (a bug: its traceback) and status 1."""
        try:
            self._evaluate()
        except EvaluationAbortedError as exc:
            self._log.error(f'evaluation aborted: {exc}')
            self.exit_code = 1
        except (ValueError, OSError) as exc:  # bad bag content, a report that cannot be written
            self._log.error(f'evaluation failed: {exc}')
            self.exit_code = 1
        except Exception:  # a bug: the node must not spin on without its evaluation
            if ok(context=self.context):
                self._log.error(f'evaluation failed:\n{traceback.format_exc()}')
            else:  # a call into rclpy while it shut down (SIGINT)
                self._log.error('evaluation aborted: ROS shut down')
            self.exit_code = 1
        if self._p['shutdown_when_done'] or self.exit_code:
            try_shutdown(context=self.context)

    def _evaluate(self) -> None:
        log = self._log
        account, frames = prepare_frames(self._bag, self._config, progress=False)
        log.info(
            f'{len(frames)} of {account.total} frames usable, '
            f'{len(self._config.settings)} settings'
        )
        evaluation = run_evaluation(self._bag, account, frames, self._config, self, progress=False)
        written = write_report(evaluation, Path(self._p['output_dir']))
        self._publish(self._summary_pub, _summary_msg(evaluation, self.get_clock().now().to_msg()))
        # Delivered before the node shuts down (shutdown_when_done), not lost in flight.
        while time.monotonic() < self._started + DISCOVERY_S and ok(context=self.context):
            time.sleep(0.05)
        acked = Duration(seconds=SUMMARY_ACK_TIMEOUT_S)
        if ok(context=self.context) and not self._summary_pub.wait_for_all_acked(acked):
            log.warning(f'/evaluation/summary not acknowledged within {SUMMARY_ACK_TIMEOUT_S} s')
        print(summary_table(evaluation), flush=True)
        print(f'report: {", ".join(str(p) for p in written)}', flush=True)

    def destroy_node(self) -> None:
        """Let the evaluation thread finish its current wait, then destroy the node."""
        self._worker.join(timeout=2.0)
        super().destroy_node()  # type: ignore[no-untyped-call]


def _segmentation(msg: RiskCostMap, confidence: npt.NDArray[np.float32]) -> FrameSegmentation:
    """The segmentation a RiskCostMap and its confidence image carry."""
    return FrameSegmentation(
        costmap_layer(msg, 'labels', np.uint8),
        costmap_layer(msg, 'class_cost'),
        costmap_layer(msg, 'uncertainty'),
        confidence,
        msg.inference_ms,
    )


def _summary_msg(evaluation: Evaluation, stamp: Any) -> EvaluationSummary:
    msg = EvaluationSummary()  # type: ignore[no-untyped-call]
    msg.header.stamp = stamp
    msg.bag = str(evaluation.bag)
    msg.frames_total = evaluation.frames.total
    msg.frames_evaluated = evaluation.frames.evaluated
    msg.frames_skipped = len(evaluation.frames.skipped)
    for skipped in evaluation.frames.skipped:
        entry = SkippedFrameMsg(  # type: ignore[no-untyped-call]
            index=skipped.index, reason=SKIP_REASONS[skipped.cause], detail=skipped.reason
        )
        entry.stamp.sec, entry.stamp.nanosec = divmod(skipped.stamp_ns or 0, 1_000_000_000)
        msg.skipped.append(entry)
    for s in evaluation.summaries:
        setting = s.setting
        msg.results.append(
            MethodResult(  # type: ignore[no-untyped-call]
                method=setting.base or setting.method,
                control=setting.method if setting.base else MethodResult.CONTROL_NONE,
                uncertainty_measure=(
                    MethodResult.MEASURE_NONE
                    if setting.method == MethodResult.METHOD_GROUND_TRUTH
                    else setting.measure
                ),
                risk_weight=s.risk_weight,
                num_samples=s.num_samples,
                num_bootstraps=s.num_bootstraps,
                mean_expected_cost=s.mean_expected_cost,
                mean_actual_cost=s.mean_actual_cost,
                mean_surprise=s.mean_surprise,
                ci95_low=s.ci95[0],
                ci95_high=s.ci95[1],
                paths=s.paths,
                failed_paths=s.failed_paths,
                inference_ms=s.inference_ms if math.isfinite(s.inference_ms) else 0.0,
            )
        )
    return msg


def main(args: list[str] | None = None) -> int:
    """Run the evaluator node until its evaluation is done."""
    return run_node(EvaluatorNode, args)
