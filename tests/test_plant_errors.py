"""Errors outside the calibration model (plant_errors): each against a hand-derived
expectation, wired into the simulated drives and interferometer, and off by default."""

import dataclasses

import numpy as np
import pytest

from fivebar_driver.control.controller import IDLE, MOVING, Controller, Limits
from fivebar_driver.hardware.backend import BackendConfig, MotorCommand
from fivebar_driver.sim import plant_errors as pe
from fivebar_driver.sim.interferometer import InterferometerConfig, InterferometerModel
from fivebar_driver.sim.motors import SimulatedMotorBackend
from fivebar_driver.sim.profiles import ProfileError, load_profile, parse_profile
from fivebar_interfaces_py.model import kinematics as k

BASE = load_profile('paper_experiment')
Q = np.array([0.9, 2.3])   # a working point inside the sweep (rad)


def backend(**errors) -> SimulatedMotorBackend:
    """Drives of the paper_experiment robot with only ``errors`` on, active, at rest."""
    b = SimulatedMotorBackend(dataclasses.replace(BASE, unmodelled=pe.Unmodelled(**errors)))
    b.configure(BackendConfig())
    b.activate()
    return b


def go(b: SimulatedMotorBackend, q: np.ndarray, steps: int = 20) -> np.ndarray:
    """Drive the encoders to physical angles q along a straight line; the true end point."""
    start = b.true_angles().copy()
    for s in np.linspace(0.0, 1.0, steps)[1:]:
        b.write(MotorCommand(position=start + (q - start) * s - b._phi_zero))
        b.read(1e-3)
    return b.ground_truth()


def approach(b: SimulatedMotorBackend, q: np.ndarray, side: np.ndarray) -> np.ndarray:
    """True end point at q reached from q + side."""
    go(b, q + side)
    return go(b, q)


def test_backlash_reversal_error_is_b_times_the_jacobian_column():
    b_play = 3e-4
    jac = k.jacobian(Q, BASE.truth)
    for j in range(2):
        side = np.zeros(2)
        side[j] = 0.01
        drives = backend(backlash=(b_play, b_play))
        from_above = approach(drives, Q, side)
        from_below = approach(drives, Q, -side)
        # from below the link lags by -b/2, from above by +b/2: a joint error of b
        expected = b_play * jac[:, j]
        assert np.allclose(from_above - from_below, expected, rtol=1e-3, atol=1e-10)
        assert np.linalg.norm(from_above - from_below) == pytest.approx(
            b_play * np.linalg.norm(jac[:, j]), rel=1e-3)


def test_backlash_lags_by_half_the_play_after_a_move():
    drives = backend(backlash=(2e-4, 4e-4))
    go(drives, Q + 0.01)
    p = approach(drives, Q, np.array([-0.01, -0.01]))   # moving up into Q
    lagging = k.forward(Q - np.array([1e-4, 2e-4]), BASE.truth).values
    assert np.allclose(p, lagging, atol=1e-12)


def test_play_path_is_the_step_by_step_play_operator():
    rng = np.random.default_rng(4)
    motor = np.cumsum(rng.normal(0.0, 1e-4, (400, 2)), axis=0)   # many reversals
    b = np.array([3e-4, 1e-4])
    out, o = np.empty_like(motor), np.array([5e-5, -2e-5])
    vectorised = pe.play_path(o, motor, b)
    for i, m in enumerate(motor):
        o = out[i] = pe.play(o, m, b)
    assert np.array_equal(vectorised, out)
    assert np.all(np.abs(out - motor) <= b / 2 + 1e-18)


def test_eccentricity_is_a_once_per_revolution_sinusoid_of_amplitude_e():
    e, phase, home = 1e-4, 0.7, 0.734212
    reading = home + np.linspace(0.0, 2 * np.pi, 721)
    err = pe.motor_angle(np.stack([reading, reading], -1), np.array([home, home]),
                         np.array([e, e]), np.array([phase, phase]))[:, 0] - reading
    # hand-derived: true - reading = -e (sin(angle + phase) - sin(home + phase)); with the
    # reading for the angle the slip is at most e |angle - reading| <= 2 e^2
    expected = -e * (np.sin(reading + phase) - np.sin(home + phase))
    assert np.allclose(err, expected, rtol=0, atol=2.01 * e * e)
    assert err.max() - err.min() == pytest.approx(2 * e, rel=1e-4)
    assert err[0] == 0.0 and abs(err[-1]) < 1e-15   # zero at the home index, period 2 pi
    spectrum = np.abs(np.fft.rfft(err[:-1]))
    assert np.argmax(spectrum[1:]) + 1 == 1    # one cycle per revolution


def test_eccentricity_moves_the_end_point_along_the_jacobian():
    e, phase = np.array([1e-4, 5e-5]), np.array([2.3, 2.1])
    drives = backend(encoder_eccentricity=tuple(e), encoder_eccentricity_phase=tuple(phase))
    p = go(drives, Q)
    dq = -e * (np.sin(Q + phase) - np.sin(BASE.truth.home + phase))
    ideal = k.forward(Q, BASE.truth).values
    assert np.allclose(p - ideal, k.jacobian(Q, BASE.truth) @ dq, atol=1e-10)
    assert np.linalg.norm(p - ideal) > 1e-6   # several um: the check above means something


def test_pin_clearance_trails_the_motion_by_c():
    c = 5e-6
    drives = backend(pin_clearance=c)
    side = np.array([0.01, -0.01])
    a = approach(drives, Q, -side)            # arriving along +side
    ideal = k.forward(Q, BASE.truth).values
    travel = k.jacobian(Q, BASE.truth) @ side
    assert np.allclose(a - ideal, -c * travel / np.linalg.norm(travel), atol=1e-12)
    b = approach(drives, Q, side)
    assert np.linalg.norm(a - b) == pytest.approx(2 * c, rel=1e-9)


def test_thermal_growth_is_length_alpha_dT_with_its_time_constant():
    alpha, rise, tau = 23e-6, 2.0, 900.0
    drives = backend(thermal_expansion=alpha, temperature_rise=rise, thermal_time_constant=tau)
    p0 = k.forward(Q, BASE.truth).values   # the cold robot's point
    assert np.allclose(go(drives, Q), p0, atol=1e-9)   # still cold after a move of 19 ms
    side = drives.simulation
    side_before = side.end_point().copy()
    drives.read(tau)   # rest for one time constant (after the few ms of the move)
    t = drives._errors.time
    assert t == pytest.approx(tau, abs=0.1)
    s = alpha * rise * (1 - np.exp(-t / tau))
    assert np.allclose(drives.ground_truth(), (1 + s) * p0, rtol=0, atol=1e-13)
    # every length grows by length alpha dT(t)
    g = pe.grown(BASE.truth, float(pe.thermal_strain(t, drives.profile.unmodelled)))
    assert g.l21 - BASE.truth.l21 == pytest.approx(BASE.truth.l21 * s, rel=1e-9)
    assert g.e - BASE.truth.e == pytest.approx(BASE.truth.e * s, rel=1e-9)
    # the published truth follows the growth at rest
    assert np.array_equal(side.end_point(), drives.ground_truth())
    assert np.linalg.norm(side.end_point() - side_before) == pytest.approx(
        s * np.linalg.norm(p0), rel=1e-4)   # before: after the 19 ms move, not quite cold
    drives.read(100 * tau)
    assert np.allclose(drives.ground_truth(), (1 + alpha * rise) * p0, atol=1e-13)


def test_cosine_error_scales_each_beam_and_drift_integrates_since_zero():
    a = (1e-2, 2e-2)
    v = np.array([1e-9, -2e-9])
    m = InterferometerModel(InterferometerConfig(), errors=pe.SensorErrors(tuple(v), a))
    zero = np.array([0.0, 0.116])
    m.zero(zero, t=10.0)
    d = np.array([0.02, -0.015])
    assert np.allclose(m.read(zero + d, t=10.0), d * np.cos(a), atol=1e-18)
    assert np.allclose(m.read(zero + d, t=310.0), d * np.cos(a) + v * 300.0, atol=1e-18)
    m.zero(zero + d, t=400.0)   # re-zeroing starts the drift again
    assert np.allclose(m.read(zero + d, t=400.0), 0.0, atol=1e-18)
    assert np.allclose(m.read(zero, t=450.0), -d * np.cos(a) + v * 50.0, atol=1e-18)


def test_cosine_error_is_not_the_frame_rotation():
    zero, d = np.zeros(2), np.array([0.01, 0.0])
    rotated = InterferometerModel(InterferometerConfig(rotation=0.01))
    cosine = InterferometerModel(InterferometerConfig(), errors=pe.SensorErrors((0, 0),
                                                                                (0.01, 0.01)))
    rotated.zero(zero)
    cosine.zero(zero)
    assert abs(rotated.read(d)[1]) > 1e-5       # a rotation leaks x into y
    assert cosine.read(d)[1] == 0.0             # a cosine error only shortens x


def test_all_off_leaves_the_plant_exactly_as_before():
    plain = SimulatedMotorBackend(BASE)
    off = SimulatedMotorBackend(parse_profile({**_yaml(BASE), 'unmodelled': {}}))
    results = []
    for b in (plain, off):
        b.configure(BackendConfig())
        b.activate()
        assert b._errors is None and b.truth_epoch == 0
        results.append((go(b, Q), b.ground_truth(np.array([[0.1, 0.2], [0.3, 0.1]]))))
    assert np.array_equal(results[0][0], results[1][0])
    assert np.array_equal(results[0][1], results[1][1])
    m = InterferometerModel(InterferometerConfig(), errors=pe.SensorErrors())
    m.zero(np.zeros(2), t=5.0)
    assert np.array_equal(m.read(np.array([0.01, 0.02]), t=1e4), np.array([0.01, 0.02]))


def test_a_planned_move_gives_the_same_truth_as_the_cycles():
    profile = dataclasses.replace(BASE, unmodelled=pe.Unmodelled(
        backlash=(3e-4, 2e-4), encoder_eccentricity=(1e-4, 1e-4), pin_clearance=5e-6))
    drives = SimulatedMotorBackend(profile, switch_sigma=0.0, seed=1)
    drives.configure(BackendConfig())
    drives.activate()
    c = Controller(drives, k.NOMINAL, Limits(), 2 * np.pi / 64)
    c.start_homing()
    while c.state != IDLE:
        c.update(0.01)
    sim = drives.simulation
    for target in (np.array([0.9, 2.3]), np.array([0.7, 2.5]), np.array([0.85, 2.2])):
        assert c.move_joints(target) is None
        while c.state == MOVING:
            c.update(1e-3)
            planned = sim.end_point(c.cycle_plan).copy()
            assert np.allclose(planned, drives.ground_truth(), atol=1e-13)


@pytest.mark.parametrize('bad, why', [
    ({'backlash': 3e-4}, 'backlash must be a list of 2 numbers'),
    ({'backlash': [1.0, 0.0]}, 'backlash = 1.0 rad outside'),
    ({'pin_clearance': 0.005}, 'pin_clearance = 0.005 m outside'),
    ({'sensor_drift': [True, 0.0]}, 'sensor_drift must be finite numbers'),
    ({'temperature': 2.0}, 'unknown unmodelled keys temperature'),
    ([1, 2], 'unmodelled must be a mapping'),
])
def test_bad_errors_are_refused_with_one_line(bad, why):
    with pytest.raises(ProfileError, match=why) as info:
        parse_profile({**_yaml(BASE), 'unmodelled': bad})
    assert '\n' not in str(info.value)


def test_paper_realistic_has_every_error_on():
    p = load_profile('paper_realistic')
    u = p.unmodelled
    assert p.truth == BASE.truth and u.plant_active and u.sensor.active
    for name in pe.SINGLE_ERRORS:
        alone = u.only(name)
        assert np.any(np.asarray(getattr(alone, name)) != 0), name
        others = [f for f in pe.SINGLE_ERRORS if f != name]
        assert all(not np.any(getattr(alone, f)) for f in others), name


def _yaml(p) -> dict:
    t = p.truth
    return {'true_home_position': list(t.home), 'true_link_lengths': list(t.link_lengths)}
