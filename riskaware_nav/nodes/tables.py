"""Parameter tables of segmentation_node, planner_node and evaluator_node, and their limits.

Each parameter is a :class:`~riskaware_nav.nodes.parameter_spec.Spec`: type, default, allowed
range, read-only, checked by :func:`~riskaware_nav.nodes.parameter_spec.check`.
config/riskaware_nav.yaml documents each one; mapping_node's table is in :mod:`.mapping_table`.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

from riskaware_nav.evaluation import CI_UNITS, CONTROLS, SURPRISE_DEFINITIONS
from riskaware_nav.evaluation import METHODS as EVALUATED_METHODS
from riskaware_nav.io.bags import IMAGE_TOPIC, LABEL_TOPIC
from riskaware_nav.io.images import MAX_IMAGE_PIXELS
from riskaware_nav.maps.compact import COMPRESSIONS
from riskaware_nav.nodes.parameter_spec import Spec, cost_or_negative, not_empty
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, DEFAULT_CLASS_COSTS
from riskaware_nav.semantics.names import MEASURES, METHODS, PRECISION_NAMES

if TYPE_CHECKING:
    from riskaware_nav.nodes.parameter_spec import Value

__all__ = [
    'AUTOSTART',
    'DIAGNOSTICS_PERIOD',
    'DIAGNOSTICS_WINDOW',
    'EVALUATOR_PARAMETERS',
    'MAX_COST',
    'MAX_MAP_SIDE',
    'MAX_NUM_BOOTSTRAPS',
    'MAX_NUM_SAMPLES',
    'MAX_PAIRS',
    'MIN_COST',
    'PLANNER_PARAMETERS',
    'SEGMENTATION_PARAMETERS',
]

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


DIAGNOSTICS_WINDOW = Spec(
    'diagnostics_window',
    'float',
    10.0,
    'a problem keeps /diagnostics at WARN this long',
    's',
    low=2.0,  # two 1 s diagnostics periods: every problem shows in a status
    high=86400.0,
)
"""The recent window of a node's /diagnostics level (the counts stay cumulative)."""
DIAGNOSTICS_PERIOD = Spec(
    'diagnostics_period',
    'float',
    1.0,
    "the time between two /diagnostics (diagnostic_updater's diagnostic_updater.period)",
    's',
    low=0.05,
    high=1.0,  # at least two statuses in the shortest diagnostics_window
    read_only=True,
)
"""How often the managed nodes publish /diagnostics."""
AUTOSTART = Spec(
    'autostart',
    'bool',
    True,
    'configure and activate at start-up; false: wait for a lifecycle manager',
    read_only=True,
)
"""The managed nodes' (segmentation, planner, mapping) start: by themselves or by a manager."""


def _map_size_rule(value: Value) -> str | None:
    positive = [float(side) > 0 for side in value] if isinstance(value, list) else []
    return None if len(set(positive)) <= 1 else 'both sides 0 (the image size) or > 0'


def _device_rule(value: Value) -> str | None:
    name = str(value)
    index = name.removeprefix('cuda:')
    if name in ('auto', 'cpu', 'cuda') or (index != name and index.isdigit()):
        return None
    return 'must be auto, cpu, cuda or cuda:N'


_NODE_NAME = re.compile(r'/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*')


def _node_name_rule(value: Value) -> str | None:
    if isinstance(value, str) and _NODE_NAME.fullmatch(value):
        return None
    return 'must be a ROS node name (tokens of letters, digits and _, not starting with a digit)'


def _connectivity_rule(value: Value) -> str | None:
    return None if value in (4, 8) else 'must be 4 or 8'


SEGMENTATION_PARAMETERS: tuple[Spec, ...] = (
    Spec('method', 'str', 'dropout', 'how confidence is estimated', choices=METHODS),
    Spec('num_samples', 'int', 5, 'T, MC-dropout passes', low=1, high=MAX_NUM_SAMPLES),
    Spec('num_bootstraps', 'int', 5, 'K, bootstrap members used', low=1, high=MAX_NUM_BOOTSTRAPS),
    Spec('risk_weight', 'float', 8.0, 'lambda of C = L + lambda V', low=0.0, high=MAX_COST),
    Spec('uncertainty_measure', 'str', 'cost_std', 'the uncertainty V', choices=MEASURES),
    Spec('cvar_alpha', 'float', 0.1, 'alpha of the cvar measure', low=0.001, high=1.0),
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
    Spec('frame_id', 'str', 'map', 'frame of the published maps', rule=not_empty),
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
        'class_probabilities',
        'bool',
        False,
        "send the mean softmax in /risk_costmap/full (mapping_node's log_probability fusion "
        'reads it; 2.2 to 4.3 MB a map at 360 × 480)',
    ),
    Spec(
        'compact_class_probabilities',
        'bool',
        False,
        "send 4-bit class probabilities in /risk_costmap/compact (mapping_node's "
        'log_probability fusion over a link; 18 to 45 KB a map at 120 × 160)',
    ),
    Spec(
        'link_pacing',
        'bool',
        False,
        'hold the grid and compact map until the last ones are acknowledged',
        read_only=True,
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
    DIAGNOSTICS_WINDOW,
    DIAGNOSTICS_PERIOD,
    AUTOSTART,
)
"""segmentation_node's parameters (config/riskaware_nav.yaml documents each one)."""

PLANNER_PARAMETERS: tuple[Spec, ...] = (
    Spec(
        'map_source',
        'str',
        'compact',
        'which map topics to subscribe to and plan on',
        choices=('auto', 'full', 'compact', 'grid'),
        read_only=True,
    ),
    Spec(
        'use_intra_process_comms',
        'bool',
        True,
        'take risk_costmap/full from a segmentation_node in this process (riskaware-nav graph) '
        'without DDS',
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
    AUTOSTART,
    Spec(
        'start_source',
        'str',
        'initialpose',
        'where the start comes from besides /initialpose: PoseStamped on ugv/pose or '
        'Odometry on ugv/odom (best effort or reliable)',
        choices=('initialpose', 'pose', 'odometry'),
        read_only=True,
    ),
    Spec(
        'max_planning_time',
        'float',
        5.0,
        'time limit of one plan; a longer search is stopped (TIMEOUT)',
        's',
        low=1e-3,
        high=3600.0,
    ),
    DIAGNOSTICS_WINDOW,
    DIAGNOSTICS_PERIOD,
)
"""planner_node's parameters (config/riskaware_nav.yaml documents each one)."""

_SEGMENTATION = {spec.name: spec for spec in SEGMENTATION_PARAMETERS}

EVALUATOR_PARAMETERS: tuple[Spec, ...] = tuple(
    spec._replace(read_only=True)  # the evaluator reads them once, at start-up
    for spec in (
        Spec('bag', 'str', '', 'rosbag2 bag to replay (required)'),
        Spec('image_topic', 'str', IMAGE_TOPIC, "the bag's image topic", rule=not_empty),
        Spec('label_topic', 'str', LABEL_TOPIC, "the bag's label topic", rule=not_empty),
        Spec('output_dir', 'str', 'evaluation', 'folder of the report', rule=not_empty),
        Spec(
            'methods',
            'str_array',
            ['ground_truth', 'deterministic', 'dropout', 'bootstrap'],
            'the compared methods',
            choices=EVALUATED_METHODS,
            rule=not_empty,
        ),
        Spec('controls', 'str_array', [], 'controls of each risk-aware setting', choices=CONTROLS),
        Spec(
            'risk_weights',
            'float_array',
            [8.0],
            'lambda values swept',
            low=0.0,
            high=MAX_COST,
            rule=not_empty,
        ),
        Spec(
            'samples',
            'int_array',
            [5],
            'T values swept',
            low=1,
            high=MAX_NUM_SAMPLES,
            rule=not_empty,
        ),
        Spec(
            'bootstraps',
            'int_array',
            [5],
            'K values swept',
            low=1,
            high=MAX_NUM_BOOTSTRAPS,
            rule=not_empty,
        ),
        _SEGMENTATION['uncertainty_measure']._replace(name='measure'),
        _SEGMENTATION['cvar_alpha'],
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
            rule=cost_or_negative('the cost of Background', MIN_COST),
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
        Spec('frame_id', 'str', 'map', 'frame of the ground-truth maps', rule=not_empty),
        Spec('shutdown_when_done', 'bool', True, 'exit after writing the report'),
    )
)
"""evaluator_node's parameters, all start-up only (config/riskaware_nav.yaml documents each)."""
