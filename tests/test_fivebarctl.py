"""``fivebarctl``: every service, parameter read and write and status the README shows, from a
venv install with no ``ros2`` command.

The pure part (``ctl_values``: values read as ``ros2 param set`` reads them, printed so that
they read back, messages as data) in-process; the command as a user runs it: the installed
executable, found on PATH through ``scripts/env.sh``, against the installed nodes in processes
of their own, each test in its own ROS domain.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest
from geometry_msgs.msg import PoseStamped
from rig import Calibration, start_rig
from rosutil import executable, ros_env

from fivebar_calibration.cli import ctl_values as cv
from fivebar_calibration.cli import outcome as co
from fivebar_interfaces_py.contract import names

ROOT = Path(__file__).resolve().parents[1]


# -- values (pure) ------------------------------------------------------------------------------

@pytest.mark.parametrize('text, declared, want', [
    ('true', cv.NOT_SET, (cv.BOOL, True)),
    ('3', cv.DOUBLE, (cv.INTEGER, 3)),            # strict, as rclpy: the node refuses it
    ('0.5', cv.DOUBLE, (cv.DOUBLE, 0.5)),
    ('1e-5', cv.DOUBLE, (cv.DOUBLE, 1e-5)),       # a number, though YAML 1.1 reads a string
    ('[1e-5, 2.0]', cv.NOT_SET, (cv.DOUBLE_ARRAY, [1e-5, 2.0])),
    ('[0.7, 2.4]', cv.DOUBLE_ARRAY, (cv.DOUBLE_ARRAY, [0.7, 2.4])),
    ('[1, 2]', cv.DOUBLE_ARRAY, (cv.INTEGER_ARRAY, [1, 2])),
    ('[true, false]', cv.NOT_SET, (cv.BOOL_ARRAY, [True, False])),
    ('[]', cv.DOUBLE_ARRAY, (cv.DOUBLE_ARRAY, [])),   # no type of its own: the declared one
    ('[]', cv.NOT_SET, (cv.BOOL_ARRAY, [])),
    ('[1, a]', cv.NOT_SET, (cv.STRING, '[1, a]')),
    ('refuse', cv.STRING, (cv.STRING, 'refuse')),
    ("'1'", cv.STRING, (cv.STRING, '1')),           # quoted: a string
    ('', cv.STRING, (cv.STRING, '')),
    ('[0.7', cv.NOT_SET, (cv.STRING, '[0.7')),
])
def test_values_are_read_as_ros2_param_set_reads_them(text, declared, want):
    assert cv.parse_value(text, declared) == want


@pytest.mark.parametrize('value', [True, 3, 0.1, 2.356194490192345, [0.785398, 2.356194], [],
                                   [1, 2], ['a', 'b'], '', 'manual', 'true', '12', 'a b'])
def test_printed_values_read_back_as_the_same_value(value):
    _, back = cv.parse_value(cv.format_value(value))
    assert back == value and type(back) is type(value)


def test_a_refused_type_gets_the_spelling_that_works():
    assert cv.type_hint('10', cv.INTEGER, cv.DOUBLE) == ' (write 10.0 for a double)'
    assert cv.type_hint('[1, 2]', cv.INTEGER_ARRAY, cv.DOUBLE_ARRAY) == \
        ' (write [1.0, 2.0] for a double[])'
    assert cv.type_hint('0.5', cv.DOUBLE, cv.DOUBLE) == ''
    assert 'did you mean grid_size' in cv.close_names('gird_size', ['grid_size', 'plan'])
    assert cv.close_names('zzz', ['grid_size']) == ''


def test_messages_become_plain_data():
    msg = PoseStamped()
    msg.header.frame_id = names.BASE_FRAME
    msg.pose.position.x = 0.025
    data = cv.message_data(msg)
    assert data['header']['frame_id'] == names.BASE_FRAME
    assert data['pose']['position'] == {'x': 0.025, 'y': 0.0, 'z': 0.0}
    assert json.loads(json.dumps(data)) == data
    assert cv.status_text('/d', b'\x01', 'not homed', [('state', 'unhomed'), ('fault', '')]) == \
        '/d: WARN: not homed\n  state: unhomed\n  fault:'


# -- the command --------------------------------------------------------------------------------

def test_env_sh_puts_fivebarctl_on_path():
    script = f'source {ROOT / "scripts" / "env.sh"} && command -v fivebarctl && fivebarctl -h'
    out = subprocess.run(['bash', '-c', script], capture_output=True, text=True, timeout=60,
                         env={k: v for k, v in os.environ.items() if k != 'PATH'} |
                         {'PATH': '/usr/bin:/bin'})
    assert out.returncode == 0, out.stderr
    path, *usage = out.stdout.splitlines()
    assert path == str(ROOT / 'install' / 'fivebar_calibration' / 'lib' /
                       'fivebar_calibration' / 'fivebarctl')
    text = '\n'.join(usage)
    for command in ('call', 'param', 'status', 'echo', 'nodes'):
        assert command in text


class Ctl:
    """The installed ``fivebarctl`` in this test's ROS domain."""

    def __init__(self, domain: int | None) -> None:
        self.env = ros_env(domain) if domain is not None else dict(os.environ)
        self.exe = str(executable('fivebar_calibration', 'fivebarctl'))

    def __call__(self, *args: str, wait: str = '30') -> subprocess.CompletedProcess:
        proc = subprocess.run([self.exe, *args, '--wait', wait],
                              env=self.env, capture_output=True, text=True, timeout=120,
                              stdin=subprocess.DEVNULL)
        assert 'Traceback' not in proc.stderr, proc.stderr
        return proc


def _line(proc: subprocess.CompletedProcess, code: int) -> str:
    assert proc.returncode == code, (proc.returncode, proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    return lines[0]


@pytest.mark.ros
def test_the_readme_services_parameters_and_status_work_through_fivebarctl(
        spawn, ros, ros_domain, tmp_path):
    start_rig(spawn, out=tmp_path / 'out', cal_extra=('-p', 'grid_size:=3', '-p',
                                                      'verify_points:=1', '-p', 'plots:=false'))
    cal = Calibration(ros)
    ctl = Ctl(ros_domain)

    # the driver's latched ~/status, as ros2 topic echo --once /fivebar_driver/status
    status = ctl('status', '--json')
    assert status.returncode == 0, status.stderr
    values = json.loads(status.stdout)['values']
    assert values[names.DRIVER_KEY_STATE] == names.STATE_UNHOMED
    assert values[names.DRIVER_KEY_IN_CALIBRATED_REGION] == names.FLAG_UNKNOWN

    # a Trigger service: the answer printed, the driver homed
    home = ctl('call', names.DRIVER_NODE, '~/home')
    assert home.returncode == 0, home.stderr
    assert home.stdout.startswith('homed: motor_1 switch-to-index')
    ros.wait(lambda: cal.driver_state() == names.STATE_IDLE, 20, 'the driver idle')
    line = _line(ctl('call', names.DRIVER_NODE, 'hom'), 2)
    assert line.startswith('fivebarctl: /fivebar_driver has no service hom (its Trigger '
                           'services: ') and ' home' in line

    # parameters: read, a write the driver adopts, one it refuses (unchanged), a misspelt name
    got = ctl('param', 'get', names.DRIVER_NODE, names.P_HOME_POSITION)
    assert got.returncode == 0, got.stderr
    assert cv.parse_value(got.stdout.strip())[1] == \
        cal.driver_params(names.P_HOME_POSITION)[names.P_HOME_POSITION]
    new_home = [0.78, 2.35]
    done = ctl('param', 'set', names.DRIVER_NODE, names.P_HOME_POSITION, '[0.78, 2.35]')
    assert done.returncode == 0, done.stderr
    kept = ros.get_parameters(cal.driver, [names.P_HOME_POSITION, names.P_CALIBRATION_ID])
    assert list(kept[names.P_HOME_POSITION]) == new_home
    assert kept[names.P_CALIBRATION_ID] == names.CALIBRATION_MANUAL
    line = _line(ctl('param', 'set', names.DRIVER_NODE, names.P_TIME_SCALE, '10'), 1)
    assert line.startswith('fivebarctl: /fivebar_driver refused: ') and \
        line.endswith('(write 10.0 for a double)'), line
    assert ros.get_parameters(cal.driver, [names.P_TIME_SCALE])[names.P_TIME_SCALE] == 200.0
    cleared = ctl('param', 'set', names.DRIVER_NODE, names.P_CALIBRATION_SWITCH_TO_INDEX, '[]')
    assert cleared.returncode == 0, cleared.stderr
    line = _line(ctl('param', 'get', names.CALIBRATION_NODE, 'gird_size'), 2)
    assert line == ('fivebarctl: /fivebar_calibration has no parameter gird_size '
                    '(did you mean grid_size?)')

    # a calibration: ~/start, its latched ~/result, then ~/cancel with nothing to cancel
    start = ctl('call', names.CALIBRATION_NODE, 'start')
    assert start.returncode == 0, start.stderr
    run = co.run_from_answer(start.stdout.strip())[0]
    cal.result(run)
    result = ctl('echo', f'{names.CALIBRATION_NODE}/result', '--once', '--json')
    assert result.returncode == 0, result.stderr
    record = json.loads(result.stdout)
    assert record['run'] == run and record['success'] and record['adopted'], record['message']
    line = _line(ctl('call', names.CALIBRATION_NODE, 'cancel'), 1)
    assert line == 'fivebarctl: /fivebar_calibration/cancel: no calibration is running'
    pose = ctl('echo', names.CORRECTED_POSE, '--once', '--json')
    assert pose.returncode == 0, pose.stderr
    assert json.loads(pose.stdout)['header']['frame_id'] == names.BASE_FRAME


@pytest.mark.ros
def test_a_node_or_topic_that_is_not_there_is_one_line_and_exit_3(ros_domain):
    ctl = Ctl(ros_domain)
    line = _line(ctl('call', names.DRIVER_NODE, 'home', wait='1'), 3)
    assert line == (f'fivebarctl: node /fivebar_driver not found within 1 s (ROS_DOMAIN_ID '
                    f'{ros_domain}; fivebarctl nodes lists the nodes there)')
    line = _line(ctl('echo', names.CORRECTED_POSE, '--once', wait='1'), 3)
    assert line == f'fivebarctl: no publisher of /corrected_pose within 1 s (ROS_DOMAIN_ID ' \
                   f'{ros_domain})'
    line = _line(ctl('param', 'set', names.DRIVER_NODE, 'home_position', wait='1'), 2)
    assert 'give NAME VALUE pairs' in line
