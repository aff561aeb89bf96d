"""A node parameter's specification and its check: type, default, allowed values, read-only.

A node declares every parameter of its table (:mod:`riskaware_nav.nodes.tables`; the ROS side
turns a :class:`Spec` into a ``ParameterDescriptor``) and validates start-up values and
``ros2 param set`` requests with the same :func:`check`, so both get the same one-line refusal,
in the parameter's units. ``riskaware-nav evaluate`` checks its options with it too.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Sequence
from typing import Literal, NamedTuple, TypeAlias

__all__ = [
    'Kind',
    'ParameterError',
    'Rule',
    'Spec',
    'Value',
    'check',
    'constraint',
    'cost_or_negative',
    'not_empty',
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
    rule: Rule | None = None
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


Rule: TypeAlias = Callable[[Value], str | None]
"""A further check of a value: why it is refused, or None."""


def not_empty(value: Value) -> str | None:
    """The rule of a string or list that must not be empty."""
    return None if value else 'must not be empty'


def cost_or_negative(meaning: str, low: float) -> Rule:
    """The rule of a cost where < 0 means ``meaning``: between 0 and ``low`` is refused."""

    def rule(value: Value) -> str | None:
        if isinstance(value, (int, float)) and 0 <= value < low:
            return f'must be < 0 ({meaning}) or >= {low:g}'
        return None

    return rule
