"""The identify CLI as a user runs it: exit codes, one-line errors, the JSON object."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from ident_helpers import SRC, paper_truth, sweep

from fivebar_calibration.sweep_csv import write_sweep


def run(*args, cwd=None):
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(SRC), env.get('PYTHONPATH', '')])
    return subprocess.run([sys.executable, '-m', 'fivebar_calibration.identify_cli', *args],
                          capture_output=True, text=True, env=env, cwd=cwd, timeout=120)


@pytest.fixture(scope='module')
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp('cli')
    good = d / 'good.csv'
    write_sweep(good, sweep('displacement', noise=1e-5, seed=1, true=paper_truth(True)))
    few = d / 'few.csv'
    write_sweep(few, sweep('absolute', noise=1e-5).subset([0, 27, 63]))
    bad = d / 'bad.csv'
    bad.write_text(good.read_text().replace('meas_x', 'mx'))
    nanf = d / 'nan.csv'
    lines = good.read_text().splitlines()
    lines[-1] = ','.join(lines[-1].split(',')[:5] + ['nan'] + lines[-1].split(',')[6:])
    nanf.write_text('\n'.join(lines) + '\n')
    nominal = d / 'nominal.yaml'
    nominal.write_text('fivebar_driver:\n  ros__parameters:\n'
                       '    home_position: [0.7853981633974483, 2.356194490192345]\n'
                       '    link_lengths: [0.025, 0.07, 0.1]\n')
    badyaml = d / 'bad.yaml'
    badyaml.write_text('home_position: [1, 2, 3]\n')
    return {'good': good, 'few': few, 'bad': bad, 'nan': nanf, 'nominal': nominal,
            'badyaml': badyaml}


def _one_error_line(proc, code=2):
    assert proc.returncode == code, proc.stderr
    assert 'Traceback' not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith('identify: error: ')
    return lines[0]


def test_human_table(files):
    p = run('--input', str(files['good']), '--method', 'both', '--params', 'home+lengths')
    assert p.returncode == 0, p.stderr
    out = p.stdout
    for text in ('nlr (gn', 'iterative (E_G', 'before', 'after nlr', 'after iterative',
                 'identified: home_position', 'condition number', 'chi-square', 'mm'):
        assert text in out, text


def test_json_object(files):
    p = run('--input', str(files['good']), '--params', 'home+lengths', '--json', '--method',
            'both')
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    for key in ('success', 'methods', 'home_position', 'link_lengths', 'ci95', 'covariance',
                'iterations', 'before', 'after', 'condition_number', 'input'):
        assert key in d, key
    assert d['success'] is True
    assert set(d['ci95']) == {'theta10', 'theta20', 'e', 'l1', 'l2'}
    assert np.asarray(d['covariance']).shape == (5, 5)
    assert set(d['methods']) == {'nlr', 'iterative'}
    assert abs(d['home_position'][0] - paper_truth(True).theta10) < 2e-3


def test_kfold_and_nominal_flags(files):
    p = run('--input', str(files['good']), '--nominal', str(files['nominal']), '--kfold', '4',
            '--json', '--params', 'home+lengths', '--mode', 'displacement')
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d['validation']['scheme'] == 'kfold' and d['validation']['success']


def test_refusal_exit_1(files):
    p = run('--input', str(files['few']), '--params', 'home+lengths')
    assert p.returncode == 1
    assert 'REFUSED' in p.stdout and 'too few points' in p.stdout
    pj = run('--input', str(files['few']), '--params', 'home+lengths', '--json')
    assert pj.returncode == 1 and json.loads(pj.stdout)['success'] is False


@pytest.mark.parametrize('key, args, text', [
    ('bad', (), 'missing column(s) meas_x'),
    ('nan', (), 'meas_x is not finite'),
    ('good', ('--method', 'kalman'), 'invalid choice'),
    ('good', ('--params', 'everything'), 'invalid choice'),
    ('good', ('--frobnicate',), 'unrecognized arguments'),
    ('good', ('--kfold', '1'), '--kfold'),
    ('good', ('--nominal', '/nonexistent.yaml'), 'cannot read'),
    ('good', ('--nominal', 'BADYAML'), 'home_position must be a list of 2'),
])
def test_bad_files_and_flags(files, key, args, text):
    args = tuple(str(files['badyaml']) if a == 'BADYAML' else a for a in args)
    line = _one_error_line(run('--input', str(files[key]), *args))
    assert text in line


def test_missing_input_and_help(tmp_path):
    line = _one_error_line(run('--input', str(tmp_path / 'none.csv')))
    assert 'cannot read' in line
    assert 'required' in _one_error_line(run())
    h = run('-h')
    assert h.returncode == 0 and '--params' in h.stdout and h.stderr == ''


def test_installed_entry_point(files):
    # the console script colcon installs (lib/fivebar_calibration/identify), when built
    prefix = os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
    exe = next((os.path.join(p, 'lib', 'fivebar_calibration', 'identify') for p in prefix
                if os.path.exists(os.path.join(p, 'lib', 'fivebar_calibration', 'identify'))),
               None)
    if exe is None:
        pytest.skip('workspace not built')
    p = subprocess.run([exe, '--input', str(files['good']), '--json'], capture_output=True,
                       text=True, timeout=120)
    if 'No module named' in p.stderr:
        pytest.skip('workspace built before the identification modules existed')
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)['success'] is True
