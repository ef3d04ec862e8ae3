"""Command-line arguments shared by the fivebar_calibration commands (pure, no rclpy)."""

from __future__ import annotations

from typing import Sequence


def split_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """(own arguments, ROS arguments starting at --ros-args, as ``ros2 run`` passes them)."""
    argv = list(argv)
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        return argv[:i], argv[i:]
    return argv, []
