"""Parameter declaration shared by the nodes, and the one line for a start value rclpy refused.

``declare_parameters(node, specs)`` declares every ``param_spec.ParamSpec`` with its descriptor
(description with unit, floating-point or integer range, read-only, choices and lengths as
additional constraints); ``parameter_value(node, name)`` reads one back with arrays as plain
lists. An empty list has no type of its own in rclpy: such arrays are declared by type, then
set to ``[]`` when no start value was given.

A node declares its parameters at start; rclpy refuses a ``-p`` / ``--params-file`` value of the
wrong type or outside the descriptor's range with an exception. Every fivebar node turns that
into one line (``StartupError``: FATAL in the log, non-zero exit), never a traceback. Types are
strict, as in rclpy: ``-p time_scale:=10`` is an integer and a double parameter refuses it; the
line says how to write the value instead (``10.0``). A value outside a parameter's ``choices``
is refused at start with the words a runtime write gets. Runtime writes (``ros2 param set``)
are refused by rclpy with the same reason in the answer.
"""

from __future__ import annotations

import array
import re
from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from fivebar_interfaces_py.param_spec import ParamSpec

_TYPE_TEXT = re.compile(r"to '(?P<value>.*)' of type '(?P<got>\w+)', "
                        r"expecting type '(?:Type\.)?(?P<want>\w+)'")
START_VALUE_ERRORS = (InvalidParameterTypeException, InvalidParameterValueException,
                      ParameterException)


def _hint(value: str, got: str, want: str) -> str:
    if got == 'INTEGER' and want == 'DOUBLE':
        return f' (write {value}.0 for a double)'
    if got == 'INTEGER_ARRAY' and want == 'DOUBLE_ARRAY':
        items = [v.strip() for v in value.strip('[]').split(',') if v.strip()]
        return f' (write [{", ".join(v if "." in v else v + ".0" for v in items)}])'
    if got == 'DOUBLE' and want == 'INTEGER':
        return ' (an integer, without a decimal point)'
    return ''


def start_value_error(name: str, exc: Exception) -> str:
    """One line for a start value of ``name`` that rclpy refused at declaration."""
    text = str(exc.args[0]) if exc.args else str(exc)
    text = text.removesuffix(f': {name}')   # rclpy appends the name
    m = _TYPE_TEXT.search(text)
    hint = _hint(m['value'], m['got'], m['want']) if m else ''
    return f'bad start value for {name}: {text}{hint}'


class StartupError(RuntimeError):
    """The node cannot start (bad start value, profile, ...); the message is one line."""


_ROS_TYPES = {
    'bool': Parameter.Type.BOOL, 'integer': Parameter.Type.INTEGER,
    'double': Parameter.Type.DOUBLE, 'string': Parameter.Type.STRING,
    'bool[]': Parameter.Type.BOOL_ARRAY, 'integer[]': Parameter.Type.INTEGER_ARRAY,
    'double[]': Parameter.Type.DOUBLE_ARRAY, 'string[]': Parameter.Type.STRING_ARRAY,
}


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ParameterDescriptor of a spec: text with unit, range, read-only, constraints."""
    desc = ParameterDescriptor(description=spec.describe(), read_only=spec.read_only,
                               additional_constraints=spec.constraints(),
                               type=_ROS_TYPES[spec.param_type].value)
    if spec.range is not None and spec.param_type == 'double':
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(spec.range[0]), to_value=float(spec.range[1]), step=0.0)]
    elif spec.range is not None and spec.param_type == 'integer':
        desc.integer_range = [IntegerRange(
            from_value=int(spec.range[0]), to_value=int(spec.range[1]), step=1)]
    return desc


def _typed_default(spec: ParamSpec) -> Any:
    t, v = spec.param_type, spec.default
    if t == 'double[]':
        return [float(x) for x in v]
    if t == 'integer[]':
        return [int(x) for x in v]
    if t == 'double' and not isinstance(v, bool):
        return float(v)
    return list(v) if isinstance(v, tuple) else v


def _declare(node: Node, spec: ParamSpec) -> None:
    desc = descriptor(spec)
    default = _typed_default(spec)
    if default != [] or not spec.param_type.endswith('[]'):
        node.declare_parameter(spec.name, default, desc)
        return
    ptype = _ROS_TYPES[spec.param_type]
    desc.read_only = False     # until the empty value is set (rclpy keeps this object)
    node.declare_parameter(spec.name, ptype, desc)
    if node.get_parameter_or(spec.name).type_ == Parameter.Type.NOT_SET:
        result, = node.set_parameters([Parameter(spec.name, ptype, [])])
        if not result.successful:
            raise StartupError(f'cannot declare {spec.name}: {result.reason}')
    if spec.read_only:
        node.set_descriptor(spec.name, descriptor(spec))


def declare_parameters(node: Node, specs: Sequence[ParamSpec]) -> None:
    """Declare every parameter of ``specs`` with its descriptor (call before set callbacks).

    A start value of the wrong type or out of range is a StartupError with one line
    (``start_value_error``): a misconfigured launch should stop, not run on a default it did not
    ask for.
    """
    for spec in specs:
        try:
            _declare(node, spec)
        except START_VALUE_ERRORS as exc:
            raise StartupError(start_value_error(spec.name, exc)) from None
        reason = spec.choice_error(node.get_parameter(spec.name).value)
        if reason:
            raise StartupError(f'bad start value: {reason}')


def parameter_value(node: Node, name: str) -> Any:
    """A parameter's value, arrays as plain Python lists (of floats, ints, bools or strings)."""
    v = node.get_parameter(name).value
    if isinstance(v, (array.array, list, tuple)):
        return list(v)
    return v.tolist() if hasattr(v, 'tolist') else v
