"""Which calibration a driver runs on (issue 10): the robot check of a calibration file, the
record it carries, 'manual' after a plain geometry write, the checks of the new parameters.

The file checks are pure (params); the node's part runs one DriverNode in this process with a
Context of its own, nothing spun: construction and parameter sets are synchronous.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fivebar_driver.control import calibration_file, calibration_record, params
from fivebar_interfaces_py.contract import names

SECTIONS = calibration_file.section_names('fivebar_driver')
B = params.GeometryBounds()
CURRENT = {names.P_HOME_POSITION: [0.785, 2.356], names.P_LINK_LENGTHS: [0.025, 0.07, 0.1],
           names.P_LINK_LENGTHS_EXTENDED: []}
FILE = '''\
fivebar_driver:
  ros__parameters:
    home_position: [0.6981317, 2.4434610]
    link_lengths: [0.02497, 0.07003, 0.09997]
    calibration_id: 3f2a9c
    calibration_date: 2025-01-31T12:00:00Z
    calibration_robot_id: {robot}
    calibration_switch_to_index: [0.0201, 0.0490]
    calibrated_region: [-0.025, 0.025, 0.091, 0.141]
'''


def write(tmp_path, robot='r2'):
    path = tmp_path / 'calibration.yaml'
    path.write_text(FILE.format(robot=robot))
    return str(path)


def test_a_file_made_on_another_robot_is_refused_whole(tmp_path):
    path = write(tmp_path, 'r2')
    with pytest.raises(calibration_file.CalibrationFileError) as info:
        calibration_file.load_calibration_file(path, SECTIONS, B, CURRENT, robot_id='r1')
    assert str(info.value) == f'{path}: made on robot r2, this driver is robot r1'
    # a driver without robot_id, or the right robot: adopted with its record
    for robot_id in ('', 'r2'):
        found = calibration_file.load_calibration_file(path, SECTIONS, B, CURRENT,
                                                       robot_id=robot_id)
        assert found[names.P_CALIBRATION_ID] == '3f2a9c'
        assert found[names.P_CALIBRATION_DATE].startswith('2025-01-31T12:00:00')
        assert found[names.P_CALIBRATION_SWITCH_TO_INDEX] == [0.0201, 0.0490]
        assert found[names.P_CALIBRATED_REGION] == [-0.025, 0.025, 0.091, 0.141]


@pytest.mark.parametrize('changes, text', [
    ({names.P_INDEX_SLIP_POLICY: 'ignore'}, 'index_slip_policy must be one of correct, refuse'),
    ({names.P_CALIBRATION_SWITCH_TO_INDEX: [0.02]}, 'got 1 values'),
    ({names.P_CALIBRATION_SWITCH_TO_INDEX: [0.02, 0.5]}, 'within one index period'),
    ({names.P_CALIBRATION_SWITCH_TO_INDEX: [0.02, math.nan]}, 'must be finite'),
    ({names.P_CALIBRATED_REGION: [0.1, -0.1, 0.09, 0.14]}, 'min < max'),
    ({names.P_CALIBRATED_REGION: [0.1, 0.2]}, 'got 2 values'),
    ({names.P_CALIBRATION_DATE: 'yesterday'}, 'must be ISO 8601'),
    ({names.P_CALIBRATION_ROBOT_ID: 'r2'},
     'calibration made on robot r2, this driver is robot r1'),
])
def test_bad_record_writes_are_refused_with_one_line(changes, text):
    reason = params.check_driver_write(changes, CURRENT, B, robot_id='r1')
    assert reason is not None and text in reason and '\n' not in reason


def test_the_switch_record_cannot_change_while_moving():
    reason = params.check_driver_write({names.P_CALIBRATION_SWITCH_TO_INDEX: [0.02, 0.02]},
                                       CURRENT, B, busy='moving')
    assert reason == 'cannot change calibration_switch_to_index now: moving'


def test_a_geometry_write_without_an_id_is_manual_and_clears_the_record():
    extra = calibration_record.manual_additions({names.P_HOME_POSITION: [0.7, 2.44]})
    assert extra[names.P_CALIBRATION_ID] == names.CALIBRATION_MANUAL
    assert extra[names.P_CALIBRATION_SWITCH_TO_INDEX] == [] == extra[names.P_CALIBRATED_REGION]
    assert calibration_record.manual_additions(
        {names.P_HOME_POSITION: [0.7, 2.44], names.P_CALIBRATION_ID: 'x'}) == {}
    assert calibration_record.manual_additions({names.P_CALIBRATION_ID: 'x'}) == {}


def test_in_calibrated_region():
    box = [-0.025, 0.025, 0.09, 0.14]
    assert calibration_record.region_state(box, np.array([0.0, 0.1162])) == names.FLAG_TRUE
    assert calibration_record.region_state(box, np.array([0.03, 0.1162])) == names.FLAG_FALSE
    assert calibration_record.region_state([], np.array([0.0, 0.1162])) == names.FLAG_UNKNOWN
    assert calibration_record.region_state(box, None) == names.FLAG_UNKNOWN


# -- the node, in this process (conftest.make_driver) ---------------------------------------

def test_the_driver_refuses_a_foreign_file_at_start_and_runs_on_nominal_values(
        make_driver, tmp_path):
    path = write(tmp_path, 'r2')
    node = make_driver(robot_id='r1', calibration_file=path)
    assert node.calibration_status == (f'error: {path}: made on robot r2, this driver is robot '
                                       'r1; running on nominal values')
    assert node.value(names.P_HOME_POSITION) == list(B.nominal_home)
    assert node.value(names.P_CALIBRATION_ID) == ''
    assert node.value(names.P_CALIBRATION_SWITCH_TO_INDEX) == []


def test_the_driver_runs_on_its_own_file_then_a_plain_write_is_manual(make_driver, tmp_path):
    from rclpy.parameter import Parameter
    node = make_driver(robot_id='r1', calibration_file=write(tmp_path, 'r1'))
    assert node.calibration_status.startswith('loaded ')
    v = node.calibration.status_values()
    assert v[names.DRIVER_KEY_CALIBRATION_ID] == '3f2a9c' and v[names.DRIVER_KEY_ROBOT_ID] == 'r1'
    assert node.controller.switch_record.tolist() == [0.0201, 0.0490]
    assert v[names.DRIVER_KEY_IN_CALIBRATED_REGION] == names.FLAG_UNKNOWN   # not homed
    assert v[names.DRIVER_KEY_SWITCH_DRIFT] == '' and v[names.DRIVER_KEY_INDEX_SLIP] == [0, 0]

    result, = node.set_parameters([Parameter(names.P_HOME_POSITION, value=[0.70, 2.44])])
    assert result.successful, result.reason
    assert node.value(names.P_CALIBRATION_ID) == names.CALIBRATION_MANUAL
    assert node.value(names.P_CALIBRATION_SWITCH_TO_INDEX) == []
    assert node.value(names.P_CALIBRATED_REGION) == []
    assert node.controller.switch_record is None
    # a foreign record written at run time is refused, nothing changes
    result, = node.set_parameters([Parameter(names.P_CALIBRATION_ROBOT_ID, value='r2')])
    assert not result.successful and 'made on robot r2' in result.reason
    assert node.value(names.P_CALIBRATION_ROBOT_ID) == ''
