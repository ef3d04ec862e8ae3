"""A run with ``adopt false`` says what it left: ``latest`` points at its folder, which holds
no calibration.yaml, and the output folder's calibration.yaml is the last adopted one (in-process
against the fake rig)."""

from __future__ import annotations

import os

from fake_rig import FakeRig

from fivebar_calibration import settings as cfg
from fivebar_calibration.output import persist
from fivebar_calibration.run.procedure import Procedure
from fivebar_calibration.run.progress import Run


def calibrate(out, **kw):
    s = cfg.Settings(grid_size=4, samples_per_point=10, verify_points=4, output_dir=str(out),
                     plots=False, settle_time=0.0, **kw)
    run = Run(s, persist.utc_stamp(), persist.iso_now())
    Procedure(FakeRig(), run, node='/fivebar_calibration').run_all()
    result = run.outcome
    assert result['success'], result['message']
    return run, result


def latest(run: Run) -> str:
    return os.path.realpath(run.base / persist.LATEST_LINK)


def test_a_run_not_adopted_says_it_wrote_no_calibration_file(tmp_path):
    run, result = calibrate(tmp_path, adopt=False)
    assert not result['adopted']
    assert latest(run) == os.path.realpath(run.folder)
    assert not (run.folder / persist.CALIBRATION_FILE).exists()
    assert 'calibration_yaml' not in result['files']
    assert 'this run wrote no calibration.yaml; none has been adopted yet' in result['message']
    assert result['message'] in (run.folder / persist.REPORT_MD).read_text()


def test_with_a_calibration_in_the_output_folder_it_names_the_one_that_stays(tmp_path):
    kept = tmp_path / persist.CALIBRATION_FILE   # an earlier adopted run's
    kept.write_text('# the last adopted calibration\n')
    run, result = calibrate(tmp_path, adopt=False)
    assert f'this run wrote no calibration.yaml; {kept} keeps the last adopted one' in \
        result['message']
    assert kept.read_text() == '# the last adopted calibration\n'
    assert latest(run) == os.path.realpath(run.folder)
