"""The messages' constants: one for each value the core writes in an enumerated field, no more."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_share_directory
from riskaware_nav.msg import CompactRiskCostMap, MethodResult, RiskCostMap, SkippedFrame

from riskaware_nav.evaluation import CONTROLS, SKIP_CAUSES, settings
from riskaware_nav.evaluation import METHODS as EVALUATED_METHODS
from riskaware_nav.maps.compact import COMPRESSIONS
from riskaware_nav.nodes.evaluator_node import SKIP_REASONS
from riskaware_nav.semantics.names import MEASURES, METHODS

EVERY_SETTING = [
    s
    for measure in MEASURES
    for s in settings(EVALUATED_METHODS, [0.0, 8.0], [2], [3], measure=measure, controls=CONTROLS)
]
"""Every kind of setting an evaluation makes: each method, control and measure, λ 0 and > 0."""


def constants(message: type, prefix: str) -> dict[str, object]:
    """The message's constants whose names start with ``prefix``."""
    return {name: getattr(message, name) for name in dir(message) if name.startswith(prefix)}


def named(prefix: str, values: set[str]) -> dict[str, str]:
    """The constant each value needs: ``PREFIX_VALUE`` ('' is ``PREFIX_NONE``)."""
    return {f'{prefix}{(value or "none").upper()}': value for value in values}


@pytest.mark.parametrize(
    ('message', 'prefix', 'values'),
    [
        # segmentation_node's and mapping_node's maps, and the evaluator's ground-truth maps
        (RiskCostMap, 'METHOD_', {*METHODS, 'ground_truth'}),
        (RiskCostMap, 'MEASURE_', {*MEASURES, 'none'}),
        (CompactRiskCostMap, 'METHOD_', set(METHODS)),
        (CompactRiskCostMap, 'MEASURE_', set(MEASURES)),
        (CompactRiskCostMap, 'COMPRESSION_', set(COMPRESSIONS)),
        # evaluator_node's summary: a control's row is its base method's with the control
        (MethodResult, 'METHOD_', {s.base or s.method for s in EVERY_SETTING}),
        (MethodResult, 'CONTROL_', {s.method if s.base else '' for s in EVERY_SETTING}),
        (MethodResult, 'MEASURE_', {s.measure for s in EVERY_SETTING} | {'none'}),
    ],
    ids=lambda value: value.__name__ if isinstance(value, type) else None,
)
def test_every_value_the_core_writes_has_its_constant_and_every_constant_is_one(
    message: type, prefix: str, values: set[str]
) -> None:
    assert constants(message, prefix) == named(prefix, values)


def test_each_skip_cause_has_its_own_reason_code() -> None:
    codes = constants(SkippedFrame, 'REASON_')
    assert set(codes) == {f'REASON_{cause.upper()}' for cause in SKIP_CAUSES}
    assert len(set(codes.values())) == len(codes) and 0 not in codes.values()  # 0: unset
    assert {cause: codes[f'REASON_{cause.upper()}'] for cause in SKIP_CAUSES} == SKIP_REASONS


UNITS = {
    'cost_std': 'cost units',
    'cost_variance': 'cost units squared',
    'entropy': 'nats',
    'mutual_information': 'nats',
    'max_prob': 'cost units',
    'expected_cost': 'cost units',
    'cvar': 'cost units',
}
"""The unit of V of each measure (riskaware_nav/perception/uncertainty.py computes them)."""


def test_the_map_definition_states_the_unit_of_v_of_every_measure() -> None:
    assert set(UNITS) == set(MEASURES)
    share = Path(get_package_share_directory('riskaware_nav'))
    text = (share / 'msg' / 'RiskCostMap.msg').read_text()
    for measure, unit in UNITS.items():
        assert re.search(rf'^#\s+{measure}\s+{unit}:', text, re.MULTILINE), measure
