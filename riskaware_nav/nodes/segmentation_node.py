# mypy: disable-error-code="no-untyped-call"
# (rclpy leaves Node.get_logger, Node.destroy_node, QoSProfile and Timer.reset unannotated.)
"""segmentation_node: aerial images → risk-aware cost map (OccupancyGrid + RiskCostMap)."""

from __future__ import annotations

import functools
import threading
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import OccupancyGrid
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.publisher import Publisher
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from std_msgs.msg import Header

from riskaware_nav.io.images import ImageError, decode_compressed, decode_image
from riskaware_nav.maps.costmap import risk_aware_cost
from riskaware_nav.maps.grid import MapGeometry, check_geometry, cost_to_occupancy
from riskaware_nav.maps.pacing import LinkPacer
from riskaware_nav.msg import (  # type: ignore[attr-defined]  # generated, no __all__
    CompactRiskCostMap,
    RiskCostMap,
)
from riskaware_nav.nodes._main import run_node
from riskaware_nav.nodes.cdr import (
    compact_risk_costmap_cdr,
    occupancy_grid_cdr,
    read_image,
    risk_costmap_cdr,
)
from riskaware_nav.nodes.counts import Counts
from riskaware_nav.nodes.debug_images import DEBUG_IMAGES, publish_debug
from riskaware_nav.nodes.intra_process import IntraProcessPublisher
from riskaware_nav.nodes.latest_slot import LatestSlot
from riskaware_nav.nodes.lifecycle import ManagedNode
from riskaware_nav.nodes.messages import MAP_QOS, CostMap, SensorSubscription, image_qos
from riskaware_nav.nodes.parameter_spec import ParameterError
from riskaware_nav.nodes.stages import mark, mark_message
from riskaware_nav.nodes.subscribed_maps import SubscribedMaps
from riskaware_nav.nodes.tables import SEGMENTATION_PARAMETERS
from riskaware_nav.perception.checkpoint import (
    DROPOUT_CHECKPOINT,
    LoadedModel,
    default_weights_dir,
    load_checkpoint,
    shipped_bootstrap_checkpoints,
)
from riskaware_nav.perception.sampler import Segmenter
from riskaware_nav.perception.threads import pin_thread_pool
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES

NAMES = tuple(spec.name for spec in SEGMENTATION_PARAMETERS)
MIN_FOCAL_PX, MAX_FOCAL_PX = 1.0, 1e7
"""CameraInfo focal lengths outside these bounds (or NaN) are ignored: no camera has them."""
LINK_POLL_S = 0.05
"""How often held link maps look for the acknowledgement of the last ones (s)."""
KEPT_POLL_S = 0.2
"""How often a map kept while nobody subscribed looks for a subscriber (s)."""


class LoadingCancelledError(Exception):
    """The node was stopped while its models loaded."""


class Frame(NamedTuple):
    """A decoded camera frame waiting for inference."""

    header: Header
    image: npt.NDArray[np.uint8]


class SegmentationNode(ManagedNode):
    """Segments /uav/camera/image_raw(/compressed) and publishes /risk_costmap(/full)."""

    def __init__(self) -> None:
        super().__init__('segmentation_node')
        self.declare_table(SEGMENTATION_PARAMETERS, self._invalid)
        self.counts = Counts(('received', 'processed', 'bad_input', 'errors', 'camera_infos'))
        self._cancel_loading = threading.Event()
        self._segmenter: Segmenter | None = None
        self._threads: list[tuple[LatestSlot[Any], float]] = []  # (thread, seconds to stop)
        # The full map's C for a planner_node of this process (which then takes it from here,
        # not over DDS), from the node's start: the planner may activate first.
        self._intra_full: IntraProcessPublisher[CostMap] = IntraProcessPublisher(
            self, 'risk_costmap/full'
        )

    def configure(self) -> None:
        """Load the models on a new inference thread, make the publishers and their threads."""
        self._cancel_loading.clear()
        # Every torch call of the node runs on the inference thread, which loads the models
        # too. Torch work on a second thread gives OpenMP a second thread pool, more pool
        # threads than cores, and libgomp then stops spinning between parallel regions: every
        # torch op pays a thread wake-up (about 70 µs here), which doubled the inference time.
        # Its depth-1 slot holds the newest decoded frame; a frame replaced there is dropped.
        self._inference: LatestSlot[Frame] = LatestSlot(
            'inference', self._process, self._inference_failed, setup=self._load_segmenter
        )
        self._threads = [(self._inference, 5.0)]
        # Raises for a missing or bad checkpoint. SIGINT or SIGTERM while the models load end
        # the node: the loading stops at its next checkpoint, so no thread of torch outlives it.
        try:
            if not self._inference.wait_ready(lambda: not self.context.ok()):
                raise ExternalShutdownException
        except (KeyboardInterrupt, ExternalShutdownException):
            self._cancel_loading.set()
            if not self._inference.stop(timeout=30.0):
                self.get_logger().error('the model loading did not stop within 30 s')
            raise
        if (reason := self._invalid('num_bootstraps', self._value('num_bootstraps'))) is not None:
            raise ParameterError(reason)
        self._last_inference_ms = 0.0
        self._focal_px: tuple[float, int] | None = None  # (fx, image width) from CameraInfo

        self._grid_pub = self.create_lifecycle_publisher(OccupancyGrid, 'risk_costmap', MAP_QOS)
        self._compact_pub = self.create_lifecycle_publisher(
            CompactRiskCostMap, 'risk_costmap/compact', MAP_QOS
        )
        self._full_pub = self.create_lifecycle_publisher(RiskCostMap, 'risk_costmap/full', MAP_QOS)
        # Each map goes out on its own thread, newest first: a write that blocks on a slow
        # link holds up that topic only, and a map it could not send yet is replaced (keep last).
        self._map_threads: dict[str, LatestSlot[Callable[[], None]]] = {
            name: LatestSlot(
                f'publish {name}',
                lambda job: job(),
                functools.partial(self._publish_failed, name),
            )
            for name in ('compact', 'grid', 'full', 'debug')
        }
        self._threads += [(thread, 1.0) for thread in self._map_threads.values()]
        # A map nobody subscribes to is kept unserialized, for a subscriber that comes later.
        pubs = {'compact': self._compact_pub, 'grid': self._grid_pub, 'full': self._full_pub}
        self._subscribed = SubscribedMaps(self._map_threads, pubs, self.context.ok)
        self.create_timer(KEPT_POLL_S, self._subscribed.send_kept)
        self._map_bytes = dict.fromkeys(('compact', 'grid', 'full'), 0)  # of the last map sent
        # The compact map and the grid (the maps of a radio link): with link_pacing, one
        # frame's in flight; without, every frame's at once.
        self._link_pacer: LinkPacer[tuple[Callable[[], None], ...]] = LinkPacer()
        self._link_pacing = bool(self._value('link_pacing'))
        self._debug = {
            name: self.create_lifecycle_publisher(Image, f'segmentation/{name}', 1)
            for name in DEBUG_IMAGES
        }
        # The top mean softmax probability per cell (32FC1), for calibration (evaluator_node).
        self._debug['confidence'] = self.create_lifecycle_publisher(
            Image, 'segmentation/confidence', MAP_QOS
        )
        self._diagnostics = self.create_diagnostics(self._publish_diagnostics)
        assert self._segmenter is not None  # loaded: wait_ready returned
        self.get_logger().info(
            f'ready: {self._value("method")}, {self._num_bootstraps_loaded} bootstrap members, '
            f'device {self._segmenter.device}'
        )

    def activate(self) -> None:
        """Subscribe to the camera."""
        # DDS keeps a few frames so every one reaches the callback: the node's own depth-1
        # slot does the dropping, and counts it.
        qos = image_qos(self.get_parameter('image_reliability').value, depth=5)
        # Raw: read_image takes the pixels as a view of the bytes (rclpy: 1.3 ms at 1280×720).
        self.create_subscription(Image, 'uav/camera/image_raw', self._on_image, qos, raw=True)
        self.create_subscription(
            CompressedImage, 'uav/camera/image_raw/compressed', self._on_compressed, qos
        )
        SensorSubscription(self, CameraInfo, 'uav/camera/camera_info', self._on_camera_info)
        if self._link_pacing:
            self.create_timer(LINK_POLL_S, self._release_link_maps)

    # -- set-up -----------------------------------------------------------------------------

    def _load_segmenter(self) -> None:
        """Load the models (on the inference thread, on a CPU of its own: pin_thread_pool)."""
        pin_thread_pool()
        weights = default_weights_dir()
        dropout = self._value('dropout_checkpoint') or str(weights / DROPOUT_CHECKPOINT)
        bootstraps = self._value('bootstrap_checkpoints') or [
            str(p) for p in shipped_bootstrap_checkpoints()
        ]
        self._num_bootstraps_loaded = len(bootstraps)
        max_batch = self._value('max_batch')
        self._segmenter = Segmenter(
            self._load(dropout),
            [self._load(path) for path in bootstraps],
            device=self._value('device'),
            precision=self._value('precision'),
            max_batch=max_batch if max_batch > 0 else None,
            seed=self._value('seed'),
        )

    def _load(self, path: str) -> LoadedModel:
        """Load a checkpoint, unless the node is stopping."""
        if self._cancel_loading.is_set():
            raise LoadingCancelledError(path)
        return load_checkpoint(path)

    def _value(self, name: str) -> Any:
        """A parameter's value (an empty list is a list, whatever its declared type)."""
        value = self.get_parameter(name).value
        return list(value) if name in ('non_traversable', 'bootstrap_checkpoints') else value

    def _invalid(self, name: str, value: Any) -> str | None:
        """Why a value the table accepts is refused by this node's state, or None."""
        loaded = getattr(self, '_num_bootstraps_loaded', None)
        if name == 'num_bootstraps' and loaded is not None and value > loaded:
            return f'num_bootstraps {value} exceeds the {loaded} bootstrap members loaded'
        return None

    # -- input ------------------------------------------------------------------------------

    def _on_image(self, data: bytes) -> None:
        mark_message('image_callback', data)
        try:
            msg = read_image(data)
        except ValueError as exc:
            self.counts.add('received')
            self._bad_input('message', exc, f'skipping an unreadable Image message: {exc}')
            return
        self._accept(
            msg.header,
            lambda max_pixels: decode_image(
                msg.encoding, msg.height, msg.width, msg.step, msg.data, max_pixels=max_pixels
            ),
        )

    def _on_compressed(self, msg: CompressedImage) -> None:
        self._accept(
            msg.header,
            lambda max_pixels: decode_compressed(msg.format, msg.data, max_pixels=max_pixels),
        )

    def _accept(self, header: Header, decode: Any) -> None:
        """Decode a frame into the depth-1 input slot (a newer frame replaces a waiting one)."""
        self.counts.add('received')
        try:
            image = decode(self._value('max_image_pixels'))
        except ImageError as exc:
            stamp = f'{header.stamp.sec}.{header.stamp.nanosec:09d}'
            self._bad_input('image', exc, f'skipping frame at {stamp}: {exc}')
            return
        if image.ndim == 2:
            image = np.repeat(image[:, :, None], 3, axis=2)
        self._inference.put(Frame(header, image))
        # Hand the GIL to the woken inference thread now: otherwise it waits until the
        # executor's own Python work ends and it blocks in rcl_wait (0.4–0.5 ms a frame here).
        time.sleep(0)

    def _on_camera_info(self, msg: CameraInfo) -> None:
        """Take a CameraInfo's focal length, or ignore a bad one; count either once handled."""
        fx = float(msg.k[0])
        if MIN_FOCAL_PX <= fx <= MAX_FOCAL_PX and msg.width > 0:
            self._focal_px = (fx, int(msg.width))
        else:
            text = f'ignoring CameraInfo with fx={fx} and width={msg.width}'
            self._bad_input('camera_info', text, text)
        self.counts.add('camera_infos')

    def _bad_input(self, kind: str, reason: object, text: str) -> None:
        """Count a bad input by kind; log it unless its reason was logged in the last 2 s."""
        if (line := self.counts.problem(kind, str(reason), text)) is not None:
            self.get_logger().warning(line)

    # -- inference --------------------------------------------------------------------------

    def _inference_failed(self, frame: Frame, exc: BaseException) -> None:
        stamp = f'{frame.header.stamp.sec}.{frame.header.stamp.nanosec:09d}'
        if isinstance(exc, ValueError):  # this frame with these parameters makes no map
            self._bad_input('inference', exc, f'skipping frame at {stamp}: {exc}')
        else:
            line = self.counts.failure('inference', f'skipping frame at {stamp}', exc)
            if line is not None:
                self.get_logger().error(line)

    def _process(self, frame: Frame) -> None:
        mark('inference_start', frame.header.stamp.sec)
        p = {name: self._value(name) for name in NAMES}
        height, width = frame.image.shape[:2]
        map_h, map_w = p['map_size'] if min(p['map_size']) > 0 else (height, width)
        class_costs = np.asarray(p['class_costs'], dtype=np.float32)
        assert self._segmenter is not None  # loaded before the first frame, kept while running
        seg = self._segmenter.segment(
            frame.image,
            method=p['method'],
            num_samples=p['num_samples'],
            num_bootstraps=p['num_bootstraps'],
            measure=p['uncertainty_measure'],
            class_costs=class_costs,
            output_size=(map_h, map_w),
            cvar_alpha=p['cvar_alpha'],
            class_probabilities=p['class_probabilities'] or p['compact_class_probabilities'],
        )
        # For log_probability fusion: the mean softmax in the full map, the compact map or both.
        full_probabilities = seg.class_probabilities if p['class_probabilities'] else None
        compact_probabilities = (
            seg.class_probabilities if p['compact_class_probabilities'] else None
        )
        mark('inference_end', frame.header.stamp.sec)
        non_traversable = [AEROSCAPES_CLASSES.index(n) for n in p['non_traversable'] if n]
        cost = risk_aware_cost(
            seg.class_cost,
            seg.uncertainty,
            p['risk_weight'],
            labels=seg.labels,
            non_traversable=non_traversable,
        )
        header = Header(stamp=frame.header.stamp, frame_id=p['frame_id'])
        geometry = check_geometry(
            MapGeometry(map_h, map_w, self._resolution(p, width, map_w), *p['origin'])
        )
        layer_costs = np.where(
            np.isin(np.arange(len(class_costs)), non_traversable), np.inf, class_costs
        )
        about = {
            'method': seg.method,
            'measure': p['uncertainty_measure'],
            'num_samples': seg.num_samples,
            'risk_weight': p['risk_weight'],
            'cvar_alpha': p['cvar_alpha'] if p['uncertainty_measure'] == 'cvar' else 0.0,
            'labels': seg.labels,
            'uncertainty': seg.uncertainty,
            'class_names': AEROSCAPES_CLASSES,
            'class_costs': layer_costs,
            'inference_ms': seg.inference_ms,
        }
        cost.flags.writeable = False  # this frame's own, never reused: shared as it is
        if self.active:  # as a lifecycle publisher
            mark('full_intra_process', frame.header.stamp.sec)
            self._intra_full.publish(CostMap(header, geometry, cost, 'full'))
        # Serialized on the publisher threads; the arrays are this frame's own, never reused.
        self._link_pacer.offer((
            lambda: self._send(
                'compact',
                self._compact_pub,
                compact_risk_costmap_cdr(
                    header,
                    geometry,
                    compression=p['compact_compression'],
                    class_probabilities=compact_probabilities,
                    **about,
                ),
            ),
            lambda: self._send(
                'grid',
                self._grid_pub,
                occupancy_grid_cdr(
                    header, geometry, cost_to_occupancy(cost, p['occupancy_max_cost'])
                ),
            ),
        ))  # fmt: skip
        self._release_link_maps()
        self._subscribed.put(
            'full',
            lambda: self._send(
                'full',
                self._full_pub,
                risk_costmap_cdr(
                    header,
                    geometry,
                    class_cost=seg.class_cost,
                    cost=cost,
                    class_probabilities=full_probabilities,
                    **about,
                ),
            ),
        )
        debug = (header, frame.image, seg.labels, seg.uncertainty, seg.confidence)
        self._map_threads['debug'].put(lambda: publish_debug(self._debug, *debug))
        mark('maps_queued', frame.header.stamp.sec)
        self.counts.add('processed')
        self._last_inference_ms = seg.inference_ms

    def _release_link_maps(self) -> None:
        """Hand the held compact map and grid to their threads once the last ones were acked."""
        if not self._link_pacer.holding or not self.context.ok():  # not ok: shutting down
            return
        acknowledged = not self._link_pacing or all(
            publisher.wait_for_all_acked(Duration())  # 0: no wait
            for publisher in (self._compact_pub, self._grid_pub)
        )
        jobs = self._link_pacer.release(acknowledged, time.monotonic())
        if jobs is not None:
            for name, job in zip(('compact', 'grid'), jobs, strict=True):
                self._subscribed.put(name, job)

    def _send(self, name: str, publisher: Publisher, data: bytes) -> None:
        mark_message(f'{name}_serialized', data)
        publisher.publish(data)
        mark_message(f'{name}_published', data)
        self._map_bytes[name] = len(data)

    def _publish_failed(self, topic: str, _job: Callable[[], None], exc: BaseException) -> None:
        self._bad_input(f'publish_{topic}', exc, f'could not publish the {topic} map: {exc}')

    def _resolution(self, p: dict[str, Any], image_width: int, map_width: int) -> float:
        """Metres per map cell: from altitude / fx when both are known, else the parameter."""
        scale = image_width / map_width
        if p['altitude'] > 0 and self._focal_px is not None:
            fx, info_width = self._focal_px
            return float(p['altitude'] / (fx * image_width / info_width) * scale)
        return float(p['resolution'] * scale)

    def _publish_diagnostics(self) -> None:
        """Publish the counts, the level and the watchdog.

        The counts are cumulative; the level is WARN after a problem in the last
        ``diagnostics_window`` seconds, ERROR while an inference runs too long.
        """
        status = DiagnosticStatus(name=f'riskaware_nav: {self.get_name()}', hardware_id='camera')
        counts = {
            **self.counts.snapshot(),
            'dropped': self._inference.superseded,
            'unhandled': self._inference.dropped,  # put after the inference thread ended
        }
        window = self.counts.recent.window = float(self._value('diagnostics_window'))
        recent = self.counts.recent.count()
        status.level = DiagnosticStatus.WARN if recent else DiagnosticStatus.OK
        status.message = f'{counts["processed"]} frames, {counts["dropped"]} dropped'
        if recent:
            status.message += f'; {recent} problems in the last {window:g} s'
        if self.counts.last_problem:
            status.message += f'; last problem: {self.counts.last_problem}'
        bound = float(self._value('max_inference_time'))
        busy_since = self._inference.busy_since
        running = 0.0 if busy_since is None else time.monotonic() - busy_since
        if running > bound:
            status.level = DiagnosticStatus.ERROR
            status.message = (
                f'inference has been running for {running:.1f} s, more than '
                f'max_inference_time = {bound:g} s (lower num_samples, num_bootstraps or '
                f'map_size)'
            )
        elif self._last_inference_ms / 1000 > bound:
            status.level = DiagnosticStatus.WARN
            status.message = (
                f'the last inference took {self._last_inference_ms / 1000:.1f} s, more than '
                f'max_inference_time = {bound:g} s; ' + status.message
            )
        status.values = [KeyValue(key=k, value=str(v)) for k, v in counts.items()]
        status.values.append(KeyValue(key='recent_problems', value=str(recent)))
        for name, thread in self._map_threads.items():
            status.values.append(KeyValue(key=f'superseded_{name}', value=str(thread.superseded)))
            if name in self._map_bytes:
                status.values.append(
                    KeyValue(key=f'bytes_{name}', value=str(self._map_bytes[name]))
                )
        status.values.append(KeyValue(key='paced', value=str(self._link_pacer.dropped)))
        status.values.append(KeyValue(key='inference_ms', value=f'{self._last_inference_ms:.1f}'))
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)

    def release(self) -> None:
        """Stop the inference thread (after its frame, 5 s at most) and the publisher threads.

        A frame or map still waiting is dropped; that, and a thread that did not stop, is logged.
        The models are let go.
        """
        log = self.get_logger()
        for slot, timeout in self._threads:
            if not slot.stop(timeout):
                log.error(f'the {slot.name} thread did not stop within {timeout:g} s')
            if slot.dropped:
                log.warning(f'the {slot.name} thread dropped {slot.dropped} item(s) unhandled')
        self._threads = []
        self._segmenter = None

    def destroy_node(self) -> None:
        """Also unregister the in-process full map."""
        self._intra_full.destroy()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run the segmentation node."""
    return run_node(SegmentationNode, args)
