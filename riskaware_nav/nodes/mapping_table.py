"""mapping_node's parameter table and its limits (:mod:`.tables` has the other nodes')."""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

from riskaware_nav.maps.fusion import FUSION_RULES, bytes_per_cell
from riskaware_nav.maps.projection import PoseError, rotation_of
from riskaware_nav.nodes.parameter_spec import Spec, cost_or_negative, not_empty
from riskaware_nav.nodes.tables import (
    AUTOSTART,
    DIAGNOSTICS_PERIOD,
    DIAGNOSTICS_WINDOW,
    MAX_COST,
    MIN_COST,
)
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES

if TYPE_CHECKING:
    from collections.abc import Sequence

    from riskaware_nav.nodes.parameter_spec import Value

__all__ = ['MAPPING_PARAMETERS', 'MAX_AREA_ORIGIN', 'MAX_FUSED_CELLS', 'area_problem']

MAX_AREA_ORIGIN = 1e7
"""Largest |x| and |y| of mapping_node's ``area_origin``, m (UTM coordinates stay below it)."""
MAX_FUSED_CELLS = 50_000_000
"""Most cells of mapping_node's fused map: 450 MB at 9 bytes a cell (``latest``,
``min_uncertainty``), 3.65 GB at 73 (``bayesian``, 12 classes), 2.85 GB at 57
(``log_probability``, 12 classes; :func:`fusion.bytes_per_cell`)."""


def area_problem(area_size: Sequence[float], resolution: float, fusion: str) -> str | None:
    """Why an area of ``area_size`` [width, height] m at ``resolution`` m is refused, or None."""
    width, height = (round(side / resolution) for side in area_size)
    if 1 <= width * height <= MAX_FUSED_CELLS and min(width, height) >= 1:
        return None
    per_cell = bytes_per_cell(fusion, len(AEROSCAPES_CLASSES))
    return (
        f'area_size {area_size[0]:g} × {area_size[1]:g} m at resolution {resolution:g} m is '
        f'{width} × {height} cells, must be 1..{MAX_FUSED_CELLS} cells ({per_cell} bytes a '
        f'cell with {fusion} fusion: at most {MAX_FUSED_CELLS * per_cell / 1e6:.0f} MB)'
    )


def _sources_rule(value: Value) -> str | None:
    names = [str(name) for name in value]  # type: ignore[union-attr]  # a str_array
    if not names:
        return "name at least one source ('' = the node's own topics)"
    for name in names:
        if name and not re.fullmatch(r'[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*', name):
            return f'{name!r} is not a namespace (letters, digits, _ and /, a letter first)'
    twice = [name for name in names if names.count(name) > 1]
    if twice:
        return f'{twice[0]!r} is named twice'
    return None


def _unit_quaternion_rule(value: Value) -> str | None:
    try:
        rotation_of(value)  # type: ignore[arg-type]
    except PoseError as exc:
        return str(exc)
    return None


MAPPING_PARAMETERS: tuple[Spec, ...] = (
    Spec('fusion', 'str', 'bayesian', 'fusion rule', choices=FUSION_RULES, read_only=True),
    Spec(
        'view_weight',
        'float',
        1.0,
        "log_probability's tempering τ of each view's class log-probabilities",
        low=1e-3,
        high=1.0,
        read_only=True,
    ),
    Spec(
        'view_geometry',
        'bool',
        False,
        "log_probability: weight each view by its pixels' ground sampling distance, "
        'obliqueness and distance from the image centre',
        read_only=True,
    ),
    Spec(
        'rolling_window',
        'bool',
        False,
        'the area_size window follows the UAV (centred on it; area_origin unused)',
        read_only=True,
    ),
    Spec(
        'area_origin',
        'float_array',
        [0.0, 0.0],
        "map (x, y) of the area's lower-left corner",
        'm',
        low=-MAX_AREA_ORIGIN,
        high=MAX_AREA_ORIGIN,
        length=2,
        read_only=True,
    ),
    Spec(
        'area_size',
        'float_array',
        [100.0, 100.0],
        '[width, height] of the fused area',
        'm',
        low=1e-3,
        high=1e5,
        length=2,
        read_only=True,
    ),
    Spec(
        'resolution',
        'float',
        0.2,
        'fused cell size',
        'm',
        low=1e-3,
        high=1e3,
        read_only=True,
        rule_text=f'at most {MAX_FUSED_CELLS} cells over area_size',
    ),
    Spec(
        'map_source',
        'str',
        'full',
        'per-frame maps read: risk_costmap/full or /compact (the link-sized one)',
        choices=('full', 'compact'),
        read_only=True,
    ),
    Spec(
        'sources',
        'str_array',
        [''],
        "namespaces of the UAVs fused into one map; '' = the node's own topics",
        max_length=16,
        read_only=True,
        rule=_sources_rule,
        rule_text="distinct namespaces ('' = the node's own)",
    ),
    Spec('frame_id', 'str', 'map', 'frame of the poses and the fused maps', rule=not_empty),
    Spec(
        'pose_source',
        'str',
        'pose',
        'PoseStamped on uav/camera/pose or Odometry on uav/odom',
        choices=('pose', 'odometry'),
        read_only=True,
    ),
    Spec(
        'mount_translation',
        'float_array',
        [0.0, 0.0, 0.0],
        "optical frame's (x, y, z) in the odometry's child frame",
        'm',
        low=-1e3,
        high=1e3,
        length=3,
    ),
    Spec(
        'mount_rotation',
        'float_array',
        [0.70710678, -0.70710678, 0.0, 0.0],
        "optical frame's rotation [x, y, z, w] in the odometry's child frame",
        low=-1.0,
        high=1.0,
        length=4,
        rule=_unit_quaternion_rule,
        rule_text='a unit quaternion',
    ),
    Spec(
        'pose_tolerance', 'float', 0.05, 'most time between a frame and its pose', 's', 0.0, 60.0
    ),
    Spec('max_speed', 'float', 30.0, 'a faster pose change is a jump', 'm/s', 1e-3, 1e4),
    Spec('max_range', 'float', 150.0, 'farther ground is dropped', 'm', 1e-3, 1e5),
    Spec('publish_rate', 'float', 1.0, 'fused maps per second', 'Hz', 1e-3, 100.0),
    Spec(
        'unknown_cost',
        'float',
        -1.0,
        'cost of never-seen cells in the full map; < 0 = +inf',
        low=-MAX_COST,
        high=MAX_COST,
        rule=cost_or_negative('+inf', MIN_COST),
        rule_text='< 0 or >= 0.001',
    ),
    Spec('occupancy_max_cost', 'float', 250.0, 'cost C published as 99', low=1e-6, high=MAX_COST),
    DIAGNOSTICS_WINDOW,
    DIAGNOSTICS_PERIOD,
    AUTOSTART,
)
"""mapping_node's parameters (config/riskaware_nav.yaml documents each one)."""
