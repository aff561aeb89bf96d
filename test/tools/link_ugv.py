"""The UGV side of the two-host test: a map_server-QoS grid subscriber and the goal.

Subscribes to /risk_costmap (as a UGV's costmap would) and /plan, raw, and appends a JSON line
``{"topic": ..., "stamp": ns, "arrival": ns, "bytes": n}`` to ``--out`` for each message
(arrival on the wall clock, which the two network namespaces share). Publishes the goal
(``--goal X Y`` in the map frame) once a second until the planner has sent a plan.

Run: python test/tools/link_ugv.py --out FILE --goal X Y
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import IO, Any

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Path
from rclpy.node import Node

from riskaware_nav.nodes._main import run_node
from riskaware_nav.nodes.cdr import CdrReader
from riskaware_nav.nodes.messages import MAP_QOS


class UgvProbe(Node):
    """Logs the arrival of every grid and plan; sends the goal until a plan comes."""

    def __init__(self, out: IO[str], goal: tuple[float, float]) -> None:
        super().__init__('link_ugv')
        self._out = out
        self._planned = False
        self._goal = PoseStamped()
        self._goal.header.frame_id = 'map'
        self._goal.pose.position.x, self._goal.pose.position.y = goal
        self._goal.pose.orientation.w = 1.0
        self._goal_pub = self.create_publisher(PoseStamped, 'goal_pose', 10)
        self.create_subscription(
            OccupancyGrid, 'risk_costmap', self._record('grid'), MAP_QOS, raw=True
        )
        self.create_subscription(Path, 'plan', self._record('plan'), 10, raw=True)
        self.create_timer(1.0, self._send_goal)

    def _record(self, topic: str) -> Any:
        def record(raw: bytes) -> None:
            arrival = time.time_ns()
            stamp = CdrReader(raw).time()  # header.stamp, the first field of both
            self._planned |= topic == 'plan'
            line = {
                'topic': topic,
                'stamp': stamp.sec * 1_000_000_000 + stamp.nanosec,
                'arrival': arrival,
                'bytes': len(raw),
            }
            self._out.write(json.dumps(line) + '\n')
            self._out.flush()

        return record

    def _send_goal(self) -> None:
        if not self._planned and self._goal_pub.get_subscription_count() > 0:
            self._goal_pub.publish(self._goal)


def main() -> int:
    """Run the probe until SIGINT."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--out', required=True)
    parser.add_argument('--goal', type=float, nargs=2, required=True)
    args, ros_args = parser.parse_known_args()
    with open(args.out, 'a') as out:
        return run_node(lambda: UgvProbe(out, tuple(args.goal)), [sys.argv[0], *ros_args])


if __name__ == '__main__':
    sys.exit(main())
