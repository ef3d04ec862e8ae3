"""Recovering from an index slip never leaves the robot calibrated and wrong.

A homing that slipped one index is evidence about the geometry: the robot is zeroed one index
period (5.625 deg) from the index ``home_position`` refers to. Writing the record alone (the
README's ``calibration_switch_to_index '[]'`` before recalibrating) must not make the driver
forget it: the recovery ends corrected, or uncalibrated on the nominal geometry and saying so.

First the pure rule (``index_slip.record_write``), then one DriverNode in this process on the
simulated motors of the slip profiles (conftest.make_driver; the loop ticked by hand).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus

from fivebar_driver.control import index_slip
from fivebar_driver.control.controller import HOMING, IDLE, UNHOMED, Controller, Limits
from fivebar_driver.nodes import calibration_wiring
from fivebar_driver.sim.motors import SimulatedMotorBackend
from fivebar_driver.sim.profiles import load_profile
from fivebar_interfaces_py.contract import names
from fivebar_interfaces_py.model import kinematics

P = 2 * math.pi / 64
STEP = 2 * math.pi / 2 ** 22
JOINTS = names.JOINT_NAMES


# -- the rule ------------------------------------------------------------------------------

def test_the_rule_for_a_record_written_alone():
    d0, d1 = np.array([0.02, 0.05]), np.array([0.02 - 0.035 + P, 0.05])
    standing = index_slip.index_slip(d0, d1, P)
    assert standing.periods.tolist() == [1, 0]
    keep = index_slip.KEEP, ''
    # nothing stands: any record is written as given
    assert index_slip.record_write(None, [], d1, P, JOINTS) == keep
    assert index_slip.record_write(index_slip.index_slip(d0, d0, P), [], d0, P, JOINTS) == keep
    # cleared while a slip stands: the calibration is dropped, and the line says why
    action, why = index_slip.record_write(standing, [], d1, P, JOINTS)
    assert action == index_slip.DROP
    assert 'motor_1 homed 1 index later' in why and 'uncalibrated' in why
    assert index_slip.record_write(standing, None, d1, P, JOINTS)[0] == index_slip.DROP
    # re-recorded on the slipped homing's own index reference (switch_to_home_index): the
    # same slip, nothing forgotten
    assert index_slip.record_write(standing, d1 - standing.periods * P, d1, P,
                                   JOINTS) == keep
    # a record under which the slipped homing would look true: refused
    action, why = index_slip.record_write(standing, d1, d1, P, JOINTS)
    assert action == index_slip.REFUSE and 'comes with the geometry' in why


# -- the driver ----------------------------------------------------------------------------

def day_record() -> list[float]:
    """d0: what a homing of the calibration-day profile measured (its own motors)."""
    backend = SimulatedMotorBackend(load_profile('slip_day'), 0.001, 11)
    backend.configure(backend.config)
    backend.activate()
    c = Controller(backend, backend.profile.truth, Limits(), P)
    assert c.start_homing() is None
    for _ in range(10000):
        if any(kind == 'homed' for kind, _ in c.update(0.01)):
            return c.switch_to_index.tolist()
    raise AssertionError('homing did not finish')


@pytest.fixture(scope='module')
def d0():
    return day_record()


def calibrated_driver(make_driver, d0, policy):
    """A driver of the slipped robot, on a perfect calibration made on the day before."""
    truth = load_profile('slip_plus_one').truth
    return make_driver(sim_profile='slip_plus_one', index_slip_policy=policy,
                       home_position=truth.home.tolist(),
                       link_lengths=truth.link_lengths.tolist(), calibration_id='cal-1',
                       calibration_switch_to_index=d0,
                       calibrated_region=[-0.03, 0.03, 0.08, 0.15])


def home(node):
    assert node.controller.start_homing() is None
    for _ in range(20000):
        node._tick()
        if node.controller.state != HOMING:
            return
    raise AssertionError('homing did not finish')


def set_(node, **values):
    # typed as the driver declares them (an empty list would be a byte array)
    return node.set_parameters_atomically(calibration_wiring.parameters(values))


def error_m(node) -> float:
    """|corrected_pose - the true end point| (m)."""
    c = node.controller
    truth = node.backend.profile.truth
    believed = kinematics.forward(c.believed(), c.model).values
    return float(np.linalg.norm(believed - kinematics.forward(c.backend.true_angles(),
                                                              truth).values))


def honest(node) -> None:
    """Calibrated and within a few µm of the truth, or uncalibrated on nominal values and
    saying so; never calibrated and wrong."""
    status = node.calibration.status_values()
    if status[names.DRIVER_KEY_CALIBRATION_ID]:
        assert error_m(node) < 1e-5, (status, error_m(node))
        return
    assert node.value(names.P_HOME_POSITION) == list(node.bounds.nominal_home)
    assert node.value(names.P_LINK_LENGTHS) == list(node.bounds.nominal_lengths)
    assert status[names.DRIVER_KEY_IN_CALIBRATED_REGION] == names.FLAG_UNKNOWN
    assert node.calibration.dropped


def test_the_readme_recovery_under_refuse_ends_uncalibrated_not_6_mm_off(make_driver, d0):
    node = calibrated_driver(make_driver, d0, names.SLIP_REFUSE)
    home(node)
    c = node.controller
    assert c.state == UNHOMED and c.slip_refused and c.slip.periods.tolist() == [1, 0]
    result = set_(node, calibration_switch_to_index=[])
    assert result.successful, result.reason
    honest(node)
    assert node.value(names.P_CALIBRATION_ID) == ''
    assert node.value(names.P_CALIBRATED_REGION) == []
    # saying so: the status message and level, until a geometry write
    home(node)
    assert c.state == IDLE
    honest(node)
    node.publish_status()
    assert 'uncalibrated: calibration dropped' in node._last_status[1]
    assert node._last_status[0] == DiagnosticStatus.WARN
    # a calibration made on this homing (geometry with its record) ends it
    true_home = c.backend.true_angles() - c.reading.counts * c.step
    lengths = node.backend.profile.truth.link_lengths.tolist()
    result = set_(node, home_position=true_home.tolist(), link_lengths=lengths,
                  calibration_id='cal-2',
                  calibration_switch_to_index=c.switch_to_index.tolist())
    assert result.successful, result.reason
    assert not node.calibration.dropped
    honest(node)


def test_clearing_the_record_of_a_corrected_slip_drops_the_calibration(make_driver, d0):
    node = calibrated_driver(make_driver, d0, names.SLIP_CORRECT)
    home(node)
    c = node.controller
    assert c.state == IDLE and c.slip.periods.tolist() == [1, 0]
    honest(node)                                        # corrected: true
    assert set_(node, calibration_switch_to_index=[]).successful
    honest(node)                                        # then uncalibrated, not 6.8 mm off
    assert node.value(names.P_CALIBRATION_ID) == ''
    home(node)
    honest(node)


def test_a_record_that_would_hide_the_slip_is_refused_a_re_recorded_one_kept(make_driver, d0):
    node = calibrated_driver(make_driver, d0, names.SLIP_CORRECT)
    home(node)
    c = node.controller
    before = {n: node.value(n) for n in (names.P_HOME_POSITION,
                                         names.P_CALIBRATION_SWITCH_TO_INDEX)}
    result = set_(node, calibration_switch_to_index=c.switch_to_index.tolist())
    assert not result.successful
    assert result.reason.startswith('calibration_switch_to_index: motor_1 homed 1 index later')
    assert {n: node.value(n) for n in before} == before
    honest(node)
    # re-anchored on the drifted switch (the status's switch_to_home_index): still corrected
    home_index = node.calibration.status_values()[names.DRIVER_KEY_SWITCH_TO_HOME_INDEX]
    assert set_(node, calibration_switch_to_index=home_index).successful
    assert node.value(names.P_CALIBRATION_ID) == 'cal-1'
    honest(node)
    home(node)
    assert c.slip.periods.tolist() == [1, 0] and c.state == IDLE   # corrected as before
    honest(node)
