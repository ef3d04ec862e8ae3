"""The calibrated region is where the robot swept, in the frame of the ``corrected_pose`` the
driver reports once calibrated: in-process, the procedure against the fake rig (the paper
experiment's robot, whose nominal targets lie millimetres from where it really went).

The driver compares ``calibrated_region`` with ``corrected_pose``, which comes from the adopted
(calibrated) model; so the record's box, the predicted-accuracy map's region and its zero
point must all be in that frame, not the nominal model's.
"""

from __future__ import annotations

import numpy as np
import pytest
from fake_rig import PAPER_EXPERIMENT, FakeRig

from fivebar_calibration import settings as cfg
from fivebar_calibration.output import persist
from fivebar_calibration.rig.rules import bounding_box
from fivebar_calibration.run.procedure import Procedure
from fivebar_calibration.run.progress import Run
from fivebar_driver.control import calibration_record
from fivebar_interfaces_py.contract import names
from fivebar_interfaces_py.model import kinematics
from fivebar_interfaces_py.model.kinematics import FiveBarParams

#: m: how far the calibrated model may put a swept point from the truth (the fit's error,
#: a few µm here) plus margin; the nominal targets are ~7 mm off on this robot
CLOSE = 2e-4


@pytest.fixture(scope='module')
def calibrated(tmp_path_factory):
    """One calibration of the paper experiment's robot (both tests read it)."""
    s = cfg.Settings(grid_size=5, samples_per_point=10, verify_points=4,
                     output_dir=str(tmp_path_factory.mktemp('runs')), plots=False,
                     settle_time=0.0)
    rig = FakeRig()
    run = Run(s, persist.utc_stamp(), persist.iso_now())
    Procedure(rig, run, node='/fivebar_calibration').run_all()
    assert run.outcome['success'], run.outcome['message']
    return rig, run


def adopted_model(rig: FakeRig) -> FiveBarParams:
    g = rig.geometry
    return FiveBarParams.from_parameters(g[names.P_HOME_POSITION], g[names.P_LINK_LENGTHS],
                                         g[names.P_LINK_LENGTHS_EXTENDED])


def test_the_recorded_region_is_the_box_the_robot_swept_and_its_poses_read_inside(calibrated):
    rig, run = calibrated
    dq = run.planned.dq
    truly_swept = kinematics.forward(PAPER_EXPERIMENT.home + dq, PAPER_EXPERIMENT).values
    nominal_box = np.array(bounding_box(run.planned.points))
    true_box = np.array(bounding_box(truly_swept))
    assert np.max(np.abs(nominal_box - true_box)) > 5e-3   # the case that matters
    region = rig.record[names.P_CALIBRATED_REGION]
    assert np.max(np.abs(np.array(region) - true_box)) < CLOSE, (region, true_box)
    assert run.result['calibration_record'][names.P_CALIBRATED_REGION] == region
    # the driver's in_calibrated_region at each swept pose, from its corrected_pose
    model = adopted_model(rig)
    corrected = kinematics.forward(model.home + dq, model).values
    states = {calibration_record.region_state(region, xy) for xy in corrected}
    assert states == {names.FLAG_TRUE}
    # a nominal target beyond the swept area (the nominal grid's far corner) reads outside
    far = run.planned.points[np.argmax(run.planned.points[:, 1])]
    assert far[1] > true_box[3] + 3e-3
    assert calibration_record.region_state(region, far) == names.FLAG_FALSE


def test_the_predicted_accuracy_map_is_in_the_calibrated_frame(calibrated):
    rig, run = calibrated
    amap = run.accuracy_map
    truly_swept = kinematics.forward(PAPER_EXPERIMENT.home + run.planned.dq,
                                     PAPER_EXPERIMENT).values
    # the region the figures average over: the swept points, not the nominal targets
    assert np.max(np.linalg.norm(amap.region - truly_swept, axis=1)) < CLOSE
    # the zero point (home, where the interferometer was zeroed) is the centre sweep point
    gap = np.min(np.linalg.norm(amap.region - amap.zero_point, axis=1))
    assert gap < 1e-6, gap
    # the lattice nodes counted as 'calibrated region' lie inside the swept box
    xx, yy = np.meshgrid(amap.space.xs, amap.space.ys)
    inside = np.column_stack([xx[amap.inside], yy[amap.inside]])
    lo, hi = truly_swept.min(axis=0) - CLOSE, truly_swept.max(axis=0) + CLOSE
    assert inside.size and np.all((inside >= lo) & (inside <= hi))
    fig = run.result['predicted_accuracy']
    assert 'swept' in fig['region']
