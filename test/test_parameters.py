"""The parameter tables: every refusal is one line with the name, the range and the unit."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
import yaml

from riskaware_nav.parameters import (
    MAPPING_PARAMETERS,
    MAX_FUSED_CELLS,
    MAX_NUM_BOOTSTRAPS,
    MAX_NUM_SAMPLES,
    PLANNER_PARAMETERS,
    SEGMENTATION_PARAMETERS,
    Spec,
    area_problem,
    check,
    constraint,
)

SEGMENTATION = {spec.name: spec for spec in SEGMENTATION_PARAMETERS}
PLANNER = {spec.name: spec for spec in PLANNER_PARAMETERS}


@pytest.mark.parametrize('spec', SEGMENTATION_PARAMETERS + PLANNER_PARAMETERS, ids=str)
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


MAPPING = {spec.name: spec for spec in MAPPING_PARAMETERS}
CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'riskaware_nav.yaml'


def test_mapping_table_accepts_the_shipped_params_file_and_documents_each_parameter() -> None:
    shipped = yaml.safe_load(CONFIG.read_text())['mapping_node']['ros__parameters']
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
        ('resolution', 0, r'resolution must be a finite number in \[0.001, 1000\] m'),
        ('resolution', math.nan, 'got nan'),
        (
            'fusion',
            'magic',
            "fusion must be one of latest, min_uncertainty, bayesian, got 'magic'",
        ),
        ('pose_source', 'tf', 'pose_source must be one of pose, odometry'),
        ('area_size', [1e9, 1e9], r'area_size must be 2 values, each a finite number in \[0.001'),
        ('area_size', [0.0, 10.0], r'in \[0.001, 100000\] m, got \[0.0, 10.0\]'),
        ('area_size', [10.0], 'area_size must be 2 values'),
        (
            'area_origin',
            [math.inf, 0.0],
            'area_origin must be 2 values, each a finite number, in m',
        ),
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
    ],
)
def test_mapping_refusals_name_the_parameter_and_range(
    name: str, value: object, reason: str
) -> None:
    refusal = check(MAPPING[name], value)  # type: ignore[arg-type]
    assert refusal is not None and '\n' not in refusal
    assert re.search(reason, refusal), refusal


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
