"""The lease on an adopted calibration (issue 10): the pure state machine with the time passed in,
then one driver process over DDS: a leased set not confirmed is put back, a confirmed one stays.
"""

from __future__ import annotations

import math

import pytest

from fivebar_driver.control import calibration_record
from fivebar_driver.control.lease import CalibrationLease
from fivebar_interfaces_py.contract import names

BEFORE = {names.P_HOME_POSITION: [0.785, 2.356], names.P_CALIBRATION_ID: 'a1'}


def test_confirm_within_the_lease_keeps_it():
    lease = CalibrationLease()
    lease.start(BEFORE, now=100.0, duration=5.0)
    assert lease.pending and lease.text(101.2) == 'pending: 4 s left'
    assert lease.due(104.9) is None
    ok, text = lease.confirm(104.9)
    assert ok and 'confirmed' in text
    assert lease.due(1e9) is None and lease.text(1e9) == names.LEASE_CONFIRMED
    ok, text = lease.confirm(106.0)
    assert not ok and text == 'no calibration lease pending: nothing to confirm'


def test_expiry_hands_back_the_values_from_before_and_confirm_is_then_refused():
    lease = CalibrationLease()
    lease.start(BEFORE, now=0.0, duration=2.0)
    assert lease.due(1.999) is None
    assert lease.due(2.0) == BEFORE
    ok, text = lease.confirm(2.5)          # too late, not yet put back
    assert not ok and 'run out' in text
    lease.reverted()
    assert lease.text(3.0) == names.LEASE_EXPIRED and lease.due(10.0) is None
    ok, text = lease.confirm(3.0)
    assert not ok and 'expired and was reverted' in text


def test_a_second_leased_write_restarts_the_clock_but_returns_to_the_first_values():
    lease = CalibrationLease()
    lease.start(BEFORE, now=0.0, duration=2.0)
    lease.start({names.P_HOME_POSITION: [0.7, 2.44]}, now=1.5, duration=2.0)
    assert lease.due(3.0) is None and lease.due(3.5) == BEFORE


def test_no_lease_is_permanent_and_a_plain_write_supersedes_a_pending_one():
    lease = CalibrationLease()
    assert not lease.supersede() and lease.text(0.0) == names.LEASE_NONE
    assert lease.due(1e9) is None
    ok, text = lease.confirm(0.0)
    assert not ok and 'nothing to confirm' in text
    lease.start(BEFORE, now=0.0, duration=2.0)
    assert lease.supersede() and lease.due(1e9) is None and lease.text(5.0) == names.LEASE_NONE
    with pytest.raises(ValueError):
        lease.start(BEFORE, 0.0, 0.0)
    with pytest.raises(ValueError):
        lease.start(BEFORE, 0.0, math.inf)


def test_which_sets_start_a_lease():
    geometry = {names.P_HOME_POSITION: [0.7, 2.44]}
    assert calibration_record.lease_duration({**geometry, names.P_CALIBRATION_LEASE: 3.0}) == 3.0
    assert calibration_record.lease_duration(geometry) == 0.0
    assert calibration_record.lease_duration({names.P_CALIBRATION_LEASE: 3.0}) == 0.0
    assert calibration_record.lease_duration({**geometry, names.P_CALIBRATION_LEASE: 0.0}) == 0.0


# -- one driver over DDS ---------------------------------------------------------------------

@pytest.mark.ros
def test_an_unconfirmed_lease_reverts_through_the_parameter_service_and_a_confirmed_one_stays(
        spawn, ros):
    from std_srvs.srv import Trigger
    from test_driver_ros import Rig, driver_args, get_params

    spawn('fivebar_driver', 'driver', *driver_args('-p', 'robot_id:=r1'))
    rig = Rig(ros)
    rig.wait_status(lambda v: v.get('calibration_lease') == 'none', 'driver status')
    node = rig.driver
    leased = [names.P_HOME_POSITION, names.P_CALIBRATION_ID, names.P_CALIBRATION_SWITCH_TO_INDEX,
              names.P_CALIBRATION_LEASE]
    before = get_params(ros, node, *leased)
    adopt = {names.P_HOME_POSITION: [0.70, 2.44], names.P_CALIBRATION_ID: 'c-1',
             names.P_CALIBRATION_DATE: '2025-01-31T12:00:00Z',
             names.P_CALIBRATION_ROBOT_ID: 'r1',
             names.P_CALIBRATION_SWITCH_TO_INDEX: [0.049, 0.049],
             names.P_CALIBRATED_REGION: [-0.025, 0.025, 0.09, 0.14],
             names.P_CALIBRATION_LEASE: 1.0}
    r, = ros.set_parameters(node, adopt, atomic=True)
    assert r.successful, r.reason
    v = rig.wait_status(lambda v: v['calibration_id'] == 'c-1', 'leased calibration in status')
    assert v['calibration_lease'].startswith('pending: ')
    # no confirm: the driver puts every leased parameter back by itself
    rig.wait_status(lambda v: v['calibration_lease'] == names.LEASE_EXPIRED, 'lease expiry')
    assert get_params(ros, node, *leased) == before
    assert rig.values()['calibration_id'] == '' and rig.values()['home_position'] != '0.7,2.44'
    res = ros.call(Trigger, f'{node}/confirm_calibration')
    assert not res.success and 'expired' in res.message

    r, = ros.set_parameters(node, {**adopt, names.P_CALIBRATION_LEASE: 30.0}, atomic=True)
    assert r.successful, r.reason
    res = ros.call(Trigger, f'{node}/confirm_calibration')
    assert res.success, res.message
    v = rig.wait_status(lambda v: v['calibration_lease'] == names.LEASE_CONFIRMED, 'confirmed')
    assert v['calibration_id'] == 'c-1' and v['calibrated_region'] == '-0.025,0.025,0.09,0.14'
    assert get_params(ros, node, names.P_HOME_POSITION) == {names.P_HOME_POSITION: [0.70, 2.44]}
