"""Pure validation of parameter writes and of the calibration file
(fivebar_driver.control.params)."""

import array
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from fivebar_driver.control import calibration_file, params
from fivebar_driver.nodes import interferometer_params
from fivebar_interfaces_py.contract import names
from fivebar_interfaces_py.model import kinematics as k

B = params.GeometryBounds()
CURRENT = {
    names.P_HOME_POSITION: [math.pi / 4, 3 * math.pi / 4],
    names.P_LINK_LENGTHS: [0.025, 0.070, 0.100],
    names.P_LINK_LENGTHS_EXTENDED: [],
    names.P_JOINT_LOWER: [-0.5, 1.14],
    names.P_JOINT_UPPER: [2.0, 3.64],
}
SECTIONS = calibration_file.section_names('fivebar_driver', '/')


def write(changes, busy=None):
    return params.check_driver_write(changes, CURRENT, B, busy)


@pytest.mark.parametrize('changes', [
    {names.P_HOME_POSITION: [0.70, 2.44]},
    {names.P_HOME_POSITION: array.array('d', [0.70, 2.44])},  # what rclpy hands over
    {names.P_LINK_LENGTHS: [0.02497, 0.07003, 0.09997]},
    {names.P_HOME_POSITION: [0.70, 2.44], names.P_LINK_LENGTHS: [0.02497, 0.07003, 0.09997]},
    {names.P_LINK_LENGTHS_EXTENDED: [0.02497, 0.07005, 0.06996, 0.09995, 0.10004]},
    {names.P_LINK_LENGTHS_EXTENDED: []},
    {names.P_JOINT_LOWER: [-0.4, 1.2]},
    {names.P_PUBLISH_RATE: 1000.0, 'some_other_parameter': 'passes through'},
])
def test_good_writes_pass(changes):
    assert write(changes) is None


@pytest.mark.parametrize('changes, text', [
    ({names.P_HOME_POSITION: 'a string'}, 'home_position must be double[2], got str'),
    ({names.P_HOME_POSITION: [0.7, True]}, 'must be double[2] (numbers)'),
    ({names.P_HOME_POSITION: [0.7]}, 'home_position must be double[2], got 1 values'),
    ({names.P_HOME_POSITION: [0.7, 2.4, 0.0]}, 'got 3 values'),
    ({names.P_HOME_POSITION: [0.7, math.nan]}, 'home_position must be finite'),
    ({names.P_HOME_POSITION: [0.7, math.inf]}, 'home_position must be finite'),
    ({names.P_HOME_POSITION: [0.5, 2.4]}, 'theta10 = 0.5 rad is 0.285 rad from nominal'),
    ({names.P_LINK_LENGTHS: [0.025, 0.075, 0.1]}, 'link_lengths l1 = 0.075 m'),
    ({names.P_LINK_LENGTHS: [0.025, 0.07]}, 'link_lengths must be double[3]'),
    ({names.P_LINK_LENGTHS_EXTENDED: [0.025, 0.07, 0.07, 0.1]}, 'double[0] or double[5]'),
    ({names.P_LINK_LENGTHS_EXTENDED: [0.025, 0.07, 0.07, 0.1, 0.11]}, 'l22 = 0.11 m'),
    ({names.P_JOINT_LOWER: [2.5, 1.2]}, 'joint_lower_limits must be below joint_upper_limits'),
    ({names.P_JOINT_UPPER: [2.0]}, 'joint_upper_limits must be double[2]'),
])
def test_bad_writes_give_a_reason(changes, text):
    reason = write(changes)
    assert reason is not None and text in reason, reason
    assert '\n' not in reason


def test_every_element_out_of_bounds_is_named():
    reason = write({names.P_HOME_POSITION: [1.0, 2.0]})
    assert reason == ('home_position theta10 = 1 rad is 0.215 rad from nominal 0.785398 rad '
                      'and theta20 = 2 rad is 0.356 rad from nominal 2.35619 rad, more than the '
                      'bound 0.2 rad')
    reason = write({names.P_LINK_LENGTHS: [0.03, 0.07, 0.11]})
    assert 'link_lengths e = 0.03 m' in reason and ' and l2 = 0.11 m' in reason
    assert 'l1 =' not in reason   # the one within bounds is not named
    # one element out: the text of one
    assert write({names.P_HOME_POSITION: [0.5, 2.4]}) == (
        'home_position theta10 = 0.5 rad is 0.285 rad from nominal 0.785398 rad, more than '
        'the bound 0.2 rad')


def test_the_nominal_geometry_is_the_shared_model():
    assert B.nominal_home == tuple(k.NOMINAL.home) and not hasattr(params, 'NOMINAL_HOME')
    assert B.nominal_lengths == tuple(k.NOMINAL.link_lengths)
    spec = {s.name: s for s in params.DRIVER_PARAMS}
    assert spec[names.P_HOME_POSITION].default == list(k.NOMINAL.home)
    assert spec[names.P_NOMINAL_LENGTHS].default == list(k.NOMINAL.link_lengths)


def test_geometry_cannot_change_while_moving_or_homing():
    reason = write({names.P_HOME_POSITION: [0.70, 2.44]}, busy='moving')
    assert reason == 'cannot change home_position now: moving'
    assert write({names.P_MAX_VELOCITY: 1.0}, busy='moving') is None


def test_an_atomic_pair_is_refused_as_a_whole():
    reason = write({names.P_HOME_POSITION: [0.70, 2.44],
                    names.P_LINK_LENGTHS: [0.025, 0.07, math.nan]})
    assert 'link_lengths must be finite' in reason


def test_extended_lengths_override_the_paper_model():
    model = k.FiveBarParams.from_parameters([0.7, 2.4], [0.025, 0.07, 0.1],
                                  [0.02497, 0.07005, 0.06996, 0.09995, 0.10004])
    assert (model.l11, model.l12, model.l21, model.l22) == (0.07005, 0.06996, 0.09995, 0.10004)
    plain = k.FiveBarParams.from_parameters([0.7, 2.4], [0.025, 0.07, 0.1], [])
    assert plain.symmetric and plain.l11 == 0.07


def test_interferometer_writes():
    check = interferometer_params.check_interferometer_write
    assert check({names.P_MODE: 'absolute', names.P_NOISE_SIGMA: [0.0, 1e-6]}) is None
    assert 'mode must be one of displacement, absolute' in check({names.P_MODE: 'relative'})
    assert 'noise_sigma must be double[2]' in check({names.P_NOISE_SIGMA: [1e-6]})
    assert 'noise_sigma must be >= 0' in check({names.P_NOISE_SIGMA: [-1e-6, 0.0]})
    assert check({names.P_RATE: 5.0}) is None


def test_usage_lists_every_parameter_with_its_unit():
    text = params.usage('driver', 'summary', params.DRIVER_PARAMS)
    for spec in params.DRIVER_PARAMS:
        assert f'  {spec.name} (' in text
    assert 'rad' in text and ' m' in text and 'Hz' in text
    assert len({s.name for s in params.DRIVER_PARAMS}) == len(params.DRIVER_PARAMS)
    for spec in (*params.DRIVER_PARAMS, *interferometer_params.INTERFEROMETER_PARAMS,
                 *params.SIM_MOTOR_PARAMS, *interferometer_params.SIM_SENSOR_PARAMS):
        assert spec.description and (spec.range is None or spec.range[0] < spec.range[1])
        assert spec.param_type in ('double', 'double[]', 'integer', 'bool', 'string')


# -- calibration file -------------------------------------------------------------------------

def load(tmp_path, text, sections=SECTIONS):
    path = tmp_path / 'calibration.yaml'
    path.write_text(text)
    return calibration_file.load_calibration_file(str(path), sections, B, CURRENT)


GOOD = '''\
fivebar_driver:
  ros__parameters:
    home_position: [0.6981317, 2.4434610]
    link_lengths: [0.02497, 0.07003, 0.09997]
'''


def test_calibration_file_in_params_file_format(tmp_path):
    found = load(tmp_path, GOOD)
    assert found == {names.P_HOME_POSITION: [0.6981317, 2.4434610],
                     names.P_LINK_LENGTHS: [0.02497, 0.07003, 0.09997]}
    wildcard = load(tmp_path, GOOD.replace('fivebar_driver:', '/**:'))
    assert wildcard == found
    ns = calibration_file.section_names('fivebar_driver', '/robot1')
    assert load(tmp_path, GOOD.replace('fivebar_driver:', '/robot1/fivebar_driver:'), ns) == found
    home_only = load(tmp_path, 'fivebar_driver:\n  ros__parameters:\n'
                     '    home_position: [0.7, 2.44]\n    other: 1\n')
    assert home_only == {names.P_HOME_POSITION: [0.7, 2.44]}


@pytest.mark.parametrize('text, reason', [
    (GOOD[:-12], 'not valid YAML'),                                        # truncated mid-list
    ('fivebar_driver:\n  ros__parameters:\n    home_position: [0.7, 2.44\n', 'not valid YAML'),
    ('just a string', 'not a parameters file'),
    ('other_node:\n  ros__parameters:\n    home_position: [0.7, 2.44]\n', 'no section'),
    ('fivebar_driver:\n  home_position: [0.7, 2.44]\n', 'has no ros__parameters'),
    ('fivebar_driver:\n  ros__parameters:\n    publish_rate: 10.0\n', 'no home_position'),
    (GOOD.replace('0.07003', '0.08'), 'link_lengths l1 = 0.08 m'),         # out of bounds
    (GOOD.replace('2.4434610', '.nan'), 'home_position must be finite'),
    (GOOD.replace('[0.6981317, 2.4434610]', '[0.7]'), 'got 1 values'),
    (GOOD.replace('[0.6981317, 2.4434610]', "['a', 'b']"), 'numbers'),
])
def test_bad_calibration_files_are_refused_whole(tmp_path, text, reason):
    with pytest.raises(calibration_file.CalibrationFileError) as info:
        load(tmp_path, text)
    assert reason in str(info.value) and '\n' not in str(info.value)


def test_missing_calibration_file(tmp_path):
    with pytest.raises(calibration_file.CalibrationFileError, match='cannot read'):
        calibration_file.load_calibration_file(str(tmp_path / 'nope.yaml'), SECTIONS, B, CURRENT)


def test_bounds_are_relative_to_the_configured_nominal():
    bounds = params.GeometryBounds(nominal_home=(0.7, 2.44), home_bound=0.01)
    assert params.check_home_position([0.705, 2.445], bounds) is None
    assert 'more than the bound 0.01 rad' in params.check_home_position([0.72, 2.44], bounds)
    assert np.allclose(bounds.nominal_extended, [0.025, 0.07, 0.07, 0.1, 0.1])


def test_driver_config_file_lists_every_driver_parameter_at_its_default():
    """config/driver.yaml (the --params-file of scripts/run and the tests) holds each driver
    and simulated-motor parameter at its ParamSpec default; only the empty-list ones (no
    type in a params file) are left out."""
    data = yaml.safe_load((Path(__file__).resolve().parents[1] / 'config' / 'driver.yaml')
                          .read_text())['/**']['ros__parameters']
    specs = {s.name: s for s in (*params.DRIVER_PARAMS, *params.SIM_MOTOR_PARAMS)}
    for name, value in data.items():
        assert name in specs, name
        assert specs[name].default == value, name
    for name, spec in specs.items():
        if name not in data:
            assert spec.default == [], f'{name} missing from config/driver.yaml'
