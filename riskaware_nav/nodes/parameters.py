"""Declare a node's parameter table and enforce it at start-up and at run time."""

from __future__ import annotations

import array
from collections.abc import Callable, Sequence
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from riskaware_nav.nodes.parameter_spec import ParameterError, Spec, check, constraint

TYPES = {
    'bool': Parameter.Type.BOOL,
    'int': Parameter.Type.INTEGER,
    'float': Parameter.Type.DOUBLE,
    'str': Parameter.Type.STRING,
    'int_array': Parameter.Type.INTEGER_ARRAY,
    'float_array': Parameter.Type.DOUBLE_ARRAY,
    'str_array': Parameter.Type.STRING_ARRAY,
}


def descriptor(spec: Spec) -> ParameterDescriptor:
    """The ROS descriptor of a parameter: its type, meaning, allowed values and read-only flag.

    Typing is dynamic so that the table, not rclpy, judges every value: a start-up value and
    ``ros2 param set`` then get the same refusal, in the parameter's units (an integer is a
    valid double, an empty list a valid string list).
    """
    return ParameterDescriptor(
        name=spec.name,
        type=TYPES[spec.kind].value,
        description=spec.description + (f' ({spec.unit})' if spec.unit else ''),
        additional_constraints=constraint(spec),
        read_only=spec.read_only,
        dynamic_typing=True,
    )


def declare_table(
    node: Node,
    specs: Sequence[Spec],
    extra: Callable[[str, Any], str | None] | None = None,
    *,
    refused: dict[str, str] | None = None,
) -> None:
    """Declare every parameter of ``specs`` on ``node``, refusing values the table refuses.

    ``extra(name, value)`` adds checks that need the node's state. A refused start-up value
    raises :class:`ParameterError` with the reason ``ros2 param set`` would get; with
    ``refused`` (a lifecycle node, which fails its configure instead) the reason is put there
    under the parameter's name, the parameter declared with its default, and the entry removed
    once a value is accepted for it.
    """
    table = {spec.name: spec for spec in specs}
    defaults: set[str] = set()  # declared with their default after a refusal: not checked

    def on_set(params: list[Parameter]) -> SetParametersResult:
        for p in params:
            spec = table.get(p.name)
            if spec is None or p.name in defaults:
                continue
            # dynamic typing set the stored descriptor's type to the request's: keep the table's
            if node.has_parameter(p.name):
                node.describe_parameter(p.name).type = TYPES[spec.kind].value
            # arrays arrive as array.array from a set request, as lists from a params file
            value = list(p.value) if isinstance(p.value, (array.array, tuple)) else p.value
            reason = check(spec, value) or (extra(p.name, value) if extra else None)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        if refused is not None:
            for p in params:
                refused.pop(p.name, None)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    for spec in specs:
        try:
            node.declare_parameter(spec.name, spec.default, descriptor(spec))
        except InvalidParameterValueException as exc:
            text = str(exc).removesuffix(f': {spec.name}')  # rclpy appends the name
            reason = text.partition(' Reason: ')[2] or text
            if refused is None:
                raise ParameterError(reason) from None
            defaults.add(spec.name)  # a default the state refuses too (an area too large)
            node.declare_parameter(spec.name, spec.default, descriptor(spec), ignore_override=True)
            defaults.remove(spec.name)
            refused[spec.name] = reason
