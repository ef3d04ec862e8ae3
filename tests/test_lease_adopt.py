"""Adoption with a lease, in-process against the fake rig: the calibration's record goes with
the geometry in one set, the node confirms only after a successful verification, and a failed
verification, a cancel or a crash leaves no confirmation (the driver's lease then reverts)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from fake_rig import PERIOD, FakeHoming, FakeRig, refuse
from test_procedure import calibrate, settings

from fivebar_calibration.output import persist
from fivebar_calibration.run import record as run_record
from fivebar_calibration.states import CANCELLED, DONE, FAILED, VERIFYING, BeamBreakError
from fivebar_driver.control import index_slip
from fivebar_interfaces_py.contract import names

NOMINAL_GEOMETRY = FakeRig().geometry
EMPTY_RECORD = FakeRig().record
SWEEP_MOVES, VERIFY = 16, 4   # grid 4 x 4, 4 held-out points (test_procedure.settings)


def moves(rig: FakeRig) -> list[int]:
    return [k for k, e in enumerate(rig.log) if e.startswith('move')]


def test_adoption_writes_the_record_with_the_geometry_and_confirms_after_verifying(tmp_path):
    rig = FakeRig()
    run, result, _ = calibrate(rig, settings(tmp_path))
    assert result['state'] == DONE and result['adopted'], result['message']
    assert rig.lease_log == ['pending', 'confirmed'] and rig.lease is None
    assert rig.log.count('set_geometry') == 1   # one atomic set: geometry, record and lease
    confirm = rig.log.index('confirm')
    assert confirm > moves(rig)[-1] == len(rig.log) - 2   # after the last held-out point
    r = rig.record
    assert r[names.P_CALIBRATION_ID] == result['calibration_id'] != ''
    assert r[names.P_CALIBRATION_DATE] == result['started']
    assert r[names.P_CALIBRATION_ROBOT_ID] == rig.robot_id
    assert r[names.P_CALIBRATION_SWITCH_TO_INDEX] == pytest.approx(rig.switch_history[0])
    # the swept points where the adopted model puts them (tests/test_calibrated_region.py)
    pts = run_record.calibrated_points(run, rig.geometry)
    assert r[names.P_CALIBRATED_REGION] == pytest.approx(
        [pts[:, 0].min(), pts[:, 0].max(), pts[:, 1].min(), pts[:, 1].max()])
    # the automatic lease (the default): twice the verification's need, at least 60 s
    need = run_record.verification_need(run)
    assert need is not None and need > 0
    lease = max(2.0 * need, 60.0)
    assert r[names.P_CALIBRATION_LEASE] == pytest.approx(lease)
    assert result['lease'] == {'requested_s': pytest.approx(lease), 'confirmed': True}


def test_the_automatic_lease_covers_a_long_verification_a_fixed_short_one_is_refused(tmp_path):
    # held-out points of 20 s each (a slow sensor chain) need longer than a fixed 120 s lease
    long_verify = dict(verify_points=36, sensor_latency=20.0)
    run, result, _ = calibrate(FakeRig(), settings(tmp_path / 'a', **long_verify))
    assert result['state'] == DONE and result['lease']['confirmed'], result['message']
    assert result['lease']['requested_s'] > 120.0
    run, result, _ = calibrate(FakeRig(), settings(tmp_path / 'b', calibration_lease=120.0,
                                                   **long_verify))
    assert not result['success'] and 'calibration_lease 120 s is shorter' in run.answer[1]


def test_calibration_yaml_holds_the_record_but_never_a_lease(tmp_path):
    rig = FakeRig()
    run, result, _ = calibrate(rig, settings(tmp_path))
    params = persist.load_calibration_yaml(run.out_dir / persist.CALIBRATION_FILE,
                                           '/fake_driver')
    for key in (names.P_CALIBRATION_ID, names.P_CALIBRATION_DATE, names.P_CALIBRATION_ROBOT_ID,
                names.P_CALIBRATION_SWITCH_TO_INDEX, names.P_CALIBRATED_REGION):
        assert params[key] == pytest.approx(rig.record[key]), key
    assert names.P_CALIBRATION_LEASE not in params
    assert result['calibration_record'][names.P_CALIBRATION_ID] == result['calibration_id']
    assert result['calibration_id'] in (run.run_dir / persist.REPORT_MD).read_text()
    yaml.safe_load((run.out_dir / persist.CALIBRATION_FILE).read_text())


def test_the_report_gives_each_home_offset_in_counts_and_index_periods(tmp_path):
    rig = FakeRig()
    run, result, _ = calibrate(rig, settings(tmp_path))
    off = result['home_offset']
    cpr, per = 2 ** 22, 2 ** 22 / 64
    assert off['counts_per_revolution'] == cpr and off['counts_per_index_period'] == per
    for j, joint in enumerate(names.JOINT_NAMES):
        rad = rig.geometry[names.P_HOME_POSITION][j] - rig.nominal.home[j]
        o = off[joint]
        assert o['rad'] == pytest.approx(rad, abs=1e-15)
        assert o['counts'] == round(rad * cpr / (2 * math.pi))
        assert o['index_periods'] * per + o['remainder_counts'] == o['counts']
        assert abs(o['remainder_counts']) <= per / 2
    # the paper's -5 deg offset is nearer minus one index period (5.625 deg) than zero
    assert off['motor_1']['index_periods'] == -1
    md = (run.run_dir / persist.REPORT_MD).read_text()
    assert f'{off["motor_1"]["counts"]}' in md and 'index period' in md


def test_a_failed_verification_rolls_back_without_a_confirmation(tmp_path):
    rig = FakeRig()
    rig.on('move', SWEEP_MOVES + VERIFY + 1,
           refuse('interferometer beam interrupted at held-out point 1', BeamBreakError))
    _, result, _ = calibrate(rig, settings(tmp_path))
    assert result['state'] == FAILED and result['rolled_back']
    assert 'confirm' not in rig.log and 'confirmed' not in rig.lease_log
    assert rig.geometry == NOMINAL_GEOMETRY and rig.record == EMPTY_RECORD
    assert rig.lease is None   # the rollback is a write without a lease: permanent


def test_a_cancel_during_verification_rolls_back_without_a_confirmation(tmp_path):
    rig = FakeRig()
    _, result, _ = calibrate(rig, settings(tmp_path),
                             on_state={VERIFYING: lambda r: r.request_cancel()})
    assert result['state'] == CANCELLED and result['rolled_back']
    assert 'confirm' not in rig.log
    assert rig.geometry == NOMINAL_GEOMETRY and rig.record == EMPTY_RECORD


def test_a_crash_during_verification_never_confirms_and_the_lease_reverts(tmp_path):
    class Crash(BaseException):
        """The node's process dying (nothing of the run runs after it)."""

    def crash(_rig):
        raise Crash()
    rig = FakeRig().on('move', SWEEP_MOVES + VERIFY + 1, crash)
    with pytest.raises(Crash):
        calibrate(rig, settings(tmp_path))
    assert rig.geometry != NOMINAL_GEOMETRY and rig.lease is not None
    assert 'confirm' not in rig.log
    rig.expire_lease()
    assert rig.geometry == NOMINAL_GEOMETRY and rig.record == EMPTY_RECORD


def test_adopt_without_verification_confirms_right_after_adoption(tmp_path):
    rig = FakeRig()
    _, result, _ = calibrate(rig, settings(tmp_path, verify=False))
    assert result['state'] == DONE, result['message']
    assert rig.log[rig.log.index('set_geometry') + 1] == 'confirm'
    assert rig.lease_log == ['pending', 'confirmed']


def test_a_lease_that_ran_out_before_the_confirmation_fails_and_rolls_back(tmp_path):
    rig = FakeRig().on('confirm', 0, lambda r: r.expire_lease())
    _, result, _ = calibrate(rig, settings(tmp_path))
    assert result['state'] == FAILED and 'did not confirm' in result['message']
    assert names.P_CAL_LEASE in result['message'] and result['rolled_back']
    assert rig.geometry == NOMINAL_GEOMETRY


def test_a_lease_too_short_for_the_verification_is_refused_before_motion(tmp_path):
    rig = FakeRig()
    run, result, _ = calibrate(rig, settings(tmp_path, calibration_lease=1.0))
    assert result['state'] == FAILED and not run.answer[0]
    assert 'calibration_lease 1 s is shorter' in run.answer[1]
    assert not rig.log


def test_no_lease_and_a_driver_without_one_adopt_permanently_as_before(tmp_path):
    rig = FakeRig()
    _, result, _ = calibrate(rig, settings(tmp_path, calibration_lease=0.0))
    assert result['state'] == DONE and 'confirm' not in rig.log and rig.lease is None
    assert rig.record[names.P_CALIBRATION_ID] == result['calibration_id']
    old = FakeRig(leases=False)
    _, result, _ = calibrate(old, settings(tmp_path))
    assert result['state'] == DONE and result['adopted'], result['message']
    assert 'confirm' not in old.log and old.record == {}


@pytest.mark.parametrize('offset, warned', [(0.015, True), (PERIOD / 2, False)])
def test_a_switch_near_an_index_at_the_calibration_homing_is_warned(tmp_path, offset, warned):
    rig = FakeRig(homing=FakeHoming((offset, PERIOD / 2)))
    _, result, _ = calibrate(rig, settings(tmp_path))
    assert result['state'] == DONE
    assert result['switch_to_index'] == pytest.approx([offset, PERIOD / 2])
    assert any('near an index pulse' in w for w in result['warnings']) == warned
    assert np.isfinite(result['switch_to_index']).all()


def test_a_rollback_gives_back_the_previous_calibrations_record_not_manual(tmp_path):
    rig = FakeRig()
    _, first, _ = calibrate(rig, settings(tmp_path / 'first'))
    assert first['state'] == DONE, first['message']
    kept = {**rig.record, names.P_CALIBRATION_LEASE: 0.0}
    rig.closed = 0   # calibrate() counts one close per run
    geometry = dict(rig.geometry)
    rig.on('move', rig.calls['move'] + SWEEP_MOVES + VERIFY + 1,
           refuse('interferometer beam interrupted at held-out point 1', BeamBreakError))
    _, second, _ = calibrate(rig, settings(tmp_path / 'second'))
    assert second['state'] == FAILED and second['rolled_back'], second['message']
    assert second['calibration_id'] != first['calibration_id']
    # the driver shows the first calibration again, its record whole, permanent (no lease)
    assert rig.record == kept and rig.record[names.P_CALIBRATION_ID] == first['calibration_id']
    assert rig.geometry == geometry and rig.lease is None


def test_a_calibration_made_while_a_slip_is_corrected_records_the_home_index(tmp_path):
    day = (0.02, PERIOD / 2)   # motor 1's switch 0.02 rad before its home index
    rig = FakeRig(homing=FakeHoming(day))
    _, first, _ = calibrate(rig, settings(tmp_path / 'day'))
    assert first['state'] == DONE, first['message']
    assert rig.record[names.P_CALIBRATION_SWITCH_TO_INDEX] == pytest.approx(day, abs=1e-12)
    home = np.array(rig.geometry[names.P_HOME_POSITION])
    # the switch drifts 0.035 rad later, past the index: homing lands one index later
    rig.homing, rig.closed = FakeHoming((day[0] - 0.035, day[1])), 0
    _, second, _ = calibrate(rig, settings(tmp_path / 'slipped'))
    assert second['state'] == DONE, second['message']
    assert list(rig.slip) == [1, 0]
    d1 = rig.switch_history[-1]
    assert d1[0] == pytest.approx(PERIOD - 0.015, abs=1e-12)   # the raw switch-to-index
    d0 = np.array(rig.record[names.P_CALIBRATION_SWITCH_TO_INDEX])
    assert d0 == pytest.approx(d1 - [PERIOD, 0.0], abs=1e-12)   # to home_position's index
    assert second['switch_to_index'] == pytest.approx(d0, abs=1e-12)
    # made in the corrected frame: the same home, not one index period off
    assert np.array(rig.geometry[names.P_HOME_POSITION]) == pytest.approx(home, abs=1e-3)
    # the next homing on the drifted switch: still corrected, the joint angles stay true
    rig.home()
    assert list(rig.slip) == [1, 0]
    assert rig.believed_home() == pytest.approx(rig.true_home(), abs=1e-3)
    # the raw distance as record would have said "no slip": a whole index period off
    assert not index_slip.index_slip(d1, rig.switch_history[-1], PERIOD).any
