"""Command-line arguments shared by the fivebar_calibration commands (pure, no rclpy)."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
from collections.abc import Iterator, Sequence


def split_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """(own arguments, ROS arguments starting at --ros-args, as ``ros2 run`` passes them)."""
    argv = list(argv)
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        return argv[:i], argv[i:]
    return argv, []


def int_at_least(low: int):
    """An argparse ``type``: an integer of at least ``low`` (0 is no "use the default")."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{text!r} is not an integer') from None
        if value < low:
            raise argparse.ArgumentTypeError(f'must be an integer of at least {low}, got {text}')
        return value
    return parse


def seconds(text: str) -> float:
    """An argparse ``type``: a duration in s, 0 or more (``inf`` allowed: no limit)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number of seconds') from None
    if math.isnan(value) or value < 0.0:
        raise argparse.ArgumentTypeError(f'must be 0 or more seconds, got {text}')
    return value


def calibrate_parser() -> argparse.ArgumentParser:
    """The arguments of ``calibrate`` (its own; the ROS ones come after --ros-args)."""
    p = argparse.ArgumentParser(
        prog='calibrate',
        description='fivebar calibration: run the node, calibrate once, or drive a running node. '
                    'ROS arguments (remaps, -p NAME:=VALUE, --params-file) go after --ros-args; '
                    "the node's parameters are listed in docs/nodes.md and by ros2 param list.",
        epilog='exit codes: 0 calibrated (also when an interrupt came too late to stop the run), '
               '1 refused, failed or outcome unknown, 2 bad arguments, 3 rig or node not found '
               'within --wait, 130 interrupted (Ctrl-C or SIGTERM: the run is cancelled, the '
               "outcome is the node's record)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument('--once', action='store_true',
                      help='run the node here, calibrate once, print the report and exit')
    mode.add_argument('--client', action='store_true',
                      help='start a calibration on a running node and follow it')
    p.add_argument('--attach', action='store_true',
                   help='--client: follow the run already in progress on the node instead of '
                        'starting one (Ctrl-C cancels it, as a run this client started)')
    p.add_argument('--node', default=None,
                   help='--client: the calibration node (default fivebar_calibration, '
                        'relative to this namespace)')
    p.add_argument('--wait', type=seconds, default=30.0, metavar='S',
                   help='seconds to wait for the rig (or the node) to appear (default 30)')
    p.add_argument('--timeout', type=seconds, default=0.0, metavar='S',
                   help='give up (cancelling the run) after S seconds; 0 = no limit (default)')
    p.add_argument('--corrected-pose', type=int_at_least(0), default=0, metavar='N',
                   help='after success, print N corrected_pose messages of the driver')
    p.add_argument('--json', action='store_true', help='print the result as JSON instead')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    p.add_argument('--verbose', action='store_true', help="--once: show the node's log")
    return p


@contextlib.contextmanager
def reader_may_stop() -> Iterator[None]:
    """Around what a command prints on stdout: a reader that stops reading early (``| head``)
    ends the output quietly, with no BrokenPipeError, here or at the interpreter's exit."""
    try:
        yield
        sys.stdout.flush()
    except BrokenPipeError:
        # nobody reads any more: what is left goes nowhere (Python's own flush at exit too)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
