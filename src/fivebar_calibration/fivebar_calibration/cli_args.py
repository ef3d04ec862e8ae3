"""Command-line arguments shared by the fivebar_calibration commands (pure, no rclpy)."""

from __future__ import annotations

import argparse
import contextlib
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


def calibrate_parser() -> argparse.ArgumentParser:
    """The arguments of ``calibrate`` (its own; the ROS ones come after --ros-args)."""
    p = argparse.ArgumentParser(
        prog='calibrate',
        description='fivebar calibration: run the node, calibrate once, or drive a running node. '
                    'ROS arguments (remaps, -p NAME:=VALUE, --params-file) go after --ros-args; '
                    "the node's parameters are listed in the README and by ros2 param list.",
        epilog='exit codes: 0 calibrated (also when an interrupt came too late to stop the run), '
               '1 refused, failed or outcome unknown, 2 bad arguments, 3 rig or node not found '
               'within --wait, 130 interrupted (Ctrl-C or SIGTERM: the run is cancelled, the '
               "outcome is the node's record)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument('--once', action='store_true',
                      help='run the node here, calibrate once, print the report and exit')
    mode.add_argument('--client', action='store_true',
                      help='start a calibration on a running node and follow it')
    p.add_argument('--node', default=None,
                   help='--client: the calibration node (default fivebar_calibration, '
                        'relative to this namespace)')
    p.add_argument('--wait', type=float, default=30.0, metavar='S',
                   help='seconds to wait for the rig (or the node) to appear (default 30)')
    p.add_argument('--timeout', type=float, default=0.0, metavar='S',
                   help='give up (cancelling the run) after S seconds; 0 = no limit (default)')
    p.add_argument('--corrected-pose', type=int, default=0, metavar='N',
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
