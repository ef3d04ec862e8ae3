"""What the lease status and the ``calibration_lease`` parameter say after the lease is over:
the pure state machine, then one DriverNode in this process (conftest.make_driver, nothing
spun; the wiring's clock moved by hand).

A lease describes the adoption it came with. Once a later geometry write replaced those values
(on no lease), the status says ``none``, not the old ``expired: reverted`` or ``confirmed``;
once confirmed, the adoption is permanent and the parameter reads 0 (= permanent).
"""

from __future__ import annotations

import pytest
from std_srvs.srv import Trigger

from fivebar_driver.control.lease import CalibrationLease
from fivebar_driver.nodes import calibration_wiring
from fivebar_interfaces_py.contract import names

BEFORE = {names.P_HOME_POSITION: [0.785, 2.356], names.P_CALIBRATION_ID: ''}


@pytest.mark.parametrize('ending', ['expired', 'confirmed'])
def test_a_later_plain_write_ends_what_the_lease_status_showed(ending):
    lease = CalibrationLease()
    lease.start(BEFORE, now=0.0, duration=2.0)
    if ending == 'expired':
        assert lease.due(3.0) == BEFORE
        lease.reverted()
        assert lease.text(3.0) == names.LEASE_EXPIRED
    else:
        assert lease.confirm(1.0)[0]
        assert lease.text(3.0) == names.LEASE_CONFIRMED
    assert not lease.supersede()          # it ended no pending lease ...
    assert lease.text(4.0) == names.LEASE_NONE   # ... but the old one is no longer shown
    ok, text = lease.confirm(4.0)
    assert not ok and text == 'no calibration lease pending: nothing to confirm'


ADOPT = {names.P_HOME_POSITION: [0.70, 2.44], names.P_CALIBRATION_ID: 'c-1',
         names.P_CALIBRATION_SWITCH_TO_INDEX: [0.049, 0.049], names.P_CALIBRATION_LEASE: 60.0}


def set_(node, values):
    result = node.set_parameters_atomically(calibration_wiring.parameters(values))
    assert result.successful, result.reason


def lease_text(node) -> str:
    return node.calibration.status_values()[names.DRIVER_KEY_CALIBRATION_LEASE]


def confirm(node) -> Trigger.Response:
    return node.calibration._on_confirm(Trigger.Request(), Trigger.Response())


def test_after_confirmation_the_lease_parameter_reads_permanent(make_driver):
    node = make_driver()
    set_(node, ADOPT)
    assert lease_text(node).startswith(names.LEASE_PENDING)
    assert node.value(names.P_CALIBRATION_LEASE) == 60.0
    res = confirm(node)
    assert res.success, res.message
    assert lease_text(node) == names.LEASE_CONFIRMED
    assert node.value(names.P_CALIBRATION_LEASE) == 0.0
    assert node.value(names.P_HOME_POSITION) == [0.70, 2.44]   # nothing else moved
    assert node.value(names.P_CALIBRATION_ID) == 'c-1'
    # a later manual write: no lease shown, none in the parameter
    set_(node, {names.P_HOME_POSITION: [0.71, 2.43]})
    assert lease_text(node) == names.LEASE_NONE
    assert node.value(names.P_CALIBRATION_ID) == names.CALIBRATION_MANUAL


def test_after_an_expiry_a_manual_write_shows_no_lease(make_driver):
    node = make_driver()
    wiring = node.calibration
    set_(node, ADOPT)
    now = wiring.clock()
    wiring.clock = lambda: now + 61.0     # the lease has run out
    wiring._tick()
    assert lease_text(node) == names.LEASE_EXPIRED
    assert node.value(names.P_CALIBRATION_ID) == ''
    set_(node, {names.P_HOME_POSITION: [0.71, 2.43]})
    assert lease_text(node) == names.LEASE_NONE
    assert node.value(names.P_CALIBRATION_ID) == names.CALIBRATION_MANUAL
    # a plain write after a leased one still pending: the lease parameter no longer shows it
    set_(node, ADOPT)
    set_(node, {names.P_HOME_POSITION: [0.72, 2.42]})
    assert lease_text(node) == names.LEASE_NONE
    assert node.value(names.P_CALIBRATION_LEASE) == 0.0
