"""One declaration of a node parameter, shared by every fivebar node (pure Python, no rclpy).

A node lists its parameters as ``ParamSpec`` values: name, default, description, unit, range,
read-only, allowed choices and lengths.
``fivebar_interfaces_py.runtime.parameters.declare_parameters`` declares them with rclpy
(descriptor text, range, read-only); ``usage`` prints them for ``-h`` without starting ROS. The ROS
type follows the default's Python type (float -> double, int -> integer, bool -> bool, str ->
string, list -> double[]) unless ``type`` names it, e.g.
``'integer[]'`` for a list of integers.

``choices`` and ``length`` are documentation and descriptor text (``additional_constraints``):
rclpy has no such checks. ``declare_parameters`` refuses a start value outside ``choices``
(``choice_error``); the node's on-set callback makes the checks of later writes with its own
one-line reasons.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

#: rcl's flags (after ``--ros-args``) that take a value, the next argument.
ROS_VALUE_FLAGS = ('-p', '--param', '-r', '--remap', '--params-file', '-e', '--enclave',
                   '--log-level', '--log-config-file', '--log-file-name')
#: ROS parameter types by name, as ``declare_parameters`` maps them to rclpy's.
TYPES = ('bool', 'integer', 'double', 'string', 'bool[]', 'integer[]', 'double[]', 'string[]')
# bool before int: True is an int too
_SCALAR = ((bool, 'bool'), (int, 'integer'), (float, 'double'), (str, 'string'))


@dataclass(frozen=True)
class ParamSpec:
    """A parameter: name, default, description, unit (SI), range, read-only, choices, lengths."""

    name: str
    default: Any
    description: str
    unit: str = ''
    range: tuple[float, float] | None = None
    read_only: bool = False
    choices: tuple[str, ...] = ()
    length: tuple[int, ...] = ()
    type: str | None = None

    def __post_init__(self) -> None:
        if self.type is not None and self.type not in TYPES:
            raise ValueError(f'parameter {self.name}: type must be one of {", ".join(TYPES)}, '
                             f'got {self.type!r}')
        if self.range is not None and not self.range[0] <= self.range[1]:
            raise ValueError(f'parameter {self.name}: range must be (low, high)')
        _ros_type(self)   # a default of no ROS type fails here, not at declaration

    @property
    def param_type(self) -> str:
        """The ROS type name (one of TYPES)."""
        return _ros_type(self)

    @property
    def type_text(self) -> str:
        """``double[2]``, ``double[0 or 5]``, or the plain type name."""
        t = self.param_type
        if self.length and t.endswith('[]'):
            return f'{t[:-2]}[{" or ".join(str(n) for n in self.length)}]'
        return t

    def describe(self) -> str:
        """Descriptor text: the description and its unit, e.g. ``velocity limit [rad/s]``."""
        return f'{self.description} [{self.unit}]' if self.unit else self.description

    def choice_error(self, value: Any) -> str | None:
        """The one-line refusal of a value outside ``choices`` (None: allowed or no choices);
        the same words at start and for a write at run time."""
        if self.choices and value not in self.choices:
            return f'{self.name} must be one of {", ".join(self.choices)}, got {value!r}'
        return None

    def constraints(self) -> str:
        """What the value must be beyond its type and range, for ``additional_constraints``."""
        parts = []
        if self.choices:
            parts.append(f'one of {", ".join(self.choices)}')
        if self.length:
            parts.append(f'{" or ".join(str(n) for n in self.length)} values')
        return '; '.join(parts)


def _ros_type(spec: ParamSpec) -> str:
    if spec.type is not None:
        return spec.type
    if isinstance(spec.default, (list, tuple)):
        return 'double[]'
    for py, name in _SCALAR:
        if isinstance(spec.default, py):
            return name
    raise TypeError(f'parameter {spec.name}: no ROS type for a default of type '
                    f'{type(spec.default).__name__}; give type=')


def usage(prog: str, summary: str, specs: Sequence[ParamSpec]) -> str:
    """Text of ``-h``: synopsis, ROS arguments and every parameter with default and unit."""
    lines = [
        f'usage: {prog} [-h] [--ros-args -r __ns:=/NS -r __node:=NAME -p NAME:=VALUE '
        '--params-file FILE ...]',
        '',
        summary,
        '',
        'parameters (set with -p NAME:=VALUE or --params-file; SI units):',
    ]
    for s in specs:
        unit = f', {s.unit}' if s.unit else ''
        ro = ', read only' if s.read_only else ''
        rng = f', range [{s.range[0]:g}, {s.range[1]:g}]' if s.range else ''
        choices = f', one of {"|".join(s.choices)}' if s.choices else ''
        lines.append(f'  {s.name} ({s.type_text}{unit}{ro}{rng}{choices}) default {s.default!r}')
        lines.append(f'      {s.description}')
    return '\n'.join(lines)


def ros_tokens(args: Sequence[str]) -> list[tuple[str, str | None]]:
    """(flag, its value or None) of every argument between ``--ros-args`` and ``--``."""
    out: list[tuple[str, str | None]] = []
    argv = list(args)
    in_ros = False
    i = 0
    while i < len(argv):
        a = argv[i]
        if a == '--ros-args':
            in_ros = True
        elif a == '--':
            in_ros = False
        elif in_ros and a in ROS_VALUE_FLAGS:
            out.append((a, argv[i + 1] if i + 1 < len(argv) else None))
            i += 1
        elif in_ros:
            out.append((a, None))
        i += 1
    return out


def wants_help(args: Sequence[str]) -> bool:
    """True if ``-h`` or ``--help`` stands among the ROS arguments as a flag of its own."""
    return any(flag in ('-h', '--help') for flag, _ in ros_tokens(args))
