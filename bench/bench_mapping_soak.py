"""mapping_node under a long flight: resident memory with 20 Hz posed 360×480 frames.

One mapping_node (bayesian fusion of a 200 × 200 m area at 0.5 m) gets, at ``--rate`` Hz, a
camera pose and a 360×480 per-frame map stamped with the wall clock. The UAV flies legs of
5 m/s along +x that wrap back to the start every 12 s: each wrap is a pose jump, rightly
refused, as are the poses after it until the pre-wrap pose is far enough back in time.

Prints the node's RSS (VmRSS of its process) at the start and every minute, with its
/diagnostics counts (frames fused, skipped as pose_jump, poses refused).

Run: ROS_DOMAIN_ID=51 scripts/with_env.sh python bench/bench_mapping_soak.py [--minutes 10]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from riskaware_nav.msg import RiskCostMap
from sensor_msgs.msg import CameraInfo
from std_msgs.msg import Header

from riskaware_nav.maps.grid import MapGeometry
from riskaware_nav.nodes.cdr import risk_costmap_cdr
from riskaware_nav.nodes.messages import MAP_QOS
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, DEFAULT_CLASS_COSTS

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
from ros_harness import NodeProcess, Probe, diagnostics_of, rss_mb

HEIGHT, WIDTH, FOCAL, ALTITUDE = 360, 480, 400.0, 40.0
SPEED, LEG = 5.0, 12.0  # m/s, s: a leg of 60 m, then a jump back to its start


def header(stamp_ns: int, frame_id: str = 'map') -> Header:
    h = Header(frame_id=frame_id)
    h.stamp.sec, h.stamp.nanosec = divmod(stamp_ns, 10**9)
    return h


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--minutes', type=float, default=10.0)
    parser.add_argument('--rate', type=float, default=20.0, help='frames (and poses) per second')
    parser.add_argument(
        '--namespace', default='/soak', help="the node's (and its /diagnostics'), apart from tests"
    )
    args = parser.parse_args()
    params = {
        'area_origin': [0.0, 0.0],
        'area_size': [200.0, 200.0],
        'resolution': 0.5,
        'publish_rate': 1.0,
    }
    folder = Path(tempfile.mkdtemp(prefix='bench_mapping_soak-'))
    params_file = folder / 'mapping_node.yaml'
    params_file.write_text(yaml.safe_dump({'/**': {'ros__parameters': params}}))
    rclpy.init()
    ns = args.namespace
    node = NodeProcess.ros2_run(
        'mapping_node',
        '--ros-args',
        '--params-file',
        str(params_file),
        '-r',
        f'__ns:={ns}',
        '-r',
        f'/diagnostics:={ns}/diagnostics',
    )
    probe = Probe('bench_mapping_soak')
    frames = probe.node.create_publisher(RiskCostMap, f'{ns}/risk_costmap/full', MAP_QOS)
    poses = probe.node.create_publisher(PoseStamped, f'{ns}/uav/camera/pose', 100)
    infos = probe.node.create_publisher(CameraInfo, f'{ns}/uav/camera/camera_info', 1)
    diagnostics = probe.collect(DiagnosticArray, f'{ns}/diagnostics')
    for publisher in (frames, poses, infos):
        probe.wait_for_subscriber(publisher, node)
    info = CameraInfo(header=header(1, 'camera_optical'), height=HEIGHT, width=WIDTH)
    info.k = [FOCAL, 0.0, (WIDTH - 1) / 2, 0.0, FOCAL, (HEIGHT - 1) / 2, 0.0, 0.0, 1.0]
    infos.publish(info)
    probe.spin_until(
        lambda: int(diagnostics_of(diagnostics).get('camera_infos', 0)) >= 1,
        20,
        'the CameraInfo',
        node,
    )

    rng = np.random.default_rng(0)
    labels = rng.integers(0, len(AEROSCAPES_CLASSES), (HEIGHT, WIDTH)).astype(np.uint8)
    costs = np.asarray(DEFAULT_CLASS_COSTS, np.float32)
    class_cost = costs[labels]
    uncertainty = rng.random((HEIGHT, WIDTH), dtype=np.float32)
    geometry = MapGeometry(HEIGHT, WIDTH, 0.1, 0.0, 0.0)
    period = 1.0 / args.rate
    started = time.monotonic()
    print(f'minute 0: RSS {rss_mb(node.process.pid):.1f} MB', flush=True)
    sent, minute = 0, 1

    def report(elapsed: float) -> None:
        c = diagnostics_of(diagnostics)
        print(
            f'minute {elapsed / 60:.0f}: RSS {rss_mb(node.process.pid):.1f} MB, {sent} frames '
            f'sent ({sent / elapsed:.1f} Hz), {c.get("received")} received, '
            f'{c.get("fused")} fused, {c.get("skipped_pose_jump")} skipped as pose_jump, '
            f'{c.get("refused_pose_pose_jump")} poses refused as jumps',
            flush=True,
        )

    try:
        while (elapsed := time.monotonic() - started) < 60 * args.minutes:
            stamp = time.time_ns()
            pose = PoseStamped(header=header(stamp))
            p = pose.pose.position
            p.x, p.y, p.z = 70.0 + SPEED * (elapsed % LEG), 100.0, ALTITUDE
            o = pose.pose.orientation
            o.x, o.w = 1.0, 0.0  # nadir, image top towards +y
            poses.publish(pose)
            frames.publish(
                risk_costmap_cdr(
                    header(stamp),
                    geometry,
                    method='dropout',
                    measure='cost_std',
                    num_samples=5,
                    risk_weight=8.0,
                    class_cost=class_cost,
                    uncertainty=uncertainty,
                    cost=class_cost + 8.0 * uncertainty,
                    labels=labels,
                    class_names=AEROSCAPES_CLASSES,
                    class_costs=costs,
                    inference_ms=1.0,
                )
            )
            sent += 1
            if elapsed >= 60 * minute:
                report(elapsed)
                minute += 1
            # Until the next frame's time (--rate Hz); the node is checked below.
            due = started + sent * period
            probe.spin_until(lambda d=due: time.monotonic() >= d, period + 1, 'the next frame')
            if not node.alive():
                print(f'mapping_node exited:\n{node.output}', file=sys.stderr)
                return 1
        report(time.monotonic() - started)
    finally:
        status = node.stop()
        probe.node.destroy_node()
        rclpy.try_shutdown()
    print(f'mapping_node exit status {status}')
    return 0 if status == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
