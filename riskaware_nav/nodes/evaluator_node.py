"""evaluator_node: replay a bag through the running graph and score it with the surprise factor.

For every setting (method, λ, T, K) it sets the segmentation node's parameters, publishes each
frame, waits for that frame's RiskCostMap (matched by stamp; resent after a timeout, reported
skipped if it never comes), plans every start/goal pair through the planner's /plan_path
service, and scores the paths against the bag's ground-truth labels. The numbers are those of
``riskaware-nav evaluate`` for the same seed.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import rclpy
from geometry_msgs.msg import PoseStamped
from nav_msgs.srv import GetPlan
from rcl_interfaces.srv import SetParameters
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from riskaware_nav.bags import IMAGE_TOPIC, LABEL_TOPIC, check_bag
from riskaware_nav.classes import AEROSCAPES_CLASSES
from riskaware_nav.evaluation import (
    Evaluation,
    EvaluationConfig,
    PathRecord,
    PreparedFrame,
    QualitativeFrame,
    Setting,
    SkippedFrame,
    evaluate_paths,
    machine,
    prepare_frames,
    settings,
    summarize_all,
)
from riskaware_nav.grid import MapGeometry, cell_centre, point_to_pixel
from riskaware_nav.msg import EvaluationSummary, MethodResult, RiskCostMap
from riskaware_nav.nodes._main import run_node
from riskaware_nav.nodes.messages import (
    MAP_QOS,
    costmap_layer,
    geometry_of,
    image_msg,
    image_qos,
    risk_costmap_msg,
    stamp_ns,
)
from riskaware_nav.planner import NoPathError
from riskaware_nav.report import summary_table, write_report
from riskaware_nav.sampler import Segmentation

#: Parameters and their defaults; config/riskaware_nav.yaml documents each one.
PARAMETERS: dict[str, Any] = {
    'bag': '',
    'image_topic': IMAGE_TOPIC,
    'label_topic': LABEL_TOPIC,
    'output_dir': 'evaluation',
    'methods': ['ground_truth', 'deterministic', 'dropout', 'bootstrap'],
    'risk_weights': [8.0],
    'samples': [5],
    'bootstraps': [5],
    'pairs': 10,
    'seed': 0,
    'unlabelled_cost': -1.0,
    'result_timeout': 30.0,
    'max_resends': 2,
    'segmentation_node': 'segmentation_node',
    'frame_id': 'map',
    'shutdown_when_done': True,
}


SUMMARY_ACK_TIMEOUT_S = 5.0
"""How long the evaluator waits for its subscribers to acknowledge the summary."""
DISCOVERY_S = 3.0
"""The evaluator lives at least this long: a summary published sooner may precede the discovery
of subscribers that started with it (DDS discovery takes up to a second or so on loopback)."""


class EvaluationAbortedError(RuntimeError):
    """The graph did not answer (no segmentation node, no planner) or ROS shut down."""


class EvaluatorNode(Node):
    """Replays a bag into the graph and writes the surprise-factor report."""

    def __init__(self) -> None:
        super().__init__('evaluator_node')
        for name, default in PARAMETERS.items():
            self.declare_parameter(name, default)
        p = {name: self.get_parameter(name).value for name in PARAMETERS}
        if not p['bag']:
            raise ValueError('the bag parameter is required (-p bag:=PATH)')
        self._bag = Path(p['bag'])
        check_bag(self._bag, image_topic=p['image_topic'], label_topic=p['label_topic'])
        self._config = EvaluationConfig(
            settings=tuple(
                settings(p['methods'], p['risk_weights'], p['samples'], p['bootstraps'])
            ),
            pairs=p['pairs'],
            seed=p['seed'],
            unlabelled_cost=None if p['unlabelled_cost'] < 0 else p['unlabelled_cost'],
            image_topic=p['image_topic'],
            label_topic=p['label_topic'],
        )
        self._p = p
        self.exit_code = 0
        self._started = time.monotonic()
        self._maps: dict[int, list[RiskCostMap]] = {}
        self._arrived = threading.Condition()
        self._image_pub = self.create_publisher(
            Image, 'uav/camera/image_raw', image_qos('reliable')
        )
        self._gt_pub = self.create_publisher(RiskCostMap, 'risk_costmap/full', MAP_QOS)
        self._summary_pub = self.create_publisher(EvaluationSummary, 'evaluation/summary', MAP_QOS)
        self.create_subscription(RiskCostMap, 'risk_costmap/full', self._on_map, MAP_QOS)
        self._planner = self.create_client(GetPlan, 'plan_path')
        self._parameters = self.create_client(
            SetParameters, f'/{p["segmentation_node"]}/set_parameters'
        )
        self._worker = threading.Thread(target=self._run, name='evaluation', daemon=True)
        self._worker.start()

    # -- talking to the graph ---------------------------------------------------------------

    def _on_map(self, msg: RiskCostMap) -> None:
        with self._arrived:
            self._maps.setdefault(stamp_ns(msg.header.stamp), []).append(msg)
            self._arrived.notify_all()

    def _call(self, client: Any, request: Any, timeout: float) -> Any:
        """Call a service from the worker thread and wait for the response."""
        deadline = time.monotonic() + timeout
        while not client.service_is_ready():
            self._check_alive(deadline, f'service {client.srv_name}')
            time.sleep(0.05)
        future = client.call_async(request)
        while not future.done():
            self._check_alive(deadline, f'a response of {client.srv_name}')
            time.sleep(0.002)
        return future.result()

    def _check_alive(self, deadline: float, what: str) -> None:
        if not rclpy.ok(context=self.context):
            raise EvaluationAbortedError('ROS shut down')
        if time.monotonic() > deadline:
            raise EvaluationAbortedError(f'no {what} within {deadline:.0f} s')

    def _configure(self, setting: Setting) -> None:
        """Set the segmentation node's method, T, K and λ."""
        values = {
            'method': setting.method,
            'num_samples': max(setting.num_samples, 1),
            'num_bootstraps': max(setting.num_bootstraps, 1),
            'risk_weight': setting.risk_weight,
        }
        request = SetParameters.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        )
        response = self._call(self._parameters, request, 60.0)
        rejected = [r.reason for r in response.results if not r.successful]
        if rejected:
            raise EvaluationAbortedError(f'segmentation node rejected {values}: {rejected}')

    def _costmap(self, setting: Setting, frame: PreparedFrame) -> RiskCostMap | None:
        """The frame's cost map for the setting (resending the frame), None on timeout."""
        header = Header(frame_id='uav_camera')
        header.stamp.sec, header.stamp.nanosec = divmod(frame.stamp_ns, 1_000_000_000)
        if setting.method == 'ground_truth':
            msg = self._ground_truth_map(header, frame)
            self._gt_pub.publish(msg)
            return msg
        image = image_msg(header, frame.image, 'rgb8')
        timeout = self._p['result_timeout']
        for _ in range(1 + self._p['max_resends']):
            self._image_pub.publish(image)
            deadline = time.monotonic() + timeout
            with self._arrived:
                while True:
                    found = [m for m in self._maps.pop(frame.stamp_ns, []) if _made_by(m, setting)]
                    if found:
                        return found[-1]
                    if time.monotonic() > deadline or not rclpy.ok(context=self.context):
                        break
                    self._arrived.wait(0.1)
            self.get_logger().warning(f'no cost map for frame {frame.index} in {timeout} s')
        return None

    def _ground_truth_map(self, header: Header, frame: PreparedFrame) -> RiskCostMap:
        height, width = frame.labels.shape
        header = Header(stamp=header.stamp, frame_id=self._p['frame_id'])
        return risk_costmap_msg(
            header,
            MapGeometry(height, width, 1.0, 0.0, 0.0),
            method='ground_truth',
            measure='none',
            num_samples=0,
            risk_weight=0.0,
            class_cost=frame.gt_cost,
            uncertainty=np.zeros_like(frame.gt_cost),
            cost=frame.gt_cost,
            labels=frame.labels,
            class_names=AEROSCAPES_CLASSES,
            class_costs=np.asarray(self._config.class_costs, dtype=np.float32),
            inference_ms=0.0,
        )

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
        try:
            self._evaluate()
        except EvaluationAbortedError as exc:
            self.get_logger().error(f'evaluation aborted: {exc}')
            self.exit_code = 1
        if self._p['shutdown_when_done']:
            rclpy.try_shutdown(context=self.context)

    def _evaluate(self) -> None:
        log = self.get_logger()
        account, frames = prepare_frames(self._bag, self._config)
        log.info(
            f'{len(frames)} of {account.total} frames usable, '
            f'{len(self._config.settings)} settings'
        )
        records: list[PathRecord] = []
        timings: dict[Setting, list[float]] = {s: [] for s in self._config.settings}
        timed_out: dict[int, SkippedFrame] = {}
        figure = (
            QualitativeFrame(frames[0].index, frames[0].image, frames[0].labels)
            if frames
            else None
        )
        for setting in self._config.settings:
            if setting.method != 'ground_truth':
                self._configure(setting)
            for frame in frames:
                msg = self._costmap(setting, frame)
                if msg is None:
                    reason = f'timeout: no cost map for {setting.label()}'
                    timed_out.setdefault(
                        frame.index, SkippedFrame(frame.index, frame.stamp_ns, reason)
                    )
                    continue
                geometry, class_cost = geometry_of(msg.info), costmap_layer(msg, 'class_cost')
                plan_fn = self._plan_fn(geometry, msg.header.frame_id, frame.stamp_ns)
                results = evaluate_paths(frame.pairs, plan_fn, class_cost, frame.gt_cost)
                records.extend(
                    PathRecord(setting, frame.index, frame.stamp_ns, r._replace(path=None))
                    for r in results
                )
                timings[setting].append(float(msg.inference_ms))
                if figure is not None and frame.index == figure.index:
                    if results[0].path is not None:
                        figure.paths[setting] = results[0].path
                    if setting.method != 'ground_truth':
                        figure.segmentations.setdefault(setting.method, _segmentation(msg))
            log.info(f'{setting.label()}: {len(frames)} frames done')
        records = [r for r in records if r.frame_index not in timed_out]
        account.skipped.extend(timed_out.values())
        account.evaluated = len(frames) - len(timed_out)
        summaries = summarize_all(self._config, records, timings)
        evaluation = Evaluation(
            self._bag, self._config, account, summaries, records, figure, machine()
        )
        written = write_report(evaluation, Path(self._p['output_dir']))
        self._summary_pub.publish(_summary_msg(evaluation, self.get_clock().now().to_msg()))
        # Delivered before the node shuts down (shutdown_when_done), not lost in flight.
        while time.monotonic() < self._started + DISCOVERY_S and rclpy.ok(context=self.context):
            time.sleep(0.05)
        acked = Duration(seconds=SUMMARY_ACK_TIMEOUT_S)
        if rclpy.ok(context=self.context) and not self._summary_pub.wait_for_all_acked(acked):
            log.warning(f'/evaluation/summary not acknowledged within {SUMMARY_ACK_TIMEOUT_S} s')
        print(summary_table(evaluation), flush=True)
        print(f'report: {", ".join(str(p) for p in written)}', flush=True)

    def destroy_node(self) -> None:
        """Let the evaluation thread finish its current wait, then destroy the node."""
        self._worker.join(timeout=2.0)
        super().destroy_node()


def _made_by(msg: RiskCostMap, setting: Setting) -> bool:
    """Whether a cost map is the segmentation node's answer for this setting."""
    return msg.method == setting.method and math.isclose(
        msg.risk_weight, setting.risk_weight, rel_tol=1e-6, abs_tol=1e-6
    )


def _segmentation(msg: RiskCostMap) -> Segmentation:
    """The Segmentation a RiskCostMap carries (for the qualitative figure)."""
    return Segmentation(
        costmap_layer(msg, 'labels', np.uint8),
        costmap_layer(msg, 'class_cost'),
        costmap_layer(msg, 'uncertainty'),
        msg.method,
        msg.num_samples,
        msg.inference_ms,
    )


def _summary_msg(evaluation: Evaluation, stamp: Any) -> EvaluationSummary:
    msg = EvaluationSummary()
    msg.header.stamp = stamp
    msg.bag = str(evaluation.bag)
    msg.frames_total = evaluation.frames.total
    msg.frames_evaluated = evaluation.frames.evaluated
    msg.frames_skipped = len(evaluation.frames.skipped)
    msg.skipped_reasons = [
        f'{s.index} {s.stamp_ns}: {s.reason}' for s in evaluation.frames.skipped
    ]
    for s in evaluation.summaries:
        msg.results.append(
            MethodResult(
                method=s.method,
                risk_weight=s.risk_weight,
                num_samples=s.samples,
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
