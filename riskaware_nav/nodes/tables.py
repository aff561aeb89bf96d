"""Node parameters as one table each: type, default, allowed range, read-only, and their check.

A node declares every parameter of its table (the ROS side turns a :class:`Spec` into a
``ParameterDescriptor``) and validates start-up values and ``ros2 param set`` requests with the
same :func:`check`, so both get the same one-line refusal, in the parameter's units.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Callable, Sequence
from typing import Literal, NamedTuple, TypeAlias

from riskaware_nav.evaluation.loop import CI_UNITS, CONTROLS
from riskaware_nav.evaluation.loop import METHODS as EVALUATED_METHODS
from riskaware_nav.evaluation.metrics import SURPRISE_DEFINITIONS
from riskaware_nav.io.bags import IMAGE_TOPIC, LABEL_TOPIC
from riskaware_nav.io.images import MAX_IMAGE_PIXELS
from riskaware_nav.maps.compact import COMPRESSIONS
from riskaware_nav.maps.fusion import FUSION_RULES, bytes_per_cell
from riskaware_nav.maps.projection import PoseError, rotation_of
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, DEFAULT_CLASS_COSTS
from riskaware_nav.semantics.names import MEASURES, METHODS, PRECISION_NAMES

__all__ = [
    'EVALUATOR_PARAMETERS',
    'MAPPING_PARAMETERS',
    'MAX_COST',
    'MAX_FUSED_CELLS',
    'MAX_MAP_SIDE',
    'MAX_NUM_BOOTSTRAPS',
    'MAX_NUM_SAMPLES',
    'MAX_PAIRS',
    'MIN_COST',
    'PLANNER_PARAMETERS',
    'SEGMENTATION_PARAMETERS',
    'Kind',
    'ParameterError',
    'Spec',
    'Value',
    'area_problem',
    'check',
    'constraint',
]

Kind = Literal['bool', 'int', 'float', 'str', 'int_array', 'float_array', 'str_array']
"""A parameter's ROS type (``bool``, ``integer``, ``double``, ``string`` and their arrays)."""

Value: TypeAlias = (
    bool | int | float | str | list[bool] | list[int] | list[float] | list[str] | None
)
"""A parameter value; None for an unset one (no default)."""


class ParameterError(ValueError):
    """A parameter value outside its table's allowed values."""


class Spec(NamedTuple):
    """One parameter: its ROS type, default, what it means and which values it accepts."""

    name: str
    kind: Kind
    default: Value
    description: str
    unit: str = ''
    low: float | None = None
    """Smallest allowed value (of the parameter, or of each element of an array)."""
    high: float | None = None
    """Largest allowed value (of the parameter, or of each element of an array)."""
    choices: tuple[str, ...] = ()
    length: int | None = None
    """Required number of elements of an array."""
    max_length: int | None = None
    read_only: bool = False
    """Read at start-up only: ``ros2 param set`` is refused."""
    rule: Callable[[Value], str | None] | None = None
    """A further check: why the (type- and range-checked) value is refused, or None."""
    rule_text: str = ''


def _number(bound: float) -> str:
    """A bound as written in a message: an integer exactly, a float short."""
    return str(bound) if isinstance(bound, int) else f'{bound:g}'


def constraint(spec: Spec) -> str:
    """The allowed values of a parameter in words, with its unit (for messages and docs)."""
    unit = f' {spec.unit}' if spec.unit else ''
    array = spec.kind.endswith('_array')
    parts = []
    if spec.length is not None:
        parts.append(f'{spec.length} values')
    elif array:
        parts.append('a list' + (f' of at most {spec.max_length}' if spec.max_length else ''))
    if spec.choices:
        parts.append(
            ('each ' if array else '') + 'one of ' + ', '.join(c or "''" for c in spec.choices)
        )
    elif spec.kind in ('int', 'float', 'int_array', 'float_array'):
        kind = 'an integer' if spec.kind.startswith('int') else 'a finite number'
        if spec.low is not None and spec.high is not None:
            bounds = f' in [{_number(spec.low)}, {_number(spec.high)}]{unit}'
        elif spec.low is not None:
            bounds = f' >= {_number(spec.low)}{unit}'
        else:
            bounds = f', in {spec.unit}' if spec.unit else ''
        parts.append(('each ' if array else '') + kind + bounds)
    if spec.rule_text:
        parts.append(spec.rule_text)
    return ', '.join(parts) or f'a {spec.kind}'


def _type_ok(kind: Kind, value: object) -> bool:
    """Whether a value has the parameter's type (an integer is a valid double)."""
    if kind.endswith('_array'):
        return isinstance(value, (list, tuple)) and all(
            _type_ok(kind[: -len('_array')], v)  # type: ignore[arg-type]
            for v in value
        )
    if kind == 'bool':
        return isinstance(value, bool)
    if kind == 'int':
        return isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if kind == 'float':
        return isinstance(value, numbers.Real) and not isinstance(value, bool)
    return isinstance(value, str)


def check(spec: Spec, value: Value) -> str | None:
    """Why ``value`` is refused for ``spec`` (one line naming the parameter and range), or None.

    None (unset) is accepted for a parameter without a default.
    """
    if value is None and spec.default is None:
        return None
    if not _type_ok(spec.kind, value):
        return f'{spec.name} must be {constraint(spec)}, got {value!r}'
    elements: Sequence[object] = value if isinstance(value, (list, tuple)) else [value]
    bad = spec.length is not None and len(elements) != spec.length
    bad |= spec.max_length is not None and len(elements) > spec.max_length
    for v in elements:
        if isinstance(v, str):
            bad |= bool(spec.choices) and v not in spec.choices
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            bad |= not math.isfinite(v)
            bad |= spec.low is not None and not v >= spec.low
            bad |= spec.high is not None and not v <= spec.high
    if bad:
        return f'{spec.name} must be {constraint(spec)}, got {value!r}'
    if spec.rule is not None and (reason := spec.rule(value)) is not None:
        return f'{spec.name}: {reason}, got {value!r}'
    return None


MAX_NUM_SAMPLES = 100
"""Largest T: 100 passes keep a frame's inference near a second at the shipped size on a CPU."""
MAX_NUM_BOOTSTRAPS = 50
"""Largest K (and number of bootstrap checkpoints); both fit RiskCostMap's uint16 fields."""
MAX_MAP_SIDE = 4096
"""Largest ``map_size`` height or width, in cells."""
MAX_COST = 1e6
"""Largest class cost, risk weight and unknown-cell cost."""
MIN_COST = 1e-3
"""Smallest class cost and unknown-cell cost: A* needs positive costs."""
MAX_PAIRS = 1000
"""Largest number of start/goal pairs per frame of an evaluation (each is one A* per setting)."""


def _map_size_rule(value: Value) -> str | None:
    positive = [float(side) > 0 for side in value] if isinstance(value, list) else []
    return None if len(set(positive)) <= 1 else 'both sides 0 (the image size) or > 0'


def _device_rule(value: Value) -> str | None:
    name = str(value)
    index = name.removeprefix('cuda:')
    if name in ('auto', 'cpu', 'cuda') or (index != name and index.isdigit()):
        return None
    return 'must be auto, cpu, cuda or cuda:N'


def _not_empty_rule(value: Value) -> str | None:
    return None if value else 'must not be empty'


_NODE_NAME = re.compile(r'/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*')


def _node_name_rule(value: Value) -> str | None:
    if isinstance(value, str) and _NODE_NAME.fullmatch(value):
        return None
    return 'must be a ROS node name (tokens of letters, digits and _, not starting with a digit)'


def _cost_or_negative(meaning: str) -> Callable[[Value], str | None]:
    """The rule of a cost where < 0 means ``meaning``: between 0 and MIN_COST is refused."""

    def rule(value: Value) -> str | None:
        if isinstance(value, (int, float)) and 0 <= value < MIN_COST:
            return f'must be < 0 ({meaning}) or >= {MIN_COST:g}'
        return None

    return rule


def _connectivity_rule(value: Value) -> str | None:
    return None if value in (4, 8) else 'must be 4 or 8'


SEGMENTATION_PARAMETERS: tuple[Spec, ...] = (
    Spec('method', 'str', 'dropout', 'how confidence is estimated', choices=METHODS),
    Spec('num_samples', 'int', 5, 'T, MC-dropout passes', low=1, high=MAX_NUM_SAMPLES),
    Spec('num_bootstraps', 'int', 5, 'K, bootstrap members used', low=1, high=MAX_NUM_BOOTSTRAPS),
    Spec('risk_weight', 'float', 8.0, 'lambda of C = L + lambda V', low=0.0, high=MAX_COST),
    Spec('uncertainty_measure', 'str', 'cost_std', 'the uncertainty V', choices=MEASURES),
    Spec(
        'class_costs',
        'float_array',
        [float(c) for c in DEFAULT_CLASS_COSTS],
        'traversal cost L per Aeroscapes class',
        low=MIN_COST,
        high=MAX_COST,
        length=len(AEROSCAPES_CLASSES),
    ),
    Spec(
        'non_traversable',
        'str_array',
        [],
        'classes never to drive through',
        choices=('', *AEROSCAPES_CLASSES),
    ),
    Spec('dropout_checkpoint', 'str', '', "Bayesian SegNet; '' = shipped", read_only=True),
    Spec(
        'bootstrap_checkpoints',
        'str_array',
        [],
        'bootstrap SegNets; empty = the 10 shipped',
        max_length=MAX_NUM_BOOTSTRAPS,
        read_only=True,
    ),
    Spec(
        'device',
        'str',
        'auto',
        'torch device',
        rule=_device_rule,
        rule_text='auto, cpu, cuda or cuda:N',
        read_only=True,
    ),
    Spec(
        'precision',
        'str',
        'float32',
        'autocast precision',
        choices=PRECISION_NAMES,
        read_only=True,
    ),
    Spec('max_batch', 'int', 0, 'passes per batch; 0 = per device', low=0, high=1024),
    Spec('seed', 'int', 0, 'seed of the dropout masks', low=0, high=2**31 - 1, read_only=True),
    Spec('frame_id', 'str', 'map', 'frame of the published maps', rule=_not_empty_rule),
    Spec('resolution', 'float', 0.1, 'ground sample distance', 'm/pixel', low=1e-6, high=1e6),
    Spec(
        'origin', 'float_array', [0.0, 0.0], "map (x, y) of the image's bottom-left", 'm', length=2
    ),
    Spec(
        'map_size',
        'int_array',
        [0, 0],
        '[height, width] of the map; [0, 0] = the image size',
        'cells',
        low=0,
        high=MAX_MAP_SIDE,
        length=2,
        rule=_map_size_rule,
        rule_text='both 0 or both > 0',
    ),
    Spec(
        'altitude',
        'float',
        0.0,
        '> 0 with CameraInfo: resolution = altitude / fx',
        'm',
        low=0.0,
        high=1e5,
    ),
    Spec('occupancy_max_cost', 'float', 250.0, 'cost C published as 99', low=1e-6, high=MAX_COST),
    Spec(
        'image_reliability',
        'str',
        'best_effort',
        'camera QoS',
        choices=('best_effort', 'reliable'),
        read_only=True,
    ),
    Spec(
        'compact_compression',
        'str',
        'zlib',
        'compression of /risk_costmap/compact',
        choices=COMPRESSIONS,
    ),
    Spec(
        'max_image_pixels',
        'int',
        MAX_IMAGE_PIXELS,
        'larger frames are skipped before decoding',
        'pixels',
        low=1,
        high=8192 * 8192,
    ),
    Spec(
        'max_inference_time',
        'float',
        5.0,
        'a longer inference turns /diagnostics to ERROR',
        's',
        low=0.001,
        high=3600.0,
    ),
)
"""segmentation_node's parameters (config/riskaware_nav.yaml documents each one)."""

PLANNER_PARAMETERS: tuple[Spec, ...] = (
    Spec(
        'map_source',
        'str',
        'auto',
        'which map topics to subscribe to and plan on',
        choices=('auto', 'full', 'compact', 'grid'),
        read_only=True,
    ),
    Spec(
        'connectivity',
        'int',
        8,
        'neighbours of a cell',
        rule=_connectivity_rule,
        rule_text='4 or 8',
    ),
    Spec('diagonal', 'str', 'uniform', 'cost of a diagonal step', choices=('uniform', 'sqrt2')),
    Spec('allow_unknown', 'bool', False, 'plan through unknown OccupancyGrid cells'),
    Spec('unknown_cost', 'float', 50.0, 'cost of an unknown cell', low=MIN_COST, high=MAX_COST),
    Spec('start', 'float_array', None, 'start (x, y) until /initialpose', 'm', length=2),
)
"""planner_node's parameters (config/riskaware_nav.yaml documents each one)."""

_SEGMENTATION = {spec.name: spec for spec in SEGMENTATION_PARAMETERS}

EVALUATOR_PARAMETERS: tuple[Spec, ...] = tuple(
    spec._replace(read_only=True)  # the evaluator reads them once, at start-up
    for spec in (
        Spec('bag', 'str', '', 'rosbag2 bag to replay (required)'),
        Spec('image_topic', 'str', IMAGE_TOPIC, "the bag's image topic", rule=_not_empty_rule),
        Spec('label_topic', 'str', LABEL_TOPIC, "the bag's label topic", rule=_not_empty_rule),
        Spec('output_dir', 'str', 'evaluation', 'folder of the report', rule=_not_empty_rule),
        Spec(
            'methods',
            'str_array',
            ['ground_truth', 'deterministic', 'dropout', 'bootstrap'],
            'the compared methods',
            choices=EVALUATED_METHODS,
            rule=_not_empty_rule,
        ),
        Spec('controls', 'str_array', [], 'controls of each risk-aware setting', choices=CONTROLS),
        Spec(
            'risk_weights',
            'float_array',
            [8.0],
            'lambda values swept',
            low=0.0,
            high=MAX_COST,
            rule=_not_empty_rule,
        ),
        Spec(
            'samples',
            'int_array',
            [5],
            'T values swept',
            low=1,
            high=MAX_NUM_SAMPLES,
            rule=_not_empty_rule,
        ),
        Spec(
            'bootstraps',
            'int_array',
            [5],
            'K values swept',
            low=1,
            high=MAX_NUM_BOOTSTRAPS,
            rule=_not_empty_rule,
        ),
        _SEGMENTATION['uncertainty_measure']._replace(name='measure'),
        _SEGMENTATION['class_costs'],
        _SEGMENTATION['non_traversable'],
        Spec('surprise', 'str', 'actual', 'surprise definition', choices=SURPRISE_DEFINITIONS),
        Spec('ci_unit', 'str', 'frame', 'bootstrap resampling unit', choices=CI_UNITS),
        Spec('pairs', 'int', 10, 'start/goal pairs per frame', low=1, high=MAX_PAIRS),
        Spec('seed', 'int', 0, 'seed of the pairs', low=0, high=2**31 - 1),
        Spec(
            'unlabelled_cost',
            'float',
            -1.0,
            "cost of unlabelled ground truth; < 0 = Background's",
            high=MAX_COST,
            rule=_cost_or_negative('the cost of Background'),
            rule_text=f"< 0 (Background's) or in [{MIN_COST:g}, {MAX_COST:g}]",
        ),
        Spec(
            'result_timeout',
            'float',
            30.0,
            "wait for a frame's cost map (then it is resent) or a plan",
            's',
            low=0.1,
            high=3600.0,
        ),
        Spec('max_resends', 'int', 2, 'resends before a frame is skipped', low=0, high=100),
        Spec(
            'segmentation_node',
            'str',
            'segmentation_node',
            'whose parameters the sweep sets (relative name)',
            rule=_node_name_rule,
            rule_text='a ROS node name',
        ),
        Spec('frame_id', 'str', 'map', 'frame of the ground-truth maps', rule=_not_empty_rule),
        Spec('shutdown_when_done', 'bool', True, 'exit after writing the report'),
    )
)
"""evaluator_node's parameters, all start-up only (config/riskaware_nav.yaml documents each)."""

MAX_FUSED_CELLS = 50_000_000
"""Most cells of mapping_node's fused map: 450 MB at 9 bytes a cell (``latest``,
``min_uncertainty``), 3.65 GB at 73 (``bayesian``, 12 classes; :func:`fusion.bytes_per_cell`)."""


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


def _unit_quaternion_rule(value: Value) -> str | None:
    try:
        rotation_of(value)  # type: ignore[arg-type]
    except PoseError as exc:
        return str(exc)
    return None


MAPPING_PARAMETERS: tuple[Spec, ...] = (
    Spec('fusion', 'str', 'bayesian', 'fusion rule', choices=FUSION_RULES, read_only=True),
    Spec(
        'area_origin',
        'float_array',
        [0.0, 0.0],
        "map (x, y) of the area's lower-left corner",
        'm',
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
    Spec('frame_id', 'str', 'map', 'frame of the poses and the fused maps', rule=_not_empty_rule),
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
        rule=_cost_or_negative('+inf'),
        rule_text='< 0 or >= 0.001',
    ),
    Spec('occupancy_max_cost', 'float', 250.0, 'cost C published as 99', low=1e-6, high=MAX_COST),
)
"""mapping_node's parameters (config/riskaware_nav.yaml documents each one)."""
