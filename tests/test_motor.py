"""Encoder, index pulses, home switch, homing and trapezoidal moves (pure cores, no rclpy)."""

import numpy as np
import pytest

from fivebar_driver.control import motor
from fivebar_driver.control.trajectory import Trapezoid
from fivebar_driver.hardware.backend import BackendConfig, MotorCommand
from fivebar_driver.sim.motors import SimulatedMotorBackend
from fivebar_driver.sim.profiles import DEFAULT_SWITCH_OFFSET, load_profile

SPACING = 2 * np.pi / 64
HOME = np.radians(40.0)


def test_encoder_geometry():
    spec = motor.with_index_at(motor.EncoderSpec(2 ** 22, 64), HOME)
    assert spec.index_spacing == pytest.approx(np.radians(5.625), abs=1e-15)
    assert spec.step == 2 * np.pi / 2 ** 22
    assert spec.next_index(HOME - 1e-9) == pytest.approx(HOME, abs=1e-12)
    assert spec.next_index(HOME) == pytest.approx(HOME + SPACING, abs=1e-12)
    assert spec.index_clearance(HOME + 0.3 * SPACING) == pytest.approx(0.3 * SPACING)
    assert spec.index_clearance(HOME - 0.1 * SPACING) == pytest.approx(0.1 * SPACING)
    counts = np.array([-5, 0, 123456])
    assert np.array_equal(spec.counts(spec.angle(counts)), counts)
    # vectorised
    assert spec.next_index(np.full((3, 4), HOME - 0.01)).shape == (3, 4)


def _home(start: float, switch: motor.HomeSwitch, spec: motor.EncoderSpec, rng,
          dt: float = 0.013, velocity: float = 0.5) -> motor.HomingSequence:
    seq = motor.HomingSequence(start, switch, spec, velocity, rng)
    for _ in range(10000):
        if seq.done:
            return seq
        seq.step(dt)
    raise AssertionError('homing did not finish')


def test_100_homings_with_trigger_noise_land_on_the_same_index():
    spec = motor.with_index_at(motor.EncoderSpec(), HOME)
    switch = motor.HomeSwitch(HOME - DEFAULT_SWITCH_OFFSET, sigma=0.001)
    rng = np.random.default_rng(7)
    assert not motor.switch_risk(switch, spec, margin=0.01)
    landed, distances = [], []
    for _ in range(100):
        # from below the switch, and from on it (backs off first), with various step lengths
        start = HOME - 0.3 + 0.5 * rng.uniform()
        seq = _home(start, switch, spec, rng, dt=rng.uniform(0.001, 0.2))
        landed.append(seq.index_angle)
        distances.append(seq.switch_to_index)
        assert seq.phi == seq.index_angle
    assert np.all(np.array(landed) == landed[0])
    assert landed[0] == pytest.approx(HOME, abs=1e-12)
    d = np.array(distances)
    assert np.all(np.abs(d - DEFAULT_SWITCH_OFFSET) < 6 * 0.001)
    assert not np.any(motor.index_risk(d, SPACING, 0.01))
    # the vectorised form: 100000 triggers, one index
    triggers = switch.trigger_angles(rng, 100000)
    assert np.unique(motor.homing_index(triggers, spec)).size == 1


def test_switch_near_an_index_is_flagged_and_slips():
    spec = motor.with_index_at(motor.EncoderSpec(), HOME)
    switch = motor.HomeSwitch(HOME - 0.002, sigma=0.001)
    assert motor.switch_risk(switch, spec, margin=0.01)
    rng = np.random.default_rng(11)
    seqs = [_home(HOME - 0.2, switch, spec, rng, dt=0.05) for _ in range(300)]
    landed = np.array([s.index_angle for s in seqs])
    slips = np.round((landed - HOME) / SPACING)
    assert set(np.unique(slips)) <= {0.0, 1.0}
    assert 0 < np.count_nonzero(slips) < 30  # P(trigger after the index) = P(N > 2 sigma)
    risk = motor.index_risk([s.switch_to_index for s in seqs], SPACING, 0.01)
    assert np.all(risk)  # every homing sees the danger, also those that landed well


def test_homing_result_does_not_depend_on_step_length():
    spec = motor.with_index_at(motor.EncoderSpec(), HOME)
    switch = motor.HomeSwitch(HOME - DEFAULT_SWITCH_OFFSET, sigma=0.0)
    for dt in (1e-4, 0.01, 0.3, 10.0):
        seq = _home(HOME - 0.25, switch, spec, np.random.default_rng(0), dt=dt)
        assert seq.index_angle == pytest.approx(HOME, abs=1e-12)
        assert seq.switch_to_index == pytest.approx(DEFAULT_SWITCH_OFFSET, abs=1e-12)


def test_backend_homes_to_the_profiles_true_home_index():
    profile = load_profile('paper_simulation')
    backend = SimulatedMotorBackend(profile, switch_sigma=0.001, seed=3)
    backend.configure(BackendConfig())
    backend.activate()
    state = backend.read(0.0)
    assert not state.homed
    backend.write(MotorCommand(home=True))
    for _ in range(1000):
        state = backend.read(0.05)
        if state.homing_done:
            break
    assert state.homed and not state.homing
    assert np.array_equal(state.counts, [0, 0]) and np.array_equal(state.velocity, [0, 0])
    assert np.allclose(backend.true_angles(), profile.truth.home, atol=1e-12)
    assert np.allclose(state.switch_to_index, DEFAULT_SWITCH_OFFSET, atol=0.006)
    # a setpoint on a whole count: the plant stands at true home + counts * step
    backend.write(MotorCommand(position=np.array([1000, -2000]) * backend.step))
    state = backend.read(0.01)
    assert np.array_equal(state.counts, [1000, -2000])
    assert np.allclose(backend.true_angles(),
                       profile.truth.home + np.array([1000, -2000]) * backend.step, atol=1e-15)


# -- trapezoidal moves ------------------------------------------------------------------------

def _check_profile(traj: Trapezoid, vmax, amax):
    t = np.linspace(0.0, traj.duration, 20001)
    pos, vel = traj.sample(t)
    assert np.all(np.abs(vel) <= np.asarray(vmax) * (1 + 1e-9))
    acc = np.diff(vel, axis=0) / np.diff(t)[:, None]
    assert np.all(np.abs(acc) <= np.asarray(amax) * (1 + 1e-6))
    # velocity is the derivative of position (to O(a dt) at the profile's kinks)
    mid = 0.5 * (vel[1:] + vel[:-1])
    dt = t[1] - t[0]
    assert np.allclose(np.diff(pos, axis=0) / dt, mid, atol=float(np.max(amax)) * dt)
    return pos, vel


@pytest.mark.parametrize('goal', [[1.3, -0.4], [0.01, 0.002], [0.0, 0.5], [-2.0, 2.0]])
def test_trapezoid_respects_limits_and_arrives_exactly(goal):
    start = np.array([0.2, 0.7])
    goal = start + np.array(goal)
    traj = Trapezoid(start, goal, 2.0, 20.0)
    pos, vel = _check_profile(traj, 2.0, 20.0)
    end, v_end = traj.sample(traj.duration)
    assert np.array_equal(end, goal) and np.array_equal(v_end, [0.0, 0.0])
    late, v_late = traj.sample(traj.duration + 5.0)
    assert np.array_equal(late, goal) and np.array_equal(v_late, [0.0, 0.0])
    assert np.array_equal(traj.sample(0.0)[0], start)
    # synchronised: both joints on one normalised profile
    moving = np.abs(goal - start) > 0
    s = (pos[:, moving] - start[moving]) / (goal - start)[moving]
    assert np.allclose(s, s[:, :1], atol=1e-12)


def test_trapezoid_durations_match_closed_forms():
    long = Trapezoid([0.0], [2.0], 2.0, 20.0)      # cruise: D/v + v/a
    assert long.duration == pytest.approx(2.0 / 2.0 + 2.0 / 20.0)
    short = Trapezoid([0.0], [0.05], 2.0, 20.0)    # triangle: 2 sqrt(D/a)
    assert short.duration == pytest.approx(2 * np.sqrt(0.05 / 20.0))
    none = Trapezoid([0.3, 0.3], [0.3, 0.3], 2.0, 20.0)
    assert none.duration == 0.0
    assert np.array_equal(none.sample(0.0)[0], [0.3, 0.3])


def test_trapezoid_per_joint_limits():
    traj = Trapezoid([0.0, 0.0], [1.0, 1.0], [2.0, 0.5], [20.0, 1.0])
    _check_profile(traj, [2.0, 0.5], [20.0, 1.0])


def test_stop_brakes_along_the_path_within_limits():
    start, goal = np.array([0.0, 0.0]), np.array([1.5, -1.0])
    traj = Trapezoid(start, goal, 2.0, 20.0)
    t_stop = 0.4 * traj.duration
    brake = traj.stopping(t_stop)
    p0, v0 = traj.sample(t_stop)
    assert np.allclose(brake.sample(0.0)[0], p0) and np.allclose(brake.sample(0.0)[1], v0)
    t = np.linspace(0.0, brake.duration, 2001)
    pos, vel = brake.sample(t)
    acc = np.diff(vel, axis=0) / np.diff(t)[:, None]
    assert np.all(np.abs(acc) <= 20.0 * (1 + 1e-6))
    end, v_end = brake.sample(brake.duration)
    assert np.array_equal(v_end, [0.0, 0.0])
    s = (end - start) / (goal - start)
    assert s[0] == pytest.approx(s[1]) and 0 < s[0] < 1
    with pytest.raises(ValueError):
        Trapezoid([0.0], [1.0], 0.0, 1.0)
    with pytest.raises(ValueError):
        Trapezoid([0.0], [np.nan], 1.0, 1.0)
