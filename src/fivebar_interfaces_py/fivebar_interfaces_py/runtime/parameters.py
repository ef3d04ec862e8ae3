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

``start_ros(prog, args, specs)`` checks the ROS arguments before ``rclpy.init``
(``check_arguments``): rcl refuses a bad one with an exception (a traceback), and it merges a
``-p`` value into a ``--params-file`` value of another type so that rclpy keeps the file's
(``-p grid_size:=7.0`` over a file's ``grid_size: 7`` runs with 7). So each ``-p`` value is
typed as rcl types it (``rcl_value_type``) and a wrong type is the same line as without a file;
a ``-p`` name the node does not have is refused with the close name; an argument rcl cannot
parse, a missing ``--params-file`` or an unknown flag is one line (``ArgumentError``: exit 2).
"""

from __future__ import annotations

import array
import ast
import difflib
import math
import os
import re
from collections.abc import Sequence
from typing import Any

import rclpy
import yaml
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from fivebar_interfaces_py.contract.param_spec import ROS_VALUE_FLAGS, ParamSpec, ros_tokens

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


class ArgumentError(StartupError):
    """ROS arguments that cannot be used (unknown, unparsable, a missing file, a parameter the
    node does not have); the message is one line, the exit code that of bad arguments (2)."""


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


# -- ROS arguments, checked before rclpy.init ------------------------------------------------

#: rcl's flags that stand alone (those that take a value: param_spec.ROS_VALUE_FLAGS).
_PLAIN_FLAGS = tuple(f'--{on}-{what}-logs' for on in ('enable', 'disable')
                     for what in ('rosout', 'stdout', 'external-lib'))
#: Parameters rclpy declares on every node itself.
_RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')

# rcl_yaml_param_parser's reading of a plain scalar (parse.c get_value): bool words, then
# strtoll(base 0), then strtod, else a string; quoted or tagged !!str: a string
_TRUE = ('Y', 'y', 'yes', 'Yes', 'YES', 'true', 'True', 'TRUE', 'on', 'On', 'ON')
_FALSE = ('N', 'n', 'no', 'No', 'NO', 'false', 'False', 'FALSE', 'off', 'Off', 'OFF')
_YAML_FLOATS = {'.nan': math.nan, '.NaN': math.nan, '.NAN': math.nan, '.inf': math.inf,
                '.Inf': math.inf, '.INF': math.inf, '+.inf': math.inf, '+.Inf': math.inf,
                '+.INF': math.inf, '-.inf': -math.inf, '-.Inf': -math.inf, '-.INF': -math.inf}
_C_INT = re.compile(r'\s*([+-]?)(?:0[xX]([0-9a-fA-F]+)|(0[0-7]*)|([1-9][0-9]*))')
_C_DEC = re.compile(r'\s*[+-]?((?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?)')
_C_HEX = re.compile(r'\s*[+-]?0[xX]((?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)'
                    r'(?:[pP][+-]?[0-9]+)?)')
_C_SPECIAL = re.compile(r'\s*([+-]?)(inf(?:inity)?|nan(?:\([0-9A-Za-z_]*\))?)', re.IGNORECASE)
_INT64 = (-2 ** 63, 2 ** 63 - 1)
_SMALLEST_NORMAL = 2.2250738585072014e-308


def _c_float(text: str) -> float | None:
    """strtod over the whole text, or None (no number, or out of range: ERANGE)."""
    special = _C_SPECIAL.fullmatch(text)
    if special:
        value = math.inf if special[2].lower().startswith('inf') else math.nan
        return -value if special[1] == '-' else value
    hexa = _C_HEX.fullmatch(text)
    mantissa = None
    if hexa:
        body = text.strip()
        try:
            value = float.fromhex(body if 'p' in body.lower() else body + 'p0')
        except OverflowError:
            return None   # ERANGE
        mantissa = hexa[1].lower().split('p')[0]
    elif _C_DEC.fullmatch(text):
        value = float(text)
        mantissa = text.strip().lower().split('e')[0]
    if mantissa is None:
        return None
    if math.isinf(value) or 0.0 < abs(value) < _SMALLEST_NORMAL or \
            (value == 0.0 and mantissa.strip('+-.0x')):
        return None   # ERANGE: rcl takes it as a string
    return value


def _scalar(event: yaml.ScalarEvent) -> tuple[Parameter.Type, Any]:
    text = event.value
    if event.style in ("'", '"') or event.tag == 'tag:yaml.org,2002:str':
        return Parameter.Type.STRING, text
    if text in _TRUE or text in _FALSE:
        return Parameter.Type.BOOL, text in _TRUE
    m = _C_INT.fullmatch(text)
    if m:
        n = int(m[2], 16) if m[2] else int(m[3], 8) if m[3] else int(m[4])
        n = -n if m[1] == '-' else n
        if _INT64[0] <= n <= _INT64[1]:
            return Parameter.Type.INTEGER, n
    if text in _YAML_FLOATS:
        return Parameter.Type.DOUBLE, _YAML_FLOATS[text]
    x = _c_float(text)
    if x is not None:
        return Parameter.Type.DOUBLE, x
    return Parameter.Type.STRING, text


_ARRAY_OF = {Parameter.Type.BOOL: Parameter.Type.BOOL_ARRAY,
             Parameter.Type.INTEGER: Parameter.Type.INTEGER_ARRAY,
             Parameter.Type.DOUBLE: Parameter.Type.DOUBLE_ARRAY,
             Parameter.Type.STRING: Parameter.Type.STRING_ARRAY}


def rcl_value_type(text: str) -> tuple[Parameter.Type, Any]:
    """The type and value rcl gives the value of ``-p NAME:=<text>`` (NOT_SET for ``[]``).

    ValueError with the YAML parser's reason for a value rcl cannot parse either; a value that
    parses as YAML but not as a parameter (a mapping, mixed types) is rcl's to refuse."""
    try:   # libyaml, as rcl parses it, where PyYAML has it
        events = [e for e in yaml.parse(text, Loader=getattr(yaml, 'CSafeLoader',
                                                             yaml.SafeLoader))
                  if not isinstance(e, (yaml.StreamStartEvent, yaml.StreamEndEvent,
                                        yaml.DocumentStartEvent, yaml.DocumentEndEvent))]
    except yaml.YAMLError as exc:
        raise ValueError(getattr(exc, 'problem', None) or 'not valid YAML') from None
    if not events:
        raise ValueError('no value')
    if len(events) == 1 and isinstance(events[0], yaml.ScalarEvent):
        return _scalar(events[0])
    if isinstance(events[0], yaml.SequenceStartEvent) and \
            all(isinstance(e, yaml.ScalarEvent) for e in events[1:-1]):
        items = [_scalar(e) for e in events[1:-1]]
        if not items:
            return Parameter.Type.NOT_SET, None
        types = {t for t, _ in items}
        if len(types) == 1:
            return _ARRAY_OF[items[0][0]], [v for _, v in items]
    raise ValueError('a parameter value is a scalar or a list of one type')


def _ros_items(args: Sequence[str]) -> list[tuple[str, str]]:
    """(flag, value) of every ROS flag that takes a value, in order."""
    return [(f, v) for f, v in ros_tokens(args) if f in ROS_VALUE_FLAGS and v is not None]


def _rcl_text(exc: Exception) -> str:
    """rcl's message without its prefix and its source locations."""
    text = str(exc.args[0]) if exc.args else str(exc)
    text = text.removeprefix('Failed to parse ROS arguments: ')
    text = text.removeprefix('failed to initialize rcl: ')
    return re.sub(r', at \S+:\d+', '', text).strip()


def _unknown(exc: Exception) -> str:
    """One line for rcl's UnknownROSArgsError (its message is the list of them)."""
    try:
        unknown = [str(a) for a in ast.literal_eval(str(exc.args[0]))]
    except (ValueError, SyntaxError, IndexError):
        return f'unknown ROS arguments: {exc}'
    first = unknown[0]
    if ':=' in first and not first.startswith('-'):
        hint = f' (a parameter: -p {first}; a remap: -r {first})'
    else:
        close = difflib.get_close_matches(first, (*ROS_VALUE_FLAGS, *_PLAIN_FLAGS), 1, 0.6)
        hint = f' (did you mean {close[0]}?)' if close else ''
    return f'unknown ROS argument{"s" if len(unknown) > 1 else ""} {" ".join(unknown)}{hint}'


def _check_parameter(item: str, specs: dict[str, ParamSpec]) -> None:
    """Refuse ``-p [NODE:]NAME:=VALUE`` for a name not in ``specs`` or a value of the wrong
    type. An item addressed to a node by name is left to that node (rclpy keeps it apart)."""
    target, _, text = item.partition(':=')
    node, _, name = target.rpartition(':')
    if node:
        return
    try:
        got, value = rcl_value_type(text)
    except ValueError:
        return   # rcl took it (check_arguments asked it first): rclpy's to judge
    spec = specs.get(name)
    if spec is None:
        if name in _RCLPY_PARAMETERS or name.startswith('qos_overrides.'):
            return
        close = difflib.get_close_matches(name, specs, 1, 0.6)
        hint = f': did you mean {close[0]}?' if close else ' (-h lists the parameters)'
        raise ArgumentError(f'unknown parameter {name!r} in -p {item}{hint}')
    want = _ROS_TYPES[spec.param_type]
    if got == want or (got == Parameter.Type.NOT_SET and spec.param_type.endswith('[]')):
        return
    if got == Parameter.Type.NOT_SET:
        raise StartupError(f"bad start value for {name}: Trying to set parameter '{name}' to "
                           f"'[]' (an empty list), expecting type '{want.name}'")
    # rclpy's own words, as without a params file
    # (rclpy passes the type's name, not the Type)
    refusal = InvalidParameterTypeException(Parameter(name, got, value),
                                            want.name)  # type: ignore[arg-type]
    raise StartupError(start_value_error(name, refusal))


def check_arguments(args: Sequence[str], specs: Sequence[ParamSpec] | None = None) -> None:
    """Refuse what ``rclpy.init`` would meet with a traceback or a node would misread.

    ArgumentError: a ``--params-file`` that is not there, an argument rcl cannot parse or does
    not know, a ``-p`` name not in ``specs``; StartupError: a ``-p`` value of the wrong type for
    its parameter (the line rclpy's refusal gets). ``specs`` None: no ``-p`` checks (a node
    with parameters of no spec)."""
    items = _ros_items(args)
    for flag, value in items:
        if flag == '--params-file' and not os.path.isfile(value):
            raise ArgumentError(f'--params-file {value}: no such file')
        if flag == '--params-file' and not os.access(value, os.R_OK):
            raise ArgumentError(f'--params-file {value}: cannot read it')
    checked = [(f, v) for f, v in items if f in ('-p', '--param')] if specs is not None else []
    for flag, item in checked:   # before rcl: the YAML parser's reason is clearer than rcl's
        target, sep, text = item.partition(':=')
        try:
            if sep:
                rcl_value_type(text)
        except ValueError as exc:
            raise ArgumentError(f'bad ROS argument {flag} {item}: not a value rcl can read '
                                f'({exc})') from None
    try:
        remove_ros_args(['prog', *args])
    except _rclpy.UnknownROSArgsError as exc:
        raise ArgumentError(_unknown(exc)) from None
    except (_rclpy.RCLInvalidROSArgsError, _rclpy.RCLError) as exc:
        raise ArgumentError(f'bad ROS arguments: {_rcl_text(exc)}') from None
    by_name = {s.name: s for s in specs or ()}
    for _, item in checked:
        _check_parameter(item, by_name)


def start_ros(prog: str, args: Sequence[str], specs: Sequence[ParamSpec] | None) -> None:
    """``check_arguments``, then ``rclpy.init`` without rclpy's signal handlers (the nodes and
    ``calibrate`` handle SIGINT and SIGTERM themselves); anything else rcl refuses at init (a
    bad ROS_DOMAIN_ID, ...) is a StartupError with rcl's line."""
    check_arguments(args, specs)
    try:
        rclpy.init(args=[prog, *args], signal_handler_options=SignalHandlerOptions.NO)
    except (_rclpy.RCLError, _rclpy.UnknownROSArgsError, _rclpy.RCLInvalidROSArgsError,
            ValueError) as exc:
        raise StartupError(f'cannot start ROS: {_rcl_text(exc)}') from None


def typed_parameter(name: str, value: Any) -> Parameter:
    """A parameter of the geometry and record types the driver declares: a string, a double,
    or a double array (which may be empty)."""
    if isinstance(value, str):
        return Parameter(name, Parameter.Type.STRING, value)
    if isinstance(value, (int, float)):
        return Parameter(name, Parameter.Type.DOUBLE, float(value))
    return Parameter(name, Parameter.Type.DOUBLE_ARRAY, [float(x) for x in value])
