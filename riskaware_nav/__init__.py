"""Risk-aware planning from deep-learning perception (UAV scout, UGV planner).

The package has two layers: the core modules here never import rclpy; the ROS 2 nodes in
``riskaware_nav.nodes`` convert messages and parameters and call the core.
"""

from __future__ import annotations

import pkgutil

# Merge this source folder with the installed one that holds the generated ``msg`` package,
# so ``from riskaware_nav.msg import RiskCostMap`` works from the source tree too.
__path__ = pkgutil.extend_path(__path__, __name__)

__version__ = '0.1.0'
