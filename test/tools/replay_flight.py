"""A UAV's flight replayed from a flight bag: camera images, the optical frame's pose, CameraInfo.

Publishes each frame of ``--bag`` once, at ``--rate`` Hz with the bag's stamps, on
uav/camera/image_raw (reliable), uav/camera/pose and uav/camera/camera_info (both reliable,
the pose before its image), starting once the segmentation node subscribes to the images.
Appends ``{"sent": stamp_ns}`` per frame to ``--out``. For the two-host test of mapping_node
(test/nodes/test_link.py): the UAV's namespace runs it beside segmentation_node.

Run: python test/tools/replay_flight.py --bag BAG --out FILE [--rate 2.0]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import IO

from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from riskaware_nav.io.bags import read_frames
from riskaware_nav.nodes._main import run_node
from riskaware_nav.nodes.messages import image_msg, image_qos
from riskaware_nav.synthesis.flight import read_flight


class FlightReplay(Node):
    """Publishes a flight bag's frames, poses and CameraInfo at ``rate`` Hz, once."""

    def __init__(self, bag: Path, out: IO[str], rate: float) -> None:
        super().__init__('replay_flight')
        self._out = out
        flight = read_flight(bag)
        self._frames = [f for f in read_frames(bag) if f.image is not None and f.stamp_ns]
        self._poses = flight.poses
        camera = flight.camera
        self._info = CameraInfo(height=camera.height, width=camera.width)
        self._info.header.frame_id = 'camera_optical'
        self._info.k = [camera.fx, 0.0, camera.cx, 0.0, camera.fy, camera.cy, 0.0, 0.0, 1.0]
        self._images = self.create_publisher(Image, 'uav/camera/image_raw', image_qos('reliable'))
        self._pose_pub = self.create_publisher(PoseStamped, 'uav/camera/pose', 100)
        self._info_pub = self.create_publisher(CameraInfo, 'uav/camera/camera_info', 10)
        self._next = 0
        self.create_timer(1.0 / rate, self._publish)

    def _publish(self) -> None:
        if self._images.get_subscription_count() == 0 or self._next >= len(self._frames):
            return  # the segmentation node is not up yet, or the flight is over
        frame = self._frames[self._next]
        self._next += 1
        assert frame.image is not None and frame.stamp_ns is not None
        header = Header(frame_id='camera_optical')
        header.stamp.sec, header.stamp.nanosec = divmod(frame.stamp_ns, 1_000_000_000)
        (x, y, z), (qx, qy, qz, qw) = self._poses[frame.stamp_ns]
        pose = PoseStamped()
        pose.header.stamp, pose.header.frame_id = header.stamp, 'map'
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = x, y, z
        o = pose.pose.orientation
        o.x, o.y, o.z, o.w = qx, qy, qz, qw
        self._info.header.stamp = header.stamp
        self._info_pub.publish(self._info)
        self._pose_pub.publish(pose)
        self._images.publish(image_msg(header, frame.image, 'rgb8'))
        self._out.write(json.dumps({'sent': frame.stamp_ns}) + '\n')
        self._out.flush()


def main() -> int:
    """Replay the flight, then idle until SIGINT."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--bag', type=Path, required=True)
    parser.add_argument('--out', required=True)
    parser.add_argument('--rate', type=float, default=2.0)
    args, ros_args = parser.parse_known_args()
    with open(args.out, 'a') as out:
        return run_node(lambda: FlightReplay(args.bag, out, args.rate), [sys.argv[0], *ros_args])


if __name__ == '__main__':
    sys.exit(main())
