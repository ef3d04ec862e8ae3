"""Calibration files: where they go, their format, and atomic writes that are never torn."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from fivebar_calibration.output import persist


def test_default_output_dir_follows_ros_home_and_namespace(tmp_path):
    env = {'HOME': str(tmp_path)}
    assert persist.default_output_dir('/', env) == tmp_path / '.ros' / 'fivebar_calibration'
    env['ROS_HOME'] = str(tmp_path / 'rh')
    assert persist.default_output_dir('/robot1', env) == \
        tmp_path / 'rh' / 'fivebar_calibration' / 'robot1'
    assert persist.output_dir('~/x', '/', env) == Path('~/x').expanduser()
    assert persist.output_dir('', '/', env) == tmp_path / 'rh' / 'fivebar_calibration'


def test_atomic_write_replaces_whole_and_leaves_no_temp_file(tmp_path):
    path = tmp_path / 'a' / 'calibration.yaml'
    persist.atomic_write(path, 'old\n')
    persist.atomic_write(path, 'new\n')
    assert path.read_text() == 'new\n'
    assert sorted(p.name for p in path.parent.iterdir()) == ['calibration.yaml']
    assert oct(path.stat().st_mode & 0o777) == oct(persist.FILE_MODE)


WRITER = r'''
import sys
from fivebar_calibration.output import persist
path = sys.argv[1]
big = 'x' * 200000
i = 0
print('ready', flush=True)
while True:
    i += 1
    persist.atomic_write(path, f'version {i}\n' + big + f'\nend {i}\n')
'''


def test_a_writer_killed_at_random_moments_never_leaves_a_torn_file(tmp_path):
    path = tmp_path / 'calibration.yaml'
    persist.atomic_write(path, 'version 0\nend 0\n')
    rng_delays = [0.003 * (k % 7 + 1) for k in range(12)]
    for delay in rng_delays:
        proc = subprocess.Popen([sys.executable, '-c', WRITER, str(path)],
                                stdout=subprocess.PIPE, env=dict(os.environ))
        assert proc.stdout.readline().strip() == b'ready'
        time.sleep(delay)  # a random moment to kill the writer: the point of the test
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        lines = path.read_text().splitlines()
        first, last = lines[0], lines[-1]
        assert first.startswith('version ') and last == 'end ' + first.split()[1]


def test_calibration_yaml_is_a_params_file_the_driver_loads(tmp_path):
    text = persist.calibration_yaml('/fivebar_driver', [0.73, 2.42], [0.0249, 0.0699, 0.0999],
                                    comment={'method': 'nlr'})
    data = yaml.safe_load(text)
    params = data['fivebar_driver']['ros__parameters']
    assert params == {'home_position': [0.73, 2.42], 'link_lengths': [0.0249, 0.0699, 0.0999],
                      'link_lengths_extended': []}
    assert '# method: nlr' in text
    ns = yaml.safe_load(persist.calibration_yaml('/robot1/fivebar_driver', [0.7, 2.4],
                                                 [0.025, 0.07, 0.1], [0.025, 0.07, 0.07, 0.1,
                                                                      0.1]))
    assert list(ns) == ['/robot1/fivebar_driver']
    path = tmp_path / 'c.yaml'
    persist.atomic_write(path, text)
    assert persist.load_calibration_yaml(path, '/fivebar_driver')['home_position'] == [0.73, 2.42]
    params_mod = pytest.importorskip('fivebar_driver.control.params')
    cal_file = pytest.importorskip('fivebar_driver.control.calibration_file')
    found = cal_file.load_calibration_file(
        str(path), cal_file.section_names('fivebar_driver', '/'), params_mod.GeometryBounds(),
        {'home_position': [0.785, 2.356], 'link_lengths': [0.025, 0.07, 0.1],
         'link_lengths_extended': []})
    assert found['home_position'] == [0.73, 2.42]


def test_history_copy_run_folder_and_latest_link(tmp_path):
    main, copy = persist.write_calibration(tmp_path, 'a: 1\n', '20250101T000000.000000Z')
    assert main == tmp_path / 'calibration.yaml' and main.read_text() == copy.read_text()
    assert copy.parent.name == 'history'
    run = persist.run_dir(tmp_path, '20250101T000000.000000Z')
    persist.mark_latest(tmp_path, run)
    persist.mark_latest(tmp_path, run)
    assert (tmp_path / 'latest').resolve() == run.resolve()


def test_provenance_helpers():
    commit = persist.git_commit()
    assert commit == 'unknown' or len(commit.split('-')[0]) == 40
    assert persist.git_commit('/') == 'unknown' or persist.git_commit('/')
    a = persist.config_hash({'grid_size': 7, 'half_width': 0.025})
    assert a == persist.config_hash({'half_width': 0.025, 'grid_size': 7}) and len(a) == 16
    assert a != persist.config_hash({'grid_size': 8, 'half_width': 0.025})
    assert persist.to_jsonable({'x': float('nan'), 'p': Path('/a')}) == {'x': None, 'p': '/a'}
