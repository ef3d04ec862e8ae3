"""Sweep planning and the calibration node's settings (pure: no rclpy)."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from fivebar_calibration import settings as cfg
from fivebar_calibration.sweep import plan as sp
from fivebar_interfaces_py.contract import names
from fivebar_interfaces_py.model import kinematics as kin

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'src' / 'fivebar_calibration' / 'config' / 'calibration.yaml'


def test_default_grid_is_the_papers_experiment():
    plan = sp.make_plan(sp.PlanSpec())
    assert plan.size == 49
    assert plan.description == 'grid 7x7 +-25 mm'
    home = kin.home_point()
    assert np.allclose(plan.points.min(axis=0), home - 0.025)
    assert np.allclose(plan.points.max(axis=0), home + 0.025)
    # the centre point is the home point: zero increments there (paper eq. 7 at home)
    centre = np.argmin(np.linalg.norm(plan.points - home, axis=1))
    assert np.allclose(plan.dq[centre], 0.0, atol=1e-12)


def test_increments_are_nominal_inverse_kinematics_minus_nominal_home():
    plan = sp.make_plan(sp.PlanSpec(grid_size=4))
    q = kin.inverse(plan.points).values
    assert np.allclose(plan.dq, q - kin.NOMINAL.home, atol=1e-15)
    home = np.array([0.7, 2.4])
    assert np.allclose(plan.joint_targets(home), home + plan.dq)
    # forward kinematics of the nominal model puts the nominal targets back
    assert np.allclose(kin.forward(kin.NOMINAL.home + plan.dq).values, plan.points, atol=1e-12)


def test_grid_is_visited_in_boustrophedon_order():
    plan = sp.make_plan(sp.PlanSpec(grid_size=5, half_width=0.02))
    steps = np.linalg.norm(np.diff(plan.points, axis=0), axis=1)
    assert np.allclose(steps, 0.01)  # every move goes to a neighbour
    assert len({tuple(np.round(p, 12)) for p in plan.points}) == 25


def test_unreachable_grid_is_refused_naming_every_bad_point():
    with pytest.raises(sp.PlanError) as err:
        sp.make_plan(sp.PlanSpec(grid_size=7, half_width=0.08))
    reasons = err.value.reasons
    assert len(reasons) >= 2
    assert all('out of reach' in r or 'singularity' in r or 'joint' in r for r in reasons)
    assert str(err.value).startswith(f'{len(reasons)} of 49 planned points cannot be visited')
    assert 'point ' in reasons[0] and ' m: ' in reasons[0]


def test_near_singular_and_out_of_limit_points_are_refused():
    # a point near the outer boundary of the workspace: legs almost stretched out
    far = np.array([[0.0, 0.168]])
    reasons = sp.check_points(far)
    assert len(reasons) == 1 and 'singularity' in reasons[0]
    assert 'out of reach' in sp.check_points(np.array([[0.0, 0.17]]))[0]
    ok = np.array([kin.home_point()])
    assert sp.check_points(ok) == []
    assert 'joint limits' in sp.check_points(ok, joint_lower=[0.9, 0.0],
                                             joint_upper=[2.0, 3.0])[0]


def test_list_plan_checks_pairs_finite_and_duplicates():
    h = kin.home_point()
    pts = [h[0], h[1], h[0] + 0.01, h[1], h[0], h[1]]
    with pytest.raises(sp.PlanError, match='duplicates point 0'):
        sp.make_plan(sp.PlanSpec(kind='list', points=pts))
    with pytest.raises(sp.PlanError, match='x, y pairs'):
        sp.make_plan(sp.PlanSpec(kind='list', points=pts[:3]))
    with pytest.raises(sp.PlanError, match='finite'):
        sp.make_plan(sp.PlanSpec(kind='list', points=[h[0], float('nan')]))
    plan = sp.make_plan(sp.PlanSpec(kind='list', points=pts[:4]))
    assert plan.size == 2 and plan.verify_points.shape == (0, 2)


def test_verification_points_are_held_out_cell_centres():
    spec = sp.PlanSpec(grid_size=8, half_width=0.025, verify_count=9)
    plan = sp.make_plan(spec)
    v = plan.verify_points
    assert v.shape == (9, 2)
    d = np.linalg.norm(v[:, None, :] - plan.points[None, :, :], axis=-1)
    assert d.min() > 0.003  # never a point the fit has seen
    home = kin.home_point()
    assert np.all(np.abs(v - home) < 0.025)
    all_centres = sp.make_plan(sp.PlanSpec(grid_size=8, verify_count=1000)).verify_points
    assert all_centres.shape == (49, 2)
    assert sp.make_plan(sp.PlanSpec(verify_count=0)).verify_points.shape == (0, 2)


def test_optimal_plan_needs_and_uses_a_selector():
    with pytest.raises(sp.PlanError, match='pose selection'):
        sp.make_plan(sp.PlanSpec(kind='optimal', optimal_count=4))

    def corners(points, k, nominal):
        return [0, 1, 2, 3][:k]

    plan = sp.make_plan(sp.PlanSpec(kind='optimal', grid_size=4, optimal_count=3),
                        select_optimal=corners)
    assert plan.size == 3 and 'optimal' in plan.description


def test_move_time_matches_the_drivers_trapezoid():
    trajectory = pytest.importorskip('fivebar_driver.control.trajectory')
    for d in (0.001, 0.05, 0.2, 1.0, 3.0):
        t = trajectory.Trapezoid(np.zeros(2), np.array([d, -0.5 * d]), 2.0, 20.0)
        assert sp.move_time(d, 2.0, 20.0) == pytest.approx(t.duration, rel=1e-12)
    path = np.array([[0.0, 0.0], [0.1, 0.0], [0.1, 0.3]])
    b = sp.physical_budget(path, 2.0, 20.0, 0.2, 0.05)
    assert b['move'] == pytest.approx(sp.move_time(0.1, 2, 20) + sp.move_time(0.3, 2, 20))
    assert b['total'] == pytest.approx(b['move'] + 2 * 0.25)


def test_settings_defaults_equal_the_config_file():
    data = yaml.safe_load(CONFIG.read_text())['/**']['ros__parameters']
    for name, value in data.items():
        assert name in cfg.PARAMETERS, name
        assert cfg.PARAMETERS[name].default == value, name
    listed = set(data)
    for name, spec in cfg.PARAMETERS.items():
        if name not in listed:
            assert spec.default == [], f'{name} missing from {CONFIG.name}'


def test_settings_checks_give_one_line_reasons():
    assert cfg.check(names.P_CAL_GRID_SIZE, 1).startswith('grid_size must be in [2, 50]')
    assert cfg.check(names.P_CAL_GRID_SIZE, 7) is None
    assert 'one of' in cfg.check(names.P_CAL_METHOD, 'magic')
    assert 'finite' in cfg.check(names.P_CAL_HALF_WIDTH, float('inf'))
    assert 'x, y pairs' in cfg.check(names.P_CAL_POINTS, [0.0, 0.1, 0.2])
    assert '0 or 2 values' in cfg.check(names.P_CAL_GRID_CENTER, [0.0])
    assert cfg.check(names.P_CAL_ADOPT, 1) == 'adopt must be true or false'
    assert cfg.check('not_ours', object()) is None
    for name, spec in cfg.PARAMETERS.items():
        assert cfg.check(name, spec.default) is None, name
        assert '\n' not in spec.describe() + spec.constraints()


def test_settings_snapshot_and_plan_spec():
    s = cfg.Settings.from_params({names.P_CAL_GRID_SIZE: 4, names.P_CAL_SAMPLES: 7,
                                  names.P_CAL_VERIFY: False, names.P_CAL_VERIFY_POINTS: 4,
                                  names.P_CAL_GRID_CENTER: [0.0, 0.12], 'unknown': 1})
    assert s.grid_size == 4 and s.samples_per_point == 7 and s.grid_center == (0.0, 0.12)
    spec = s.plan_spec()
    assert spec.verify_count == 0  # verify false: no held-out points
    assert cfg.Settings().as_dict()['method'] == 'nlr'


def test_optimal_plan_with_the_identification_librarys_pose_selection():
    from fivebar_calibration.run.procedure import _optimal_selector
    select = _optimal_selector(cfg.Settings(mode='displacement', param_set='home+lengths'))
    plan = sp.make_plan(sp.PlanSpec(kind='optimal', grid_size=8, optimal_count=16),
                        select_optimal=select)
    assert plan.size == 16 and plan.description == '16 optimal points of the grid 8x8 +-25 mm'
    with pytest.raises(sp.PlanError, match='pose selection refused'):
        sp.make_plan(sp.PlanSpec(kind='optimal', grid_size=8, optimal_count=2),
                     select_optimal=select)
