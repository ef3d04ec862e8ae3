"""The interferometer measurement model and simulated sensor backend (pure): modes, rotation,
noise, resolution, faults, freshness."""

import numpy as np
import pytest

from fivebar_driver.hardware.sensor import ERROR, OK, WARN, SensorBackend
from fivebar_driver.nodes import interferometer_params
from fivebar_driver.sim.interferometer import (
    GROUND_TRUTH_TIMEOUT,
    InterferometerConfig,
    InterferometerModel,
    SimulatedInterferometer,
    quantise,
)
from fivebar_interfaces_py.contract import names
from fivebar_interfaces_py.model import measurement

HOME = np.array([0.0, 0.1162067])
PTS = HOME + np.array([[0.0, 0.0], [0.01, -0.02], [-0.025, 0.025]])


def test_displacement_readings_count_from_the_zero_point():
    m = InterferometerModel(InterferometerConfig())
    m.zero(HOME)
    assert np.allclose(m.read(PTS), PTS - HOME, atol=1e-15)
    assert m.zero_epoch == 1 and m.zeroed
    m.zero(PTS[1])
    assert np.allclose(m.read(PTS[1]), [0.0, 0.0])
    assert m.zero_epoch == 2


def test_absolute_readings_are_base_frame_positions():
    m = InterferometerModel(InterferometerConfig(mode=measurement.ABSOLUTE))
    assert np.allclose(m.read(PTS), PTS, atol=1e-15)


def test_rotation_uses_the_shared_measurement_equation():
    angle = 2e-4
    cfg = InterferometerConfig(rotation=angle)
    m = InterferometerModel(cfg)
    m.zero(HOME)
    expected = measurement.to_measurement_frame(PTS, measurement.DISPLACEMENT, HOME, angle)
    assert np.allclose(m.read(PTS), expected, atol=1e-15)
    # a base-frame x step reads mostly on x and -sin(angle) of it on y
    step = m.read(HOME + [0.01, 0.0])
    assert step[0] == pytest.approx(0.01 * np.cos(angle))
    assert step[1] == pytest.approx(-0.01 * np.sin(angle))


def test_noise_has_the_configured_sigma_per_axis():
    m = InterferometerModel(InterferometerConfig(noise_sigma=(1e-5, 1e-6)), seed=1)
    m.zero(HOME)
    r = m.read(np.tile(HOME, (40000, 1)))
    assert r.shape == (40000, 2)
    assert np.allclose(r.std(axis=0), [1e-5, 1e-6], rtol=0.03)
    assert np.all(np.abs(r.mean(axis=0)) < 4 * np.array([1e-5, 1e-6]) / np.sqrt(40000))


def test_seed_reproduces_the_noise():
    a = InterferometerModel(InterferometerConfig(noise_sigma=(1e-5, 1e-5)), seed=42)
    b = InterferometerModel(InterferometerConfig(noise_sigma=(1e-5, 1e-5)), seed=42)
    for m in (a, b):
        m.zero(HOME)
    assert np.array_equal(a.read(PTS), b.read(PTS))


def test_resolution_quantises_readings():
    m = InterferometerModel(InterferometerConfig(resolution=1e-6, noise_sigma=(3e-6, 3e-6)),
                            seed=2)
    m.zero(HOME)
    r = m.read(np.tile(PTS[1], (100, 1)))
    steps = r / 1e-6
    assert np.allclose(steps, np.round(steps), atol=1e-6)
    assert np.allclose(quantise([1.4e-9, -2.6e-9], 1e-9), [1e-9, -3e-9], rtol=1e-12, atol=0)
    assert np.array_equal(quantise([1.234], 0.0), [1.234])


def test_beam_interruption_loses_the_count_until_zeroed():
    m = InterferometerModel(InterferometerConfig())
    m.zero(HOME)
    m.interrupt()
    assert m.read(PTS) is None and not m.valid
    m.zero(PTS[2])
    assert m.read(PTS[2]) is not None and m.zero_epoch == 2
    # blocked by parameter: restoring the beam alone does not bring the count back
    m.set_blocked(True)
    assert m.read(HOME) is None
    m.set_blocked(False)
    assert m.read(HOME) is None
    m.zero(HOME)
    assert np.allclose(m.read(HOME), [0.0, 0.0])


def test_power_on_reference_before_the_first_zero():
    m = InterferometerModel(InterferometerConfig())
    m.observe(PTS[1])
    m.observe(PTS[2])  # the first point seen stays the reference
    assert not m.zeroed
    assert np.allclose(m.read(PTS[2]), PTS[2] - PTS[1])


@pytest.mark.parametrize('cfg, text', [
    (InterferometerConfig(mode='relative'), 'mode must be one of'),
    (InterferometerConfig(noise_sigma=(1e-5,)), 'noise_sigma'),
    (InterferometerConfig(noise_sigma=(-1.0, 0.0)), 'noise_sigma'),
    (InterferometerConfig(resolution=np.nan), 'resolution'),
])
def test_bad_configurations_are_refused(cfg, text):
    assert text in cfg.validate()
    with pytest.raises(ValueError, match=text):
        InterferometerModel(cfg)


# -- the simulated sensor backend ---------------------------------------------------------

class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def sim_sensor(**overrides) -> tuple[SimulatedInterferometer, Clock]:
    clock = Clock()
    values = {s.name: s.default for s in (*interferometer_params.INTERFEROMETER_PARAMS,
                                          *interferometer_params.SIM_SENSOR_PARAMS)}
    values.update({names.P_NOISE_SIGMA: [0.0, 0.0], names.P_RESOLUTION: 0.0, **overrides})
    sensor = SimulatedInterferometer(frame_rotation=0.0, seed=1, clock=clock)
    sensor.configure(values.__getitem__)
    return sensor, clock


def test_simulated_sensor_measures_the_ground_truth_with_its_stamp():
    sensor, clock = sim_sensor()
    assert isinstance(sensor, SensorBackend)
    s = sensor.status()
    assert (s.level, s.message) == (WARN, 'no ground truth on sim/ground_truth')
    assert sensor.sample() is None and sensor.latest_stamp_ns is None
    assert sensor.observe(PTS[0], 'stamp-0', 1000)          # ends the silence
    assert not sensor.observe(PTS[1], 'stamp-1', 2000)
    r = sensor.sample()
    assert r.stamp == 'stamp-1' and np.allclose(r.xy, PTS[1] - PTS[0])  # power-on reference
    assert sensor.latest_stamp_ns == 2000
    s = sensor.status()
    assert (s.level, s.message) == (WARN, 'not zeroed: counting from power-on')
    assert s.values == {'mode': 'displacement', 'zeroed': 'false', 'beam': 'ok',
                        'zero_epoch': 0, 'rotation': 0.0, 'noise_sigma': [0.0, 0.0],
                        'resolution': 0.0}
    sensor.zero()
    s = sensor.status()
    assert s.level == OK and s.message == 'measuring' and s.values['zero_epoch'] == 1
    assert np.allclose(sensor.sample().xy, [0.0, 0.0])
    clock.t += GROUND_TRUTH_TIMEOUT   # the driver went quiet
    assert sensor.sample() is None and sensor.status().level == WARN


def test_simulated_sensor_beam_faults_and_reconfiguration():
    sensor, _ = sim_sensor(**{names.P_BEAM_INTERRUPTED: True})
    sensor.observe(PTS[0], 's', 1)
    s = sensor.status()
    assert s.level == ERROR and s.message == 'beam interrupted: no samples until ~/zero'
    assert s.values['beam'] == 'interrupted' and sensor.sample() is None
    values = {s.name: s.default for s in (*interferometer_params.INTERFEROMETER_PARAMS,
                                          *interferometer_params.SIM_SENSOR_PARAMS)}
    values[names.P_MODE] = measurement.ABSOLUTE
    sensor.configure(values.__getitem__)   # beam restored: the count stays lost
    assert sensor.status().message.startswith('count lost after a beam interruption')
    sensor.zero()
    assert sensor.status().level == OK
    assert np.allclose(sensor.sample().xy, PTS[0], atol=1e-4)   # absolute, with 1e-5 noise
    sensor.interrupt()
    assert sensor.status().level == ERROR
