"""The ROS adapter's judgement of the driver from what it has received, in-process: RosRig on a
node of its own with no peers, its callbacks fed messages directly."""

from __future__ import annotations

import pytest
import rclpy
from builtin_interfaces.msg import Time
from rosutil import ros_context

from fivebar_calibration.rig_port import RefusedError
from fivebar_calibration.ros_rig import RosRig
from fivebar_interfaces_py import conversions, names

DRIVER = '/' + names.DRIVER_NODE


@pytest.fixture
def rig():
    with ros_context() as ctx:
        node = rclpy.create_node('ros_link_test', context=ctx)
        r = RosRig(node, DRIVER, '/' + names.INTERFEROMETER_NODE)
        yield r   # pytest resumes here after the test, failed or not
        r.shutdown()
        node.destroy_node()


def status(state: str):
    return conversions.diagnostic_status(DRIVER, 0, state, {names.DRIVER_KEY_STATE: state})


def joints():
    return conversions.joint_state(Time(), [0.785, 2.356])


def test_the_last_status_of_a_driver_killed_and_started_again_no_longer_makes_it_busy(rig):
    rig._on_joints(joints())
    rig._on_status(status(names.STATE_MOVING))
    with pytest.raises(RefusedError, match=r'is busy \(moving\)'):
        rig.check_free()
    # killed mid-move (no joint states for longer than the node's silence limit), then started
    # again: its joint states are back before its latched status has arrived
    rig.d.js_time -= rig._silence() + 0.5
    rig._on_joints(joints())
    rig.check_free()   # the predecessor's 'moving' says nothing about the new driver
    rig._on_status(status(names.STATE_MOVING))   # the new driver's own word counts
    with pytest.raises(RefusedError, match=r'is busy \(moving\)'):
        rig.check_free()


def test_joint_states_without_a_gap_keep_a_busy_status_busy(rig):
    rig._on_status(status(names.STATE_HOMING))
    for _ in range(3):   # the first joint state ever, then a steady stream
        rig._on_joints(joints())
    with pytest.raises(RefusedError, match=r'is busy \(homing\)'):
        rig.check_free()
