"""A node (named by the first argument) that accepts any parameter and does nothing else."""

from __future__ import annotations

import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor


def main() -> None:
    """Spin the node until stopped."""
    rclpy.init()
    executor = SingleThreadedExecutor()
    node = rclpy.create_node(sys.argv[1], allow_undeclared_parameters=True)
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
