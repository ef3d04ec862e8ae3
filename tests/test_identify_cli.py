"""The identify CLI as a user runs it: exit codes, one-line errors, the JSON object."""

import dataclasses
import json
import os
import subprocess

import numpy as np
import pytest
from ident_helpers import FOUR_LINKS, paper_grid, paper_truth, run_main, scaled, sweep

from fivebar_calibration.cli import identify as identify_cli
from fivebar_calibration.formats.sweep_csv import write_sweep
from fivebar_calibration.identification import DEFAULT_PARAM_SET
from fivebar_calibration.identification.study import simulate_sweep
from fivebar_calibration.sweep.record import make_meta
from fivebar_interfaces_py.model import kinematics as kin


def run(*args, cwd=None):
    """``identify`` in this process (test_installed_entry_point runs the executable)."""
    return run_main(identify_cli.main, *args, cwd=cwd)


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
                       f'    home_position: {kin.NOMINAL.home.tolist()}\n'
                       f'    link_lengths: {kin.NOMINAL.link_lengths.tolist()}\n')
    badyaml = d / 'bad.yaml'
    badyaml.write_text('home_position: [1, 2, 3]\n')
    ext_set = d / 'ext_set.csv'
    sw = sweep('displacement', noise=1e-5, seed=1, true=paper_truth(True))
    sw = dataclasses.replace(sw, meta=make_meta('displacement', noise_sigma=sw.meta['noise_sigma'],
                                                 param_set='extended'))
    write_sweep(ext_set, sw)
    return {'good': good, 'few': few, 'bad': bad, 'nan': nanf, 'nominal': nominal,
            'badyaml': badyaml, 'ext_set': ext_set}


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
    # the console script colcon installs (lib/fivebar_calibration/identify)
    prefix = os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
    exe = next((os.path.join(p, 'lib', 'fivebar_calibration', 'identify') for p in prefix
                if os.path.exists(os.path.join(p, 'lib', 'fivebar_calibration', 'identify'))),
               None)
    assert exe is not None, 'identify not installed: colcon build, then source scripts/env.sh'
    p = subprocess.run([exe, '--input', str(files['good']), '--json'], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)['success'] is True


# -- one default parameter set, recorded in the file (issue 14 item 3) ----------------------------

def test_default_param_set_is_the_registry_one(files):
    d = json.loads(run('--input', str(files['good']), '--json').stdout)
    assert d['param_set'] == DEFAULT_PARAM_SET == 'home+lengths'


def test_the_file_param_set_line_is_used_unless_params_is_given(files):
    assert '# param_set: extended' in files['ext_set'].read_text().splitlines()
    d = json.loads(run('--input', str(files['ext_set']), '--json').stdout)
    assert d['param_set'] == d['identified_set'] == 'extended'
    assert set(d['ci95']) == {'theta10', 'theta20', 'e', 'l11', 'l12', 'l21', 'l22', 'rotation'}
    d = json.loads(run('--input', str(files['ext_set']), '--json', '--params', 'home').stdout)
    assert d['param_set'] == 'home' and set(d['ci95']) == {'theta10', 'theta20'}


def test_an_unknown_param_set_in_the_file_is_a_bad_file(files, tmp_path):
    bad = tmp_path / 'bad_set.csv'
    bad.write_text(files['ext_set'].read_text().replace('# param_set: extended',
                                                         '# param_set: everything'))
    line = _one_error_line(run('--input', str(bad)))
    assert "param_set 'everything'" in line and 'home+lengths' in line


# -- the adequacy verdict phrased with this command's flag (issue 14 item 2) ----------------------

@pytest.fixture(scope='module')
def unmodelled(tmp_path_factory):
    # four different links and a rotated frame: home+lengths leaves far more than the noise
    path = tmp_path_factory.mktemp('adequacy') / 'four_links.csv'
    write_sweep(path, simulate_sweep(FOUR_LINKS, paper_grid(), mode='absolute', noise=2e-6,
                                     rotation=5e-4, rng=np.random.default_rng(1)))
    return path


def test_inadequate_model_warns_with_the_params_flag(unmodelled):
    p = run('--input', str(unmodelled), '--params', 'home+lengths')
    assert p.returncode == 0, p.stderr
    warn = [w for w in p.stderr.splitlines() if 'inadequate' in w]
    assert len(warn) == 1 and warn[0].startswith('identify: warning: ')
    assert warn[0].endswith('try --params extended')
    pj = run('--input', str(unmodelled), '--params', 'home+lengths', '--json')
    d = json.loads(pj.stdout)
    assert d['adequacy']['adequate'] is False
    assert d['adequacy']['suggested_param_set'] == 'extended'
    assert any(a.endswith('try --params extended') for a in d['advice'])
    assert 'try --params extended' in pj.stderr
    ok = run('--input', str(unmodelled), '--params', 'extended', '--json')
    assert json.loads(ok.stdout)['advice'] == [] and 'inadequate' not in ok.stderr


def test_refusal_advises_the_smaller_set_with_the_params_flag(files):
    p = run('--input', str(files['few']), '--params', 'home+lengths')
    assert p.returncode == 1
    assert 'identify: warning: the points cannot identify home+lengths; try --params home' \
        in p.stderr


# -- unit and header mistakes: named, exit 2 (issue 14 item 7) ------------------------------------

@pytest.fixture(scope='module')
def clean():
    return sweep('displacement', noise=1e-5, seed=3, true=paper_truth(True))


@pytest.mark.parametrize('scale, text', [
    (dict(meas=1e3), 'meas_x, meas_y are 996 x what the targets imply: mm instead of m?'),
    (dict(meas=1e3, std=1e3), 'meas_x, meas_y are 996 x'),
    (dict(targets=1e3, meas=1e3, std=1e3), 'target_x, target_y are implausible'),
    (dict(dq=180 / np.pi), 'dq1, dq2 are 57.3 x what the targets imply: deg instead of rad?'),
])
def test_unit_mistakes_are_named_and_exit_2(clean, tmp_path, scale, text):
    path = tmp_path / 'units.csv'
    write_sweep(path, scaled(clean, **scale))
    line = _one_error_line(run('--input', str(path)))
    assert text in line
    assert 'mm instead of m' in line or 'deg instead of rad' in line


def test_all_columns_in_mm_name_the_unit(clean, tmp_path):
    path = tmp_path / 'all_mm.csv'
    write_sweep(path, scaled(clean, targets=1e3, meas=1e3, std=1e3))
    line = _one_error_line(run('--input', str(path)))
    assert 'mm instead of m' in line and 'unreachable' not in line


def test_file_without_meta_lines_needs_the_mode_flag(files, tmp_path):
    bare = tmp_path / 'bare.csv'
    bare.write_text('\n'.join(k for k in files['good'].read_text().splitlines()
                              if not k.startswith('#')) + '\n')
    line = _one_error_line(run('--input', str(bare)))
    assert line == (f'identify: error: {bare}: the file has no measurement mode (# mode: line); '
                    'give --mode displacement or --mode absolute')
    p = run('--input', str(bare), '--mode', 'displacement')
    assert p.returncode == 0, p.stderr
    assert "no nominal_* lines: the paper's nominal model is assumed" in p.stderr
    assert 'before' in p.stdout and 'mode unknown' not in p.stdout
