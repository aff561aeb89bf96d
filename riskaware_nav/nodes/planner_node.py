"""planner_node (not implemented yet)."""

from __future__ import annotations

import sys


def main(args: list[str] | None = None) -> int:
    """Print that the node is not implemented yet."""
    del args
    print('planner_node: not implemented yet', file=sys.stderr)
    return 0
