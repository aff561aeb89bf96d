"""The parameter tables: every refusal is one line with the name, the range and the unit."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
import yaml

from riskaware_nav.evaluation import CONTROLS, EvaluationConfig, settings
from riskaware_nav.parameters import (
    EVALUATOR_PARAMETERS,
    MAX_NUM_BOOTSTRAPS,
    MAX_NUM_SAMPLES,
    PLANNER_PARAMETERS,
    SEGMENTATION_PARAMETERS,
    Spec,
    check,
    constraint,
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
    [('start', [1.0]), ('start', [math.inf, 0.0]), ('connectivity', 5), ('map_source', 'foo')],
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
    sweep = settings(
        p['methods'],  # type: ignore[arg-type]
        p['risk_weights'],  # type: ignore[arg-type]
        p['samples'],  # type: ignore[arg-type]
        p['bootstraps'],  # type: ignore[arg-type]
        measure=p['measure'],  # type: ignore[arg-type]
        controls=CONTROLS,
    )
    EvaluationConfig(tuple(sweep), pairs=p['pairs'], surprise=p['surprise'])  # type: ignore[arg-type]
    # every value the evaluator accepts is one its segmentation node accepts
    assert EVALUATOR['samples'].high == SEGMENTATION['num_samples'].high == MAX_NUM_SAMPLES
    assert EVALUATOR['bootstraps'].high == SEGMENTATION['num_bootstraps'].high
    assert EVALUATOR['risk_weights'].high == SEGMENTATION['risk_weight'].high
    for name in ('class_costs', 'non_traversable'):
        assert EVALUATOR[name]._replace(read_only=False) == SEGMENTATION[name]
    assert EVALUATOR['measure'].choices == SEGMENTATION['uncertainty_measure'].choices
    # it reads them once: ros2 param set is refused
    assert all(spec.read_only for spec in EVALUATOR_PARAMETERS)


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
