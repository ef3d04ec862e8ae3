"""Every run folder has its report.json and report.md from the first stage on: rewritten at
each stage while the run goes on, then with the outcome. So a run whose process is killed
(SIGKILL writes nothing at the end) leaves a report saying how far it got. In-process against
the fake rig: the report on disk is read at each stage's first progress message, which is what
a kill at that moment would leave."""

from __future__ import annotations

import json

from fake_rig import FakeRig

from fivebar_calibration import settings as cfg
from fivebar_calibration.output import persist
from fivebar_calibration.run.procedure import Procedure
from fivebar_calibration.run.progress import Run
from fivebar_calibration.run.repeatability import REPEATING, Repeatability
from fivebar_calibration.states import DONE, FINAL, PREPARING, STATES


def reports(run: Run) -> tuple[dict, str] | None:
    folder = run.run_dir
    if folder is None or not (folder / persist.REPORT_JSON).exists():
        return None
    return (json.loads((folder / persist.REPORT_JSON).read_text()),
            (folder / persist.REPORT_MD).read_text())


def watch(seen: dict):
    def progress(r, state, message, throttle):
        if state not in seen:
            seen[state] = reports(r)
    return progress


def test_a_calibration_run_leaves_a_report_at_every_stage(tmp_path):
    s = cfg.Settings(grid_size=4, samples_per_point=10, verify_points=4,
                     output_dir=str(tmp_path), plots=False, settle_time=0.0)
    run = Run(s, persist.utc_stamp(), persist.iso_now())
    seen: dict = {}
    Procedure(FakeRig(), run, node='/fivebar_calibration', progress=watch(seen)).run_all()
    assert seen.pop(PREPARING) is None     # no folder yet: nothing to report in
    stages = [st for st in STATES if st != PREPARING and st not in FINAL]
    assert set(seen) >= set(stages), seen.keys()
    for stage in stages:
        doc, md = seen[stage]
        assert doc['state'] == stage and doc['success'] is False and doc['finished'] is False
        assert doc['message'].startswith(f'did not finish: {stage} was under way'), doc
        assert doc['run'] == run.stamp and doc['message'] in md
    # the measurements done by then are counted
    assert seen['identifying'][0]['rows'] == 16
    done = run.total - s.verify_points       # the held-out points after adoption are to come
    assert f'({done} of {run.total} measurements done)' in seen['identifying'][0]['message']
    # then the outcome replaces it
    doc, md = reports(run)
    assert doc['state'] == DONE and doc['success'] and 'finished' not in doc
    assert 'did not finish' not in md


def test_a_repeatability_run_leaves_a_report_while_it_homes(tmp_path):
    s = cfg.Settings(samples_per_point=20, output_dir=str(tmp_path), settle_time=0.0,
                     repeat_count=3, repeat_excursion=0.05)
    run = Run(s, persist.utc_stamp(), persist.iso_now())
    seen: dict = {}
    Repeatability(FakeRig(), run, node='/fivebar_calibration', progress=watch(seen)).run_all()
    doc, md = seen[REPEATING]
    assert doc['kind'] == 'repeatability' and doc['state'] == REPEATING
    assert doc['message'].startswith('did not finish: repeatability was under way (0 of 3 '
                                     'homings done)') and doc['message'] in md
    doc, _ = reports(run)
    assert doc['state'] == DONE and 'finished' not in doc
