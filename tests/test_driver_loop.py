"""The driver's control cycle in this process (conftest.make_driver, nothing spun): what one
``_tick`` publishes and with which stamp."""

from __future__ import annotations

import numpy as np

from fivebar_interfaces_py.contract import conversions, names


def _homed(node, limit: int = 1000) -> None:
    assert node.controller.start_homing() is None
    for _ in range(limit):
        node._tick()
        if node.controller.state == names.STATE_IDLE:
            return
    raise AssertionError(f'not homed after {limit} cycles: {node.controller.state}')


def test_a_cycle_is_stamped_when_it_began_not_after_its_work(make_driver):
    # ros2_control's convention: a cycle's messages carry its loop time, taken before the
    # drives are read; a stamp taken after the cycle's work would be later by that work (a new
    # move's plan and checks) than the cycles around it, and samples timed from the arrival
    # would wait a cycle more
    node = make_driver(**{names.P_TIME_SCALE: 1000.0})
    _homed(node)
    sent: dict[str, list] = {'joints': [], 'truth': []}
    node.pub_joints.publish = lambda msg: sent['joints'].append(
        conversions.stamp_to_sec(msg.header.stamp))
    truth = node.simulation._publish   # the simulation side's callback (driver_node.publish_truth)
    node.simulation._publish = lambda stamp, xy: (
        sent['truth'].append(conversions.stamp_to_sec(stamp)), truth(stamp, xy))
    update, began = node.controller.update, []

    def timed_update(period):
        began.append(node.get_clock().now().nanoseconds * 1e-9)
        return update(period)
    node.controller.update = timed_update
    target = node.controller.believed() + np.array([0.01, -0.01])
    node._on_joint_command(conversions.joint_state(node.get_clock().now().to_msg(), target))
    for _ in range(3):   # the move's cycle, then cycles at rest
        node._tick()
    assert node.controller.state == names.STATE_IDLE
    assert len(sent['joints']) == len(began) == 3
    for stamp, work in zip(sent['joints'], began, strict=True):
        assert stamp <= work, 'a cycle stamped after its work had begun'
    assert sent['truth'] == sent['joints']
