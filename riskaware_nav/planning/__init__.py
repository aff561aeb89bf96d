"""A* on a cost map, with a compiled C core loaded with ctypes (no torch)."""

from __future__ import annotations

from riskaware_nav.planning.planner import (
    NoPathError,
    PlanAbortedError,
    PlanFailure,
    PlanningError,
    PlanResult,
    StopFlag,
    check_cost_map,
    plan,
)

__all__ = [
    'NoPathError',
    'PlanAbortedError',
    'PlanFailure',
    'PlanResult',
    'PlanningError',
    'StopFlag',
    'check_cost_map',
    'plan',
]
