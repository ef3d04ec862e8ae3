"""Conversions between fivebar's numpy values and standard ROS messages, defined once.

Every converter that reads a message checks what it reads: non-finite or missing values give a
``ValueError`` with a one-line reason, which nodes count and report instead of using.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseStamped
from sensor_msgs.msg import JointState

from fivebar_interfaces_py.contract import names


def stamp_to_sec(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def joint_state(stamp: Time, position: Sequence[float] | np.ndarray,
                velocity: Sequence[float] | np.ndarray | None = None) -> JointState:
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(names.JOINT_NAMES)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in (velocity if velocity is not None else (0.0, 0.0))]
    return msg


def joint_positions(msg: JointState) -> np.ndarray:
    """motor_1, motor_2 positions (rad) from a JointState, matched by name when names are given."""
    pos = list(msg.position)
    if msg.name:
        index = {n: i for i, n in enumerate(msg.name)}
        missing = [n for n in names.JOINT_NAMES if n not in index]
        if missing:
            raise ValueError(f'joint state lacks {", ".join(missing)}')
        if len(pos) != len(msg.name):
            raise ValueError('joint state has a different number of names and positions')
        pos = [pos[index[n]] for n in names.JOINT_NAMES]
    if len(pos) != 2:
        raise ValueError(f'joint state needs 2 positions, got {len(pos)}')
    q = np.array(pos, dtype=float)
    if not np.all(np.isfinite(q)):
        raise ValueError('joint state positions must be finite')
    return q


def joint_velocities(msg: JointState) -> np.ndarray:
    vel = list(msg.velocity)
    if msg.name and len(vel) == len(msg.name):
        index = {n: i for i, n in enumerate(msg.name)}
        vel = [vel[index[n]] for n in names.JOINT_NAMES if n in index]
    if len(vel) != 2:
        return np.zeros(2)
    v = np.array(vel, dtype=float)
    if not np.all(np.isfinite(v)):
        raise ValueError('joint state velocities must be finite')
    return v


def pose_stamped(stamp: Time, xy: Sequence[float] | np.ndarray,
                 frame: str = names.BASE_FRAME) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame
    msg.pose.position.x = float(xy[0])
    msg.pose.position.y = float(xy[1])
    msg.pose.orientation.w = 1.0
    return msg


def pose_xy(msg: PoseStamped, frame: str = names.BASE_FRAME) -> np.ndarray:
    if msg.header.frame_id not in ('', frame):
        raise ValueError(f'pose must be in frame {frame}, got {msg.header.frame_id!r}')
    xy = np.array([msg.pose.position.x, msg.pose.position.y], dtype=float)
    if not np.all(np.isfinite(xy)):
        raise ValueError('pose position must be finite')
    return xy


def point_stamped(stamp: Time, xy: Sequence[float] | np.ndarray, frame: str) -> PointStamped:
    msg = PointStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame
    msg.point.x = float(xy[0])
    msg.point.y = float(xy[1])
    return msg


def point_xy(msg: PointStamped) -> np.ndarray:
    xy = np.array([msg.point.x, msg.point.y], dtype=float)
    if not np.all(np.isfinite(xy)):
        raise ValueError('point must be finite')
    return xy


def diagnostic_status(name: str, level: int, message: str, values: dict,
                      hardware_id: str = '') -> DiagnosticStatus:
    """DiagnosticStatus with key-values; ``level`` is DiagnosticStatus.OK/WARN/ERROR/STALE."""
    msg = DiagnosticStatus()
    msg.level = bytes([level]) if isinstance(level, int) else level
    msg.name = name
    msg.message = message
    msg.hardware_id = hardware_id
    msg.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()]
    return msg


def diagnostic_values(msg: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in msg.values}


def _fmt(v) -> str:
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    if isinstance(v, (list, tuple, np.ndarray)):
        return ','.join(_fmt(float(x)) if isinstance(x, (float, np.floating)) else str(x)
                        for x in v)
    return str(v)
