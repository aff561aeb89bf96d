"""The parameter tables: every refusal is one line with the name, the range and the unit."""

from __future__ import annotations

import math
import re

import pytest

from riskaware_nav.parameters import (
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
