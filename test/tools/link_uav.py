"""The UAV side of the two-host test: a camera at a fixed rate, and what the UAV itself sees.

Publishes 360×480 rgb8 frames (three synthetic scenes in turn) on /uav/camera/image_raw,
stamped with the wall clock (the two network namespaces share it), and appends JSON lines to
``--out``: ``{"sent": stamp_ns}`` per frame and the segmentation node's ``/diagnostics``
values (its counts and the bytes of its last maps). It subscribes to no map: a local
subscriber would share the flow controller of config/fastdds_link.xml with the link.

Run: python test/tools/link_uav.py --out FILE [--rate 2.0]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import IO, Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from riskaware_nav.nodes._main import run_node
from riskaware_nav.nodes.messages import image_msg, image_qos
from riskaware_nav.synthesis.synth import render_scene


class UavCamera(Node):
    """Publishes frames at ``rate`` Hz and logs them and the segmentation node's diagnostics."""

    def __init__(self, out: IO[str], rate: float) -> None:
        super().__init__('link_uav')
        self._out = out
        self._scenes = [render_scene(0, k).image for k in range(3)]
        self._count = 0
        self._images = self.create_publisher(Image, 'uav/camera/image_raw', image_qos('reliable'))
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.create_timer(1.0 / rate, self._publish)

    def _log(self, record: dict[str, Any]) -> None:
        self._out.write(json.dumps(record) + '\n')
        self._out.flush()

    def _publish(self) -> None:
        if self._images.get_subscription_count() == 0:
            return  # the segmentation node is not up yet
        msg = image_msg(Header(), self._scenes[self._count % 3], 'rgb8')
        self._count += 1
        stamp = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        self._images.publish(serialize_message(msg))
        self._log({'sent': stamp})

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if 'segmentation_node' in status.name:
                self._log({'diagnostics': {v.key: v.value for v in status.values}})


def main() -> int:
    """Run the camera until SIGINT."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--out', required=True)
    parser.add_argument('--rate', type=float, default=2.0)
    args, ros_args = parser.parse_known_args()
    with open(args.out, 'a') as out:
        return run_node(lambda: UavCamera(out, args.rate), [sys.argv[0], *ros_args])


if __name__ == '__main__':
    sys.exit(main())
