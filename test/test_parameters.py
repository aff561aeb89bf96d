"""The parameter tables: every refusal is one line with the name, the range and the unit."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
import yaml

from riskaware_nav.evaluation import (
    CONFIG_PARAMETERS,
    CONTROLS,
    EvaluationConfig,
    Setting,
    settings,
)
from riskaware_nav.nodes.mapping_table import MAPPING_PARAMETERS, MAX_FUSED_CELLS, area_problem
from riskaware_nav.nodes.parameter_spec import Spec, check, constraint
from riskaware_nav.nodes.tables import (
    EVALUATOR_PARAMETERS,
    MAX_NUM_BOOTSTRAPS,
    MAX_NUM_SAMPLES,
    PLANNER_PARAMETERS,
    SEGMENTATION_PARAMETERS,
)

SEGMENTATION = {spec.name: spec for spec in SEGMENTATION_PARAMETERS}
PLANNER = {spec.name: spec for spec in PLANNER_PARAMETERS}
EVALUATOR = {spec.name: spec for spec in EVALUATOR_PARAMETERS}
PARAMS_FILE = Path(__file__).resolve().parents[1] / 'config' / 'riskaware_nav.yaml'


@pytest.mark.parametrize(
    'spec', SEGMENTATION_PARAMETERS + PLANNER_PARAMETERS + EVALUATOR_PARAMETERS, ids=str
)
def test_every_default_passes_its_own_check(spec: Spec) -> None:
    assert check(spec, spec.default) is None
    assert constraint(spec)


def test_t_and_k_fit_the_messages_uint16() -> None:
    assert MAX_NUM_SAMPLES < 2**16 and MAX_NUM_BOOTSTRAPS < 2**16
    assert SEGMENTATION['num_samples'].high == MAX_NUM_SAMPLES


@pytest.mark.parametrize(
    ('name', 'value', 'reason'),
    [
        ('num_samples', 1_000_000, r'num_samples must be an integer in \[1, 100\], got 1000000'),
        ('num_samples', 2.5, 'must be an integer'),
        ('risk_weight', math.inf, 'risk_weight must be a finite number in'),
        ('resolution', 0.0, r'resolution must be a finite number in \[1e-06, 1e\+06\] m/pixel'),
        ('resolution', math.nan, 'got nan'),
        ('class_costs', [1.0] * 11, 'class_costs must be 12 values'),
        ('class_costs', [0.0] * 12, r'each a finite number in \[0.001'),
        ('map_size', [20000, 20000], r'each an integer in \[0, 4096\] cells'),
        ('map_size', [0, 5], 'both sides 0'),
        ('origin', [math.nan, 0.0], 'origin must be 2 values, each a finite number, in m'),
        ('non_traversable', 5, 'non_traversable must be a list'),
        ('non_traversable', 'Person', "got 'Person'"),
        ('non_traversable', ['Persons'], 'each one of'),
        ('device', 'foo', "device: must be auto, cpu, cuda or cuda:N, got 'foo'"),
        ('method', True, 'method must be one of'),
        ('max_image_pixels', 0, 'max_image_pixels must be an integer in'),
        ('diagnostics_period', 0.01, r'diagnostics_period must .* in \[0.05, 1\] s'),
    ],
)
def test_segmentation_refusals_name_the_parameter_and_range(
    name: str, value: object, reason: str
) -> None:
    refusal = check(SEGMENTATION[name], value)  # type: ignore[arg-type]
    assert refusal is not None and '\n' not in refusal
    assert re.search(reason, refusal), refusal


@pytest.mark.parametrize(
    ('name', 'value'),
    [
        ('start', [1.0]),
        ('start', [math.inf, 0.0]),
        ('connectivity', 5),
        ('map_source', 'foo'),
        ('diagnostics_period', 2.0),
    ],
)
def test_planner_refusals(name: str, value: object) -> None:
    assert check(PLANNER[name], value) is not None  # type: ignore[arg-type]


def test_an_integer_is_a_valid_double_and_an_unset_start_is_valid() -> None:
    assert check(SEGMENTATION['resolution'], 1) is None
    assert check(PLANNER['start'], None) is None
    assert check(SEGMENTATION['device'], 'cuda:1') is None


def _shipped(node: str) -> dict[str, object]:
    """A node's parameters in the shipped params file."""
    parameters: dict[str, object] = yaml.safe_load(PARAMS_FILE.read_text())[node][
        'ros__parameters'
    ]
    return parameters


@pytest.mark.parametrize(
    ('node', 'table'),
    [
        ('segmentation_node', SEGMENTATION),
        ('planner_node', PLANNER),
        ('evaluator_node', EVALUATOR),
    ],
)
def test_the_shipped_params_file_passes_its_tables(node: str, table: dict[str, Spec]) -> None:
    shipped = _shipped(node)
    assert set(shipped) <= set(table)  # no parameter the node does not declare
    for name, value in shipped.items():
        assert check(table[name], value) is None, (name, value)  # type: ignore[arg-type]


def test_the_evaluators_values_make_an_evaluation_and_are_set_on_the_segmentation_node() -> None:
    p = {spec.name: spec.default for spec in EVALUATOR_PARAMETERS} | _shipped('evaluator_node')
    config = EvaluationConfig.from_parameters(p | {'controls': list(CONTROLS)})
    assert config.pairs == p['pairs'] and config.surprise == p['surprise']
    # every value the evaluator accepts is one its segmentation node accepts
    assert EVALUATOR['samples'].high == SEGMENTATION['num_samples'].high == MAX_NUM_SAMPLES
    assert EVALUATOR['bootstraps'].high == SEGMENTATION['num_bootstraps'].high
    assert EVALUATOR['risk_weights'].high == SEGMENTATION['risk_weight'].high
    for name in ('class_costs', 'non_traversable'):
        assert EVALUATOR[name]._replace(read_only=False) == SEGMENTATION[name]
    assert EVALUATOR['measure'].choices == SEGMENTATION['uncertainty_measure'].choices
    # it reads them once: ros2 param set is refused
    assert all(spec.read_only for spec in EVALUATOR_PARAMETERS)


def test_the_evaluators_defaults_are_the_default_evaluation_config() -> None:
    assert set(CONFIG_PARAMETERS) <= set(EVALUATOR)
    defaults = {name: EVALUATOR[name].default for name in CONFIG_PARAMETERS}
    methods = ['ground_truth', 'deterministic', 'dropout', 'bootstrap']
    sweep = tuple(settings(methods, [8.0], [5], [5]))
    assert EvaluationConfig.from_parameters(defaults) == EvaluationConfig(sweep)


def test_the_evaluators_values_convert_to_the_config() -> None:
    values = {name: EVALUATOR[name].default for name in CONFIG_PARAMETERS} | {
        'methods': ['dropout'],
        'non_traversable': ['', 'Car', 'Vegetation'],
        'unlabelled_cost': 3,
        'class_costs': [2] * 12,
    }
    config = EvaluationConfig.from_parameters(values)
    assert config.settings == (Setting('dropout', 8.0, 5, 0),)
    assert config.non_traversable == (3, 9)
    assert config.unlabelled_cost == 3.0 and config.class_costs == (2.0,) * 12
    negative = EvaluationConfig.from_parameters(values | {'unlabelled_cost': -1.0})
    assert negative.unlabelled_cost is None


MAPPING = {spec.name: spec for spec in MAPPING_PARAMETERS}


def test_mapping_table_accepts_the_shipped_params_file_and_documents_each_parameter() -> None:
    shipped = yaml.safe_load(PARAMS_FILE.read_text())['mapping_node']['ros__parameters']
    assert set(shipped) == set(MAPPING)
    for name, value in shipped.items():
        assert check(MAPPING[name], value) is None, name
        assert value == MAPPING[name].default, name  # the file shows the defaults
    assert area_problem(shipped['area_size'], shipped['resolution'], shipped['fusion']) is None


@pytest.mark.parametrize('spec', MAPPING_PARAMETERS, ids=str)
def test_every_mapping_default_passes_and_has_a_constraint(spec: Spec) -> None:
    assert check(spec, spec.default) is None
    assert constraint(spec)


@pytest.mark.parametrize(
    ('name', 'value', 'reason'),
    [
        ('pairs', 0, r'pairs must be an integer in \[1, 1000\], got 0'),
        ('pairs', 10**6, r'in \[1, 1000\]'),
        ('result_timeout', -1.0, r'result_timeout must be a finite number in \[0.1, 3600\] s'),
        ('result_timeout', math.inf, 'got inf'),
        ('max_resends', -1, r'max_resends must be an integer in \[0, 100\]'),
        ('methods', ['magic'], 'methods must be a list, each one of ground_truth, deterministic'),
        ('methods', [], 'methods: must not be empty'),
        ('controls', ['placebo', 'nocebo'], 'controls must be a list, each one of placebo'),
        ('samples', [5, 0], r'samples must be a list, each an integer in \[1, 100\]'),
        ('samples', [], 'samples: must not be empty'),
        ('bootstraps', [51], r'each an integer in \[1, 50\]'),
        ('risk_weights', [math.nan], r'risk_weights must be a list, each a finite number in'),
        ('measure', 'variance', 'measure must be one of cost_std, entropy'),
        ('surprise', 'relative', 'surprise must be one of actual, expected, log'),
        ('ci_unit', 'pixel', 'ci_unit must be one of frame, path'),
        ('class_costs', [0.0] * 12, r'class_costs must be 12 values, each a finite number in'),
        ('non_traversable', ['Persons'], 'non_traversable must be a list, each one of'),
        ('unlabelled_cost', 0.0, 'unlabelled_cost: must be < 0 .* or >= 0.001, got 0.0'),
        ('unlabelled_cost', math.inf, r"< 0 \(Background's\) or in \[0.001, 1e\+06\]"),
        ('seed', -1, r'seed must be an integer in \[0, 2147483647\]'),
        ('segmentation_node', 'robot 1/seg', 'segmentation_node: must be a ROS node name'),
        ('segmentation_node', '1seg', 'not starting with a digit'),
        ('output_dir', '', 'output_dir: must not be empty'),
        ('shutdown_when_done', 'yes', 'shutdown_when_done must be a bool'),
    ],
)
def test_evaluator_refusals_name_the_parameter_and_range(
    name: str, value: object, reason: str
) -> None:
    refusal = check(EVALUATOR[name], value)  # type: ignore[arg-type]
    assert refusal is not None and '\n' not in refusal
    assert re.search(reason, refusal), refusal


@pytest.mark.parametrize(
    ('name', 'value', 'reason'),
    [
        ('resolution', 0, r'resolution must be a finite number in \[0.001, 1000\] m'),
        ('resolution', math.nan, 'got nan'),
        (
            'fusion',
            'magic',
            'fusion must be one of latest, min_uncertainty, bayesian, log_probability, '
            "got 'magic'",
        ),
        ('view_weight', 0.0, r'view_weight must be a finite number in \[0.001, 1\], got 0.0'),
        ('pose_source', 'tf', 'pose_source must be one of pose, odometry'),
        ('area_size', [1e9, 1e9], r'area_size must be 2 values, each a finite number in \[0.001'),
        ('area_size', [0.0, 10.0], r'in \[0.001, 100000\] m, got \[0.0, 10.0\]'),
        ('area_size', [10.0], 'area_size must be 2 values'),
        (
            'area_origin',
            [math.inf, 0.0],
            r'area_origin must be 2 values, each a finite number in \[-1e\+07, 1e\+07\] m, got',
        ),
        ('area_origin', [1e300, 1e300], r'in \[-1e\+07, 1e\+07\] m, got \[1e\+300, 1e\+300\]'),
        ('mount_translation', [0.0, 0.0], 'mount_translation must be 3 values'),
        ('mount_translation', [0.0, math.nan, 0.0], 'got'),
        ('mount_rotation', [1.0, 1.0, 0.0, 0.0], 'mount_rotation: .*norm 1.4142.*unit quaternion'),
        ('mount_rotation', [0.0, 0.0, 1.0], 'mount_rotation must be 4 values'),
        ('pose_tolerance', -0.1, r'pose_tolerance must be a finite number in \[0, 60\] s'),
        ('max_speed', 0.0, r'max_speed must be a finite number in \[0.001, 10000\] m/s'),
        ('max_range', math.inf, 'max_range must be a finite number'),
        ('publish_rate', 0.0, r'publish_rate must be a finite number in \[0.001, 100\] Hz'),
        ('unknown_cost', 0.0, r'unknown_cost: must be < 0 \(\+inf\) or >= 0.001'),
        ('occupancy_max_cost', math.inf, 'occupancy_max_cost must be a finite number'),
        ('frame_id', '', 'frame_id: must not be empty'),
        ('diagnostics_period', math.nan, 'diagnostics_period must be a finite number'),
    ],
)
def test_mapping_refusals_name_the_parameter_and_range(
    name: str, value: object, reason: str
) -> None:
    refusal = check(MAPPING[name], value)  # type: ignore[arg-type]
    assert refusal is not None and '\n' not in refusal
    assert re.search(reason, refusal), refusal


@pytest.mark.parametrize(
    ('name', 'value'),
    [
        ('unlabelled_cost', -5.0),
        ('unlabelled_cost', 2),
        ('non_traversable', ['']),  # the empty string list of a command line
        ('segmentation_node', '/robot1/segmentation_node'),
        ('controls', list(CONTROLS)),
    ],
)
def test_evaluator_accepts(name: str, value: object) -> None:
    assert check(EVALUATOR[name], value) is None  # type: ignore[arg-type]


def test_the_fused_area_is_bounded_in_cells_with_its_memory_stated() -> None:
    assert area_problem([200.0, 200.0], 0.1, 'bayesian') is None  # 4 M cells, 292 MB
    assert area_problem([1e4, 1e4], 0.1, 'latest') is not None
    reason = area_problem([1e4, 1e4], 0.2, 'bayesian')
    assert reason == (
        'area_size 10000 × 10000 m at resolution 0.2 m is 50000 × 50000 cells, must be '
        f'1..{MAX_FUSED_CELLS} cells (73 bytes a cell with bayesian fusion: at most 3650 MB)'
    )
    assert 'is 0 × 50 cells' in str(area_problem([0.01, 10.0], 0.2, 'latest'))
    side = math.isqrt(MAX_FUSED_CELLS)
    assert area_problem([side, side], 1.0, 'latest') is None
    assert area_problem([side + 1, side + 1], 1.0, 'latest') is not None
