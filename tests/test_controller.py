"""The driver's controller over a motor backend (pure, no rclpy): states, checks, moves, seam."""

import numpy as np
import pytest

from fivebar_driver.control import params
from fivebar_driver.control.controller import HOMING, IDLE, MOVING, UNHOMED, Controller, Limits
from fivebar_driver.hardware.backend import BackendConfig, MotorBackend, MotorState
from fivebar_driver.nodes import backends as hardware
from fivebar_driver.sim.motors import SimulatedMotorBackend
from fivebar_driver.sim.profiles import load_profile
from fivebar_interfaces_py.model import kinematics as k

SPACING = 2 * np.pi / 64


def make(profile: str = 'paper_simulation', sigma: float = 0.001, **limits) -> Controller:
    backend = SimulatedMotorBackend(load_profile(profile), switch_sigma=sigma, seed=5)
    assert isinstance(backend, MotorBackend)
    backend.configure(BackendConfig())
    backend.activate()
    return Controller(backend, k.NOMINAL, Limits(**limits), SPACING)


def run(c: Controller, period: float = 0.01, limit: int = 100000) -> list:
    events = []
    for _ in range(limit):
        events += c.update(period)
        if c.state not in (HOMING, MOVING):
            return events
    raise AssertionError('did not settle')


def homed(**kw) -> Controller:
    c = make(**kw)
    assert c.start_homing() is None
    (kind, result), = run(c, 0.05)
    assert kind == 'homed' and result.success, result.message
    return c


def test_motion_is_refused_until_homed():
    c = make()
    assert c.state == UNHOMED
    assert c.move_joints(np.array([0.8, 2.3])) == 'not homed: call ~/home first'
    assert c.move_pose(np.array([0.0, 0.12])) == 'not homed: call ~/home first'
    before = c.backend.true_angles().copy()
    run(c)
    assert np.array_equal(c.backend.true_angles(), before)


def test_homing_makes_the_believed_angles_the_home_position():
    c = make()
    c.start_homing()
    assert c.state == HOMING
    assert c.move_joints(np.array([0.8, 2.3])) == 'homing in progress'
    (kind, result), = run(c, 0.05)
    assert result.success and result.message.startswith('homed: motor_1 switch-to-index 2.')
    assert 'motor_2 switch-to-index 2.' in result.message and 'deg' in result.message
    assert c.state == IDLE and not c.index_risk
    assert np.array_equal(c.believed(), k.NOMINAL.home)
    assert np.allclose(c.backend.true_angles(), np.radians([40.0, 140.0]), atol=1e-12)


def test_joint_move_ends_on_the_commanded_count_with_zero_velocity():
    c = homed()
    target = np.array([0.81234567, 2.29876543])
    assert c.move_joints(target) is None and c.state == MOVING
    assert c.move_joints(target) == 'moving: wait until idle or call ~/stop'
    events = run(c, 0.003)
    assert events == [('move_done', None)]
    assert np.all(np.abs(c.believed() - target) <= 0.5 * c.step)
    assert np.array_equal(c.velocity, [0.0, 0.0])
    counts = c.reading.counts
    assert np.array_equal(c.believed(), k.NOMINAL.home + counts * c.step)
    # the plant: true home index + the same counts
    assert np.allclose(c.backend.true_angles(), np.radians([40.0, 140.0]) + counts * c.step,
                       atol=1e-15)


def test_pose_move_goes_through_the_adopted_inverse_kinematics():
    c = homed()
    xy = np.array([0.012, 0.128])
    assert c.move_pose(xy) is None
    run(c, 0.02)
    assert np.allclose(k.forward(c.believed(), c.model).values, xy, atol=1e-7)
    # the true robot is elsewhere: that is the error calibration removes
    assert np.linalg.norm(c.backend.ground_truth() - xy) > 1e-3


@pytest.mark.parametrize('q, text', [
    ([2.5, 2.3], 'motor_1 target 2.5000 rad outside joint limits'),
    ([0.8, np.nan], 'must be 2 finite numbers'),
    ([np.radians(-20.0), np.radians(200.0)], 'near an inverse-kinematics'),
])
def test_bad_joint_targets_are_refused(q, text):
    c = homed()
    before = c.reading.counts.copy()
    reason = c.move_joints(np.array(q))
    assert reason is not None and text in reason
    assert c.state == IDLE
    run(c)
    assert np.array_equal(c.reading.counts, before)


@pytest.mark.parametrize('xy, text', [
    ([0.0, 0.3], 'out of reach'),
    ([0.0, 0.0], 'out of reach'),
    ([0.0, 0.1681], 'near an inverse-kinematics'),  # legs almost stretched out
    ([np.inf, 0.1], 'finite'),
])
def test_bad_pose_targets_are_refused(xy, text):
    c = homed(singularity_margin=0.1)
    reason = c.move_pose(np.array(xy))
    assert reason is not None and text in reason, reason
    assert c.state == IDLE


def test_a_path_through_a_singularity_is_refused():
    c = homed(lower=np.array([-3.0, -3.0]), upper=np.array([4.0, 4.0]))
    target = np.array([1.129, 0.941])  # fine itself, but the straight joint path is not
    assert k.forward(target, c.model, 0.1).ok
    reason = c.move_joints(target)
    assert reason is not None and reason.startswith('path to target passes near')
    assert c.state == IDLE


def test_stop_brakes_and_holds_on_a_whole_count():
    c = homed()
    assert c.move_joints(np.array([1.2, 2.0])) is None
    c.update(0.05)
    assert c.stop() == 'braking to a stop'
    run(c, 0.01)
    assert c.state == IDLE
    assert np.array_equal(c.velocity, [0.0, 0.0])
    assert not np.allclose(c.believed(), [1.2, 2.0], atol=1e-3)
    assert c.move_joints(np.array([0.8, 2.3])) is None
    run(c)
    assert np.allclose(c.believed(), [0.8, 2.3], atol=c.step)


def test_stop_aborts_homing():
    c = make()
    c.start_homing()
    c.update(0.01)
    assert c.stop().startswith('homing aborted')
    assert c.state == UNHOMED


def test_switch_near_index_refuses_or_warns():
    c = make('switch_near_index', refuse_index_risk=True)
    c.start_homing()
    (kind, result), = run(c, 0.05)
    assert not result.success and c.state == UNHOMED and c.index_risk
    assert 'index-slip risk on motor_1' in result.message
    c = make('switch_near_index', refuse_index_risk=False)
    c.start_homing()
    (kind, result), = run(c, 0.05)
    assert result.success and c.state == IDLE and c.index_risk
    assert result.message.startswith('homed: ') and 'WARNING index-slip risk' in result.message


def test_rehoming_returns_to_the_same_index():
    c = homed()
    c.move_joints(np.array([0.9, 2.2]))
    run(c)
    for _ in range(5):
        assert c.start_homing() is None
        (kind, result), = run(c, 0.05)
        assert result.success
        assert np.allclose(c.backend.true_angles(), np.radians([40.0, 140.0]), atol=1e-12)


# -- the seam: halt, the applied plan, the simulation side, another backend, the factory ------

def test_halt_stops_a_move_where_it_is_and_aborts_homing():
    c = homed()
    assert c.move_joints(np.array([1.2, 2.0])) is None
    c.update(0.05)
    counts = c.reading.counts.copy()
    assert c.halt() == 'move stopped' and c.state == IDLE
    before = c.backend.true_angles().copy()
    run(c)
    assert np.array_equal(c.reading.counts, counts)
    assert np.array_equal(c.backend.true_angles(), before)
    assert c.halt() == 'at rest'
    c.start_homing()
    c.update(0.01)
    assert c.halt() == 'homing aborted' and c.state == UNHOMED


def test_cycle_plan_is_the_plan_applied_in_this_cycle_only():
    c = homed()
    c.update(0.01)
    assert c.cycle_plan is None
    c.move_joints(np.array([0.9, 2.2]))
    c.update(0.01)
    assert c.cycle_plan is c.plan and c.cycle_plan.index == 0
    events = run(c, 0.01)
    assert events == [('move_done', None)] and c.cycle_plan is c.plan  # the last sample
    c.update(0.01)
    assert c.cycle_plan is None and c.plan is not None   # a stale plan is not the cycle's


def test_simulation_side_gives_the_plants_true_end_point():
    c = homed()
    sim = c.backend.simulation
    sent = []
    sim.connect(lambda stamp, xy: sent.append((stamp, xy.copy())))
    c.move_joints(np.array([0.9, 2.2]))
    for i in range(5):
        c.update(0.02)
        sim.cycle(i, c.cycle_plan)
        assert np.allclose(sent[-1][1], c.backend.ground_truth(), atol=1e-15)
    run(c)
    # homing after a move: the stale plan must not be what the truth is taken from
    c.start_homing()
    (kind, _), = run(c, 0.05)   # its last cycle is the one homing ended in
    assert kind == 'homed'
    sim.cycle('homed', c.cycle_plan)
    assert np.allclose(sent[-1][1], c.backend.ground_truth(), atol=1e-15)
    assert sent[-1][0] == 'homed'
    xy = k.forward(np.radians([40.0, 140.0]), c.backend.profile.truth).values
    assert np.allclose(sim.end_point(), xy, atol=1e-12)


class FakeDrive:
    """Another MotorBackend: a drive that homes at once and reports the setpoint's count."""

    def __init__(self):
        self.active, self.written, self.config = False, [], None
        self.counts = np.zeros(2, dtype=np.int64)
        self._homed_now = False

    def configure(self, config: BackendConfig) -> None:
        self.config = config

    def activate(self) -> None:
        self.active = True

    def deactivate(self) -> None:
        self.active = False

    @property
    def step(self) -> float:
        return 2 * np.pi / self.config.counts_per_revolution

    def write(self, command) -> None:
        self.written.append(command)
        if command.home:
            self.counts[:] = 0
            self._homed_now = True
        elif command.position is not None:
            self.counts = np.round(np.asarray(command.position) / self.step).astype(np.int64)

    def read(self, period: float):
        done, self._homed_now = self._homed_now, False
        return MotorState(self.counts.copy(), np.zeros(2), homed=True, homing_done=done,
                          switch_to_index=np.full(2, 0.05))


def test_the_controller_runs_on_any_motor_backend():
    drive = FakeDrive()
    drive.configure(BackendConfig(counts_per_revolution=2 ** 16))
    drive.activate()
    assert isinstance(drive, MotorBackend)
    c = Controller(drive, k.NOMINAL, Limits(), SPACING)
    assert c.start_homing() is None
    (kind, result), = run(c)
    assert result.success and np.array_equal(c.believed(), k.NOMINAL.home)
    assert c.move_joints(np.array([0.9, 2.2])) is None
    run(c)
    assert np.allclose(c.believed(), [0.9, 2.2], atol=c.step)


def test_hardware_factory_builds_the_sim_backend_from_parameters():
    values = {s.name: s.default for s in params.SIM_MOTOR_PARAMS}
    hw = hardware.backend_kind(hardware.MOTOR_BACKENDS, 'sim').create(values.__getitem__)
    assert isinstance(hw.motors, MotorBackend) and hw.simulation is hw.motors.simulation
    assert hw.status == {'sim_profile': 'paper_simulation'}
    with pytest.raises(hardware.BackendError,
                       match=r"unknown backend 'canopen' \(known: sim, cia402\)"):
        hardware.backend_kind(hardware.MOTOR_BACKENDS, 'canopen')
    values['sim_profile'] = 'no_such_profile'
    with pytest.raises(hardware.BackendError, match='unknown simulation profile'):
        hardware.MOTOR_BACKENDS['sim'].create(values.__getitem__)
    names_ = [s.name for s in hardware.all_params(hardware.MOTOR_BACKENDS,
                                                  params.DRIVER_PARAMS)]
    assert names_[0] == 'backend' and 'sim_profile' in names_
    assert len(names_) == len(set(names_))
