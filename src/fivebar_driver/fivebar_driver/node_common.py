"""Helpers shared by the driver and interferometer nodes: parameter declaration, -h, main()."""

from __future__ import annotations

import array
import sys
from typing import Callable, Sequence

import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.parameter import Parameter

from fivebar_driver.params import DOUBLE, DOUBLE_ARRAY, ParamSpec, usage
from fivebar_interfaces_py import qos
from fivebar_interfaces_py.parameters import START_VALUE_ERRORS, start_value_error

_TYPES = {DOUBLE_ARRAY: Parameter.Type.DOUBLE_ARRAY}

# the nodes' endpoints go without QoS-event waitables (see fivebar_interfaces_py.qos)
NO_EVENTS_PUB, NO_EVENTS_SUB = qos.NO_EVENTS_PUB, qos.NO_EVENTS_SUB


class StartupError(RuntimeError):
    """The node cannot start (bad profile, ...); the message is one line for the log."""


def declare(node: Node, specs: Sequence[ParamSpec]) -> None:
    """Declare every parameter of ``specs`` with its descriptor (unit, range, read-only).

    A start value of the wrong type or out of range is a StartupError: a misconfigured launch
    should stop with one line, not run on a default it did not ask for.
    """
    for s in specs:
        try:
            _declare_one(node, s)
        except START_VALUE_ERRORS as exc:
            raise StartupError(start_value_error(s.name, exc)) from None


def _declare_one(node: Node, s: ParamSpec) -> None:
    desc = ParameterDescriptor(description=s.description, read_only=s.read_only)
    if s.range and s.type == DOUBLE:
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(s.range[0]), to_value=float(s.range[1]), step=0.0)]
    if s.type in _TYPES and not s.default:
        # an empty list has no type of its own in rclpy: declare the type, then the value
        node.declare_parameter(s.name, _TYPES[s.type], desc)
        if node.get_parameter_or(s.name).type_ == Parameter.Type.NOT_SET:
            node.set_parameters([Parameter(s.name, _TYPES[s.type], [])])
    else:
        node.declare_parameter(s.name, s.default, desc)


def value(node: Node, name: str):
    """A parameter's value with arrays as plain lists."""
    v = node.get_parameter(name).value
    return list(v) if isinstance(v, (array.array, list, tuple)) else v


def run(args: Sequence[str] | None, prog: str, summary: str, specs: Sequence[ParamSpec],
        make_node: Callable[[], Node]) -> int:
    """main() as ros2/demos' talker: -h without ROS, then init, spin, clean shutdown."""
    argv = list(sys.argv[1:] if args is None else args)
    mine = argv[:argv.index('--ros-args')] if '--ros-args' in argv else argv
    if '-h' in mine or '--help' in mine:
        print(usage(prog, summary, specs))
        return 0
    if mine:
        print(f'{prog}: unknown argument {mine[0]!r} (ROS arguments go after --ros-args)',
              file=sys.stderr)
        print(usage(prog, summary, specs), file=sys.stderr)
        return 2
    rclpy.init(args=[prog, *argv])
    node = None
    code = 0
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StartupError as exc:
        get_logger(prog).fatal(str(exc))
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
