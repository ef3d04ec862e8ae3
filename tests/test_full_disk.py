"""A disk that fills up while a run persists: the run fails cleanly (rolled back, the old
calibration.yaml as it was) and its record, the console's ``files:`` list included, names only
the files that were written. In-process against tests/fake_rig.py, the disk made full by
making every atomic write from the persisting state on fail as a full disk does (ENOSPC)."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest
from fake_rig import FakeRig

from fivebar_calibration import settings as cfg
from fivebar_calibration.output import persist, report
from fivebar_calibration.run.procedure import Procedure
from fivebar_calibration.run.progress import Run
from fivebar_calibration.states import FAILED, PERSISTING

NOMINAL_GEOMETRY = FakeRig().geometry


def run_with_full_disk(tmp_path, monkeypatch, full) -> tuple[Run, dict, FakeRig]:
    """One run whose atomic writes of the files ``full(path)`` says fail with ENOSPC once it
    reaches the persisting state."""
    real = persist.atomic_write

    def atomic_write(path, data):
        if full(Path(path)):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real(path, data)

    def progress(_run, state, _message, _throttle):
        if state == PERSISTING:
            monkeypatch.setattr(persist, 'atomic_write', atomic_write)

    (tmp_path / persist.CALIBRATION_FILE).write_text('# the calibration before this run\n')
    s = cfg.Settings(grid_size=4, samples_per_point=10, verify_points=4,
                     output_dir=str(tmp_path), plots=False, settle_time=0.0)
    run = Run(s, persist.utc_stamp(), persist.iso_now())
    rig = FakeRig()
    Procedure(rig, run, node='/fivebar_calibration', progress=progress).run_all()
    return run, run.outcome, rig


def listed(result: dict) -> dict[str, Path]:
    return {k: Path(v) for k, v in (result.get('files') or {}).items()}


@pytest.mark.parametrize('which', ['every file', 'the reports only'])
def test_a_full_disk_lists_only_the_files_written(tmp_path, monkeypatch, which):
    full = (lambda p: True) if which == 'every file' else \
        (lambda p: p.name in (persist.REPORT_MD, persist.REPORT_JSON))
    run, result, rig = run_with_full_disk(tmp_path, monkeypatch, full)
    assert result['state'] == FAILED and result['rolled_back'], result['message']
    assert 'cannot write the calibration files' in result['message']
    assert rig.geometry == NOMINAL_GEOMETRY
    files = listed(result)
    assert files, 'the sweep file was written before the disk filled up'
    missing = [k for k, p in files.items() if not p.exists()]
    assert not missing, missing
    assert 'report_md' not in files and 'report_json' not in files
    # nor is a report of either attempt left in the run's folder
    assert not (run.run_dir / persist.REPORT_MD).exists()
    assert not (run.run_dir / persist.REPORT_JSON).exists()
    # the console's files: list is the record's
    text = report.table_text(result)
    shown = text.split('\nfiles:\n', 1)[1].splitlines()
    assert [ln.split(': ', 1)[0].strip() for ln in shown if ln.strip()] == list(files)
    assert persist.REPORT_MD not in text and persist.REPORT_JSON not in text
    if which == 'every file':
        assert (tmp_path / persist.CALIBRATION_FILE).read_text() == \
            '# the calibration before this run\n'
        assert 'calibration_yaml' not in files


def test_a_failed_run_with_room_on_the_disk_lists_its_reports(tmp_path, monkeypatch):
    # the same run with only calibration.yaml refused: its reports are written and listed
    _, result, _ = run_with_full_disk(tmp_path, monkeypatch,
                                      lambda p: p.name == persist.CALIBRATION_FILE)
    assert result['state'] == FAILED
    files = listed(result)
    assert files['report_md'].exists() and files['report_json'].exists()
    assert all(p.exists() for p in files.values())


def test_a_disk_full_at_the_runs_own_copy_leaves_the_old_calibration_yaml(tmp_path, monkeypatch):
    # the run folder's calibration.yaml is written before the one the driver loads at start
    def own_copy(p: Path) -> bool:
        return p.name == persist.CALIBRATION_FILE and p.parent != tmp_path
    _, result, _ = run_with_full_disk(tmp_path, monkeypatch, own_copy)
    assert result['state'] == FAILED and result['rolled_back']
    assert (tmp_path / persist.CALIBRATION_FILE).read_text() == \
        '# the calibration before this run\n'
    assert 'calibration_yaml' not in listed(result)
    assert all(p.exists() for p in listed(result).values())
