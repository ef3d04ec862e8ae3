"""The sweep practice's results where people read them: the console (``report.table_text``),
report.md, report.json and ``identify`` on the run's sweep show the same reversal error,
drift and pass-to-pass spread, below the position-error table; a held-out error far above the
noise floor is a warning in each. In-process against tests/fake_rig.py (``PracticeRig`` adds
backlash and a sensor drift)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from fake_rig import PAPER_EXPERIMENT, FakeRig
from ident_helpers import paper_grid, run_main, simulate_sweep
from test_sweep_practice import PracticeRig

from fivebar_calibration import settings as cfg
from fivebar_calibration.cli import identify as identify_cli
from fivebar_calibration.formats.sweep_csv import write_sweep
from fivebar_calibration.output import persist, report
from fivebar_calibration.run import record as run_record
from fivebar_calibration.run.procedure import Procedure
from fivebar_calibration.run.progress import Run
from fivebar_calibration.states import DONE
from fivebar_calibration.sweep.plan import serpentine


def calibrate(tmp_path, rig: FakeRig, **kw) -> tuple[Run, dict]:
    base = dict(grid_size=4, samples_per_point=10, verify_points=4, output_dir=str(tmp_path),
                plots=False, settle_time=0.0)
    base.update(kw)
    run = Run(cfg.Settings(**base), persist.utc_stamp(), persist.iso_now())
    Procedure(rig, run, node='/fivebar_calibration').run_all()
    result = run.outcome
    assert result['state'] == DONE, result['message']
    return run, result


def where_people_read(run: Run, result: dict) -> dict[str, str]:
    """The console's text, report.md, and identify's text on the run's sweep file."""
    p = run_main(identify_cli.main, '--input', str(run.run_dir / persist.SWEEP_FILE))
    assert p.returncode == 0, p.stderr
    return {'console': report.table_text(result),
            'report.md': (run.run_dir / persist.REPORT_MD).read_text(),
            'identify': p.stdout}


def expected_lines(practice: dict) -> list[str]:
    """The figures report.json holds, in µm, as each place must show them."""
    out = []
    rev = practice.get('reversal')
    if rev:
        out.append(f'reversal error: mean {rev["mean"] * 1e6:.2f} µm, max '
                   f'{rev["max"] * 1e6:.2f} µm over {len(rev["points"])} points')
    spread = practice.get('repeatability')
    if spread:
        out.append(f'pass-to-pass spread: rms {spread["rms"] * 1e6:.2f} µm, max '
                   f'{spread["max"] * 1e6:.2f} µm')
    drift = practice.get('drift')
    if drift:
        total = ', '.join(f'{v * 1e6:.2f}' for v in drift['total'])
        out.append(f'drift at the reference since {drift["since"]}: {total} µm over '
                   f'{drift["span"]:.1f} s')
    return out


@pytest.fixture(scope='module')
def bidirectional(tmp_path_factory):
    rig = PracticeRig(backlash=(3e-4, 3e-4), sigma=1e-6)
    return calibrate(tmp_path_factory.mktemp('bidirectional'), rig, approach='bidirectional',
                     approach_direction=(1.0, 1.0))


@pytest.fixture(scope='module')
def two_passes(tmp_path_factory):
    rig = PracticeRig(drift=(1.5e-6, -1.0e-6), sigma=1e-7)
    return calibrate(tmp_path_factory.mktemp('passes'), rig, passes=2, drift_correction=True)


@pytest.mark.parametrize('case', ['bidirectional', 'two_passes'])
def test_every_place_shows_the_sweep_practice_of_report_json(request, case):
    run, result = request.getfixturevalue(case)
    practice = json.loads((run.run_dir / persist.REPORT_JSON).read_text())['sweep_practice']
    lines = expected_lines(practice)
    assert len(lines) == (1 if case == 'bidirectional' else 2)
    for place, text in where_people_read(run, result).items():
        for line in lines:
            assert line in text, (place, line, text)


def test_identify_prints_the_practice_below_the_position_error_table(bidirectional):
    out = where_people_read(*bidirectional)['identify'].splitlines()
    header = next(i for i, ln in enumerate(out) if 'position error (mm)' in ln)
    rows = [i for i, ln in enumerate(out) if ln.lstrip().startswith(('before ', 'after nlr'))]
    practice = next(i for i, ln in enumerate(out) if 'reversal error' in ln)
    assert rows == [header + 1, header + 2] and practice > rows[-1]


def test_a_held_out_error_far_above_the_noise_floor_is_warned_everywhere(bidirectional):
    run, result = bidirectional
    ratio = result['verification']['ratio_to_floor']
    assert ratio > run_record.HELD_OUT_FLOOR_RATIO   # the backlash shows in the held-out points
    warning = [w for w in result['warnings'] if w.startswith('held-out mean error')]
    assert len(warning) == 1 and f'{ratio:.1f} x the noise floor' in warning[0]
    assert 'WARNING: held-out error' in result['message']
    data = json.loads((run.run_dir / persist.REPORT_JSON).read_text())
    assert warning[0] in data['warnings']
    places = where_people_read(run, result)
    assert warning[0] in places['console'] and warning[0] in places['report.md']


def test_a_run_inside_the_model_has_no_held_out_warning(tmp_path):
    _, result = calibrate(tmp_path, FakeRig(sigma=1e-6))
    assert result['verification']['ratio_to_floor'] < run_record.HELD_OUT_FLOOR_RATIO
    assert not any(w.startswith('held-out mean error') for w in result['warnings'])
    assert 'sweep practice' not in report.table_text(result)   # a default run has none


def test_the_held_out_threshold():
    floor = 2e-6
    assert run_record.held_out_warning(2.9 * floor, floor) is None
    assert 'warned above 3 x' in run_record.held_out_warning(3.1 * floor, floor)
    assert run_record.held_out_warning(1e-5, None) is None
    assert run_record.held_out_warning(1e-5, 0.0) is None


def test_identify_warns_about_a_cross_validated_error_far_above_the_noise_floor(tmp_path):
    grid = serpentine(paper_grid(7), 7)
    clean = simulate_sweep(PAPER_EXPERIMENT, grid, mode='displacement', noise=1e-6,
                           n_samples=10, rng=np.random.default_rng(3))
    off = simulate_sweep(PAPER_EXPERIMENT, grid, mode='displacement', noise=1e-6,
                         n_samples=10, rng=np.random.default_rng(3))
    meas = off.meas.copy()
    meas[:, 0] += 20e-6 * np.sign(off.dq[:, 0])   # an error no parameter set models
    off = dataclasses.replace(off, meas=meas)
    for name, sweep, warned in (('clean', clean, False), ('off', off, True)):
        path = tmp_path / f'{name}.csv'
        write_sweep(path, sweep)
        p = run_main(identify_cli.main, '--input', str(path), '--kfold', '4')
        assert p.returncode == 0, p.stderr
        assert ('x the noise floor' in p.stdout) is warned, p.stdout
