"""Index slip against the calibration record (issue 10), in-process: the pure rule, then the
controller homing the simulated motors of the slip profiles, and the CiA 402 methods' frame.

The record d0 is what a homing on the calibration-day profile measured; the model the
controller believes is the profile's true robot (a perfect calibration), so after homing the
believed joint angles must equal the plant's true ones: exactly what a slip breaks.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fivebar_driver.control import index_slip, motor
from fivebar_driver.control.controller import IDLE, UNHOMED, Controller, Limits
from fivebar_driver.sim.motors import SimulatedMotorBackend
from fivebar_driver.sim.profiles import load_profile
from fivebar_interfaces_py.contract import names
from fivebar_interfaces_py.model import kinematics

P = 2 * math.pi / 64
STEP = 2 * math.pi / 2 ** 22
SIGMA = 0.001     # rad, the driver's default home_switch_sigma


def rig(profile: str, seed: int = 0, sigma: float = SIGMA, record=None,
        policy: str = names.SLIP_CORRECT, refuse_risk: bool = True) -> Controller:
    backend = SimulatedMotorBackend(load_profile(profile), sigma, seed)
    backend.configure(backend.config)
    backend.activate()
    c = Controller(backend, backend.profile.truth, Limits(refuse_index_risk=refuse_risk), P)
    c.slip_policy = policy
    c.set_switch_record(record)
    return c


def home(c: Controller):
    assert c.start_homing() is None
    for _ in range(10000):
        for kind, result in c.update(0.01):
            if kind == 'homed':
                return result
    raise AssertionError('homing did not finish')


def believed_error(c: Controller) -> np.ndarray:
    """Believed minus true joint angles, rad."""
    return c.believed() - c.backend.true_angles()


# -- the rule ------------------------------------------------------------------------------

@pytest.mark.parametrize('d0, d1, n, drift', [
    (0.02, 0.02 - 0.005, 0, -0.005),           # small drift later: same index, drift = -delta
    (0.02, 0.02 - 0.035 + P, 1, -0.035),       # edge moved past the index: one index later
    (P - 0.02, P - 0.02 + 0.035 - P, -1, 0.035),  # edge moved back past one: one earlier
    (P / 2, P / 2 + 0.04, 0, 0.04),            # mid-period: a 0.04 rad drift is no slip
])
def test_the_slip_and_the_drift_from_d0_and_d1(d0, d1, n, drift):
    s = index_slip.index_slip([d0, P / 2], [d1, P / 2], P)
    assert s.periods.tolist() == [n, 0] and s.checked.all()
    assert s.drift == pytest.approx([drift, 0.0], abs=1e-12)
    assert s.shift(P).tolist() == pytest.approx([n * P, 0.0])
    assert s.shift(P, -1.0).tolist() == pytest.approx([-n * P, 0.0])


def test_wrap_is_half_open_and_no_record_or_no_measurement_is_no_check():
    assert index_slip.wrap([P / 2, -P / 2, 0.6 * P, -0.6 * P], P) == pytest.approx(
        [P / 2, P / 2, -0.4 * P, 0.4 * P])
    for record in (None, []):
        s = index_slip.index_slip(record, [0.01, 0.09], P)
        assert not s.any and not s.checked.any() and np.isnan(s.drift).all()
    s = index_slip.index_slip([0.02, 0.02], [math.nan, 0.02 - 0.035 + P], P)
    assert s.checked.tolist() == [False, True] and s.periods.tolist() == [0, 1]


def test_a_drift_over_half_a_period_is_read_as_a_smaller_one_the_other_way():
    # mid-period switch drifting 0.06 rad later (> P/2): it slipped, but d1 - d0 looks like a
    # 0.038 rad drift the other way on the same index. No rule can tell (README).
    d0 = P / 2
    d1 = d0 - 0.06 + P
    s = index_slip.index_slip([d0, d0], [d1, d0], P)
    assert s.periods[0] == 0 and s.drift[0] == pytest.approx(P - 0.06)


# -- the simulated rig ---------------------------------------------------------------------

def calibration_record(day: str) -> np.ndarray:
    c = rig(day, seed=11)
    assert home(c).success
    assert np.all(np.abs(believed_error(c)) <= STEP)   # the day itself is true
    return c.switch_to_index.copy()


@pytest.mark.parametrize('day, later, n', [('slip_day', 'slip_plus_one', [1, 0]),
                                           ('slip_day_minus', 'slip_minus_one', [0, -1])])
def test_slip_is_detected_and_corrected_so_the_joint_angles_stay_true(day, later, n):
    d0 = calibration_record(day)
    # the old behaviour (no record): one index off, millimetres at the end point
    old = rig(later, seed=12)
    assert home(old).success and old.slip.periods.tolist() == [0, 0]
    assert believed_error(old) == pytest.approx(-np.array(n) * P, abs=STEP)
    truth = old.backend.profile.truth
    off = kinematics.forward(old.believed(), truth).values - \
        kinematics.forward(old.backend.true_angles(), truth).values
    assert np.linalg.norm(off) > 1e-3

    c = rig(later, seed=12, record=d0)
    result = home(c)
    assert result.success and c.state == IDLE, result.message
    assert c.slip.periods.tolist() == n
    assert 'index slip corrected' in result.message
    assert ('later' if sum(n) > 0 else 'earlier') in result.message
    assert np.all(np.abs(believed_error(c)) <= STEP)
    assert c.slip.drift[np.flatnonzero(n)[0]] == pytest.approx(-0.035 * sum(n), abs=6 * SIGMA)
    # and it moves true: a move lands where it was sent
    target = c.believed() + np.array([0.05, -0.04])
    assert c.move_joints(target) is None
    while c.state != IDLE:
        c.update(0.01)
    assert np.all(np.abs(c.backend.true_angles() - target) <= STEP)


@pytest.mark.parametrize('day, later', [('slip_day', 'slip_plus_one'),
                                        ('slip_day_minus', 'slip_minus_one')])
def test_refuse_policy_fails_the_homing_and_refuses_motion(day, later):
    d0 = calibration_record(day)
    c = rig(later, seed=13, record=d0, policy=names.SLIP_REFUSE)
    result = home(c)
    assert not result.success and c.state == UNHOMED
    assert result.message.startswith('index slip: ')
    assert 'index_slip_policy refuse' in result.message
    assert c.slip.any and c.home_shift.tolist() == [0.0, 0.0]
    assert 'not homed' in c.move_joints(c.believed() + 0.01)
    # a new calibration record made on this homing's index lets it move without re-homing
    assert c.set_switch_record(c.switch_to_index).startswith('homed: no index slip')
    assert c.state == IDLE and not c.slip.any


@pytest.mark.parametrize('profile', ['paper_simulation', 'slip_day', 'slip_day_minus'])
def test_never_a_slip_on_200_seeded_homings_of_a_healthy_profile(profile):
    d0 = calibration_record(profile)
    slips, risks = 0, 0
    for seed in range(200):
        c = rig(profile, seed=1000 + seed, record=d0)
        result = home(c)
        assert result.success, result.message
        slips += c.slip.any
        risks += c.index_risk
        assert np.all(np.abs(believed_error(c)) <= STEP)
    assert slips == 0 and risks == 0


def test_a_creeping_switch_slips_within_ten_homings():
    c = rig('drifting_switch', seed=5, refuse_risk=False)
    assert home(c).success
    c.set_switch_record(c.switch_to_index)
    first = None
    for k in range(1, 11):
        away = c.believed() - np.array([0.2, 0.0])
        assert c.move_joints(away) is None
        while c.state != IDLE:
            c.update(0.01)
        assert home(c).success
        if c.slip.any and first is None:
            first = k
        if k <= 9:   # drift since the record 0.005 k rad < P/2: corrected every time
            assert np.all(np.abs(believed_error(c)) <= STEP), k
    assert first is not None and 7 <= first <= 9, first
    # homing 10: 0.05 rad of drift > P/2 looks like 0.048 rad the other way, on the same index
    # (the limit of the rule): the slip is missed, one index off
    assert c.slip.periods.tolist() == [0, 0]
    assert believed_error(c) == pytest.approx([-P, 0.0], abs=STEP)


@pytest.mark.parametrize('method', [3, 4, 5, 6])
def test_cia402_methods_slip_with_the_sign_of_their_homing_direction(method):
    """The CiA 402 drives report d in the frame of their method (sim_cia402.DriveHoming): the
    correction direction * n * P keeps the home true for methods ending below the edge too."""
    from fivebar_driver.hardware.cia402 import protocol as p402
    from fivebar_driver.sim.cia402_drive import DriveHoming
    m = p402.HOMING_METHODS[method]
    encoder = motor.with_index_at(motor.EncoderSpec(), 0.7)
    edge = 0.7 - m.side * 0.02           # 0.02 rad before the index, in the homing direction

    def homing(drift: float) -> DriveHoming:
        h = DriveHoming(m, 0.7 - m.side * 0.3, motor.HomeSwitch(edge + m.side * drift, 0.0),
                        encoder, (0.5, 0.5), np.random.default_rng(0))
        while not h.done:
            h.step(0.01)
        return h

    day, later = homing(0.0), homing(0.035)
    s = index_slip.index_slip([day.seq.switch_to_index], [later.seq.switch_to_index], P)
    assert s.periods.tolist() == [1]
    assert later.index_angle - day.index_angle == pytest.approx(s.shift(P, m.side)[0])
