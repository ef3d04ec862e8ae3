"""The ROS adapters' judgement of the driver and sensor from what they received, in-process: the
link, robot and sensor ports on a node of its own with no peers, its callbacks fed messages
directly."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rosutil import ros_context
from std_srvs.srv import Trigger

from fivebar_calibration.rig.ports import Waits
from fivebar_calibration.ros.rig import ros_rig
from fivebar_calibration.states import RefusedError, RunError
from fivebar_interfaces_py.contract import conversions, names

DRIVER = '/' + names.DRIVER_NODE


@pytest.fixture
def rig():
    with ros_context() as ctx:
        node = rclpy.create_node('ros_link_test', context=ctx)
        r = ros_rig(node, DRIVER, '/' + names.INTERFEROMETER_NODE)
        yield r   # pytest resumes here after the test, failed or not
        r.shutdown()
        node.destroy_node()


def status(state: str):
    return conversions.diagnostic_status(DRIVER, 0, state, {names.DRIVER_KEY_STATE: state})


def joints():
    return conversions.joint_state(Time(), [0.785, 2.356])


def await_waiter(rig) -> bool:
    """Block (up to 5 s) until the run's thread waits for joint states; whether it does."""
    deadline = time.monotonic() + 5.0
    with rig.link.d.cond:   # the waiter does not notify: look at each of its 0.1 s steps
        while rig.link.d.joint_waiters == 0 and time.monotonic() < deadline:
            rig.link.d.cond.wait(0.01)
        return rig.link.d.joint_waiters > 0


def killed(rig) -> None:
    """The driver's joint states stop: as if the last one came longer ago than the limit."""
    rig.link.d.js_time -= rig.link.silence() + 0.5


def test_the_last_status_of_a_driver_killed_and_started_again_no_longer_makes_it_busy(rig):
    rig.link._on_joints(joints())
    rig.link._on_status(status(names.STATE_MOVING))
    with pytest.raises(RefusedError, match=r'is busy \(moving\)'):
        rig.robot._check_free()
    # killed mid-move (no joint states for longer than the node's silence limit), then started
    # again: its joint states are back before its latched status has arrived
    killed(rig)
    rig.link._on_joints(joints())
    rig.robot._check_free()   # the predecessor's 'moving' says nothing about the new driver
    rig.link._on_status(status(names.STATE_MOVING))   # the new driver's own word counts
    with pytest.raises(RefusedError, match=r'is busy \(moving\)'):
        rig.robot._check_free()


def test_joint_states_without_a_gap_keep_a_busy_status_busy(rig):
    rig.link._on_status(status(names.STATE_HOMING))
    for _ in range(3):   # the first joint state ever, then a steady stream
        rig.link._on_joints(joints())
    with pytest.raises(RefusedError, match=r'is busy \(homing\)'):
        rig.robot._check_free()


def test_a_start_waits_for_a_silent_drivers_joint_states_then_disregards_its_old_status(rig):
    rig.link.waits = Waits(discovery=10.0)
    rig.link._on_joints(joints())
    rig.link._on_status(status(names.STATE_MOVING))
    killed(rig)   # and started again, but nothing of the new driver has arrived yet

    def new_driver_heard() -> None:   # its first joint state, once check_free waits for it
        if await_waiter(rig):
            rig.link._on_joints(joints())
    feeder = threading.Thread(target=new_driver_heard)
    feeder.start()
    try:
        rig.robot._check_free()   # not 'busy (moving)': that was the killed driver's status
    finally:
        feeder.join()


def test_a_driver_that_stays_silent_is_refused_with_the_reason(rig):
    rig.link.waits = Waits(discovery=0.3)
    rig.link._on_joints(joints())
    rig.link._on_status(status(names.STATE_MOVING))
    killed(rig)
    with pytest.raises(RefusedError, match=r'^no joint_states from /fivebar_driver within 0\.3 s '
                                           r'\(is the driver running\?\)$'):
        rig.robot._check_free()


# -- a move to where the robot already rests ----------------------------------------------------

def counted(accepted: int, refused: int, last: str = ''):
    """An idle driver's status with its command counters."""
    return conversions.diagnostic_status(DRIVER, 0, names.STATE_IDLE, {
        names.DRIVER_KEY_STATE: names.STATE_IDLE, names.DRIVER_KEY_ACCEPTED: accepted,
        names.DRIVER_KEY_REFUSED: refused, names.DRIVER_KEY_LAST_COMMAND: last})


def when_judged(rig, status) -> threading.Thread:
    """A thread that, once the run's thread waits for joint states, feeds the next cycle's
    joint state (the robot where it was), lets the run's thread judge it, then feeds
    ``status``."""
    judged = threading.Event()
    seen = rig.link.d.js_seq + 1   # the next cycle's
    check = rig.link.faults   # the first thing every judgement of the wait does

    def faults(label: str) -> None:
        if rig.link.d.js_seq >= seen:   # under the lock, as the judgement that follows
            judged.set()
        check(label)
    rig.link.faults = faults

    def run() -> None:
        await_waiter(rig)
        rig.link._on_joints(joints())
        judged.wait(5.0)
        rig.link._on_status(status)
    t = threading.Thread(target=run)
    t.start()
    return t


@pytest.mark.parametrize('refused', [True, False])
def test_a_move_to_where_the_robot_rests_is_judged_on_the_drivers_status(rig, refused):
    """The driver's status of a command follows the next cycle's joint states: at the target
    already, that joint state proves nothing, and a refusal behind it is not missed."""
    rig.link.waits = Waits(discovery=10.0)
    rig.robot._take_command_channels()
    here = np.array(joints().position)
    rig.link._on_joints(joints())
    rig.link._on_status(counted(4, 1))
    last = 'refused: joint_command: drive fault' if refused else 'accepted: joint_command'
    feeder = when_judged(rig, counted(4 + (not refused), 1 + refused, last))
    try:
        if refused:
            with pytest.raises(RunError, match='driver refused the move to point 3: refused: '):
                rig.robot.move(here, None, here, 1e-6, time.monotonic() + 5.0, 'point 3')
        else:
            assert np.array_equal(rig.robot.move(here, None, here, 1e-6, time.monotonic() + 5.0,
                                           'point 3'), here)
    finally:
        feeder.join()


# -- zeroing -------------------------------------------------------------------------------------

def diagnostics(epoch: int) -> DiagnosticArray:
    """The interferometer's diagnostics, measuring, at zero_epoch ``epoch``."""
    return DiagnosticArray(status=[conversions.diagnostic_status(
        '/' + names.INTERFEROMETER_NODE, 0, 'measuring',
        {names.DIAG_BEAM: names.BEAM_OK, names.DIAG_ZERO_EPOCH: epoch})])


def test_a_zero_waits_for_the_epoch_its_answer_names_not_for_diagnostics_sent_before_it(rig):
    """Seen once in the suite (calibrate --once on a loaded machine): the run had no
    diagnostics yet when it zeroed, took the periodic ones sent just before the zero (epoch 0)
    as the zero's, then stopped on the zero's own (epoch 1) as a re-zero by someone else."""
    def new_epoch_heard() -> None:
        if await_waiter(rig):
            rig.link._on_diagnostics(diagnostics(1))
    feeder = threading.Thread(target=new_epoch_heard)

    def call(client, request, timeout, what, **kw):   # the interferometer's ~/zero
        rig.link._on_diagnostics(diagnostics(0))   # sent before the zero, received with its answer
        feeder.start()
        return Trigger.Response(success=True, message='zeroed: zero_epoch 1')
    rig.link.call = call
    try:
        assert rig.sensor.zero() == '1'
    finally:
        feeder.join()
