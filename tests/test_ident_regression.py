"""Nonlinear regression: model Jacobian, exact recovery, solvers, weighting, robust loss."""

import dataclasses

import numpy as np
import pytest
from ident_helpers import FOUR_LINKS, paper_grid, paper_truth, sweep

from fivebar_calibration.identification import build_problem, identify
from fivebar_calibration.identification import model_fit as mf
from fivebar_calibration.identification.analysis.statistics import covariance
from fivebar_calibration.identification.solvers import regression as reg
from fivebar_calibration.identification.study import simulate_sweep
from fivebar_interfaces_py.model.kinematics import NOMINAL

MODES = ('displacement', 'absolute')


@pytest.mark.parametrize('mode', MODES)
@pytest.mark.parametrize('free', ['home', 'home+lengths', 'extended'])
def test_jacobian_matches_finite_differences(mode, free):
    # off-nominal point with a rotated frame and a zero point away from home: every term counts
    sw = sweep(mode, zero_dq=(0.01, -0.02))
    prob = mf.make_problem(sw.dq, sw.meas, mode=mode, nominal=FOUR_LINKS, free=free,
                           zero_dq=sw.zero_dq, sigma=np.full(sw.dq.shape, 2e-6), rotation=3e-3)
    x = prob.x0 + 1e-4
    jac = mf.jacobian(x, prob)
    h = 1e-7
    eye = np.eye(prob.n_free)
    fd = np.column_stack([(mf.residuals(x + h * eye[k], prob) - mf.residuals(x - h * eye[k], prob))
                          / (2 * h) for k in range(prob.n_free)])
    assert np.max(np.abs(fd - jac)) <= 1e-6 * np.max(np.abs(jac))


@pytest.mark.parametrize('mode', MODES)
@pytest.mark.parametrize('solver', reg.SOLVERS)
@pytest.mark.parametrize('free', ['home', 'home+lengths'])
def test_exact_recovery_without_noise(mode, solver, free):
    true = paper_truth(with_dl=(free != 'home'))
    sw = sweep(mode, true=true)
    prob, _ = build_problem(sw, free, mode, NOMINAL)
    res = reg.fit(prob, solver=solver)
    assert res.success, res.message
    p, _ = prob.params(res.x)
    assert np.max(np.abs(p.home - true.home)) < 1e-9
    assert np.max(np.abs(p.link_lengths - true.link_lengths)) < 1e-9


@pytest.mark.parametrize('mode', MODES)
def test_exact_recovery_extended_four_links_rotated_frame(mode):
    rot = 4e-4
    sw = simulate_sweep(FOUR_LINKS, paper_grid(), mode=mode, rotation=rot)
    rep = identify(sw, param_set='extended')
    assert rep.success, rep.message
    assert np.max(np.abs(rep.home_position - FOUR_LINKS.home)) < 1e-9
    want = [FOUR_LINKS.e, FOUR_LINKS.l11, FOUR_LINKS.l12, FOUR_LINKS.l21, FOUR_LINKS.l22]
    assert np.max(np.abs(rep.link_lengths_extended - want)) < 1e-9
    assert abs(rep.frame_rotation - rot) < 1e-9


def test_solvers_agree_on_noisy_data():
    sw = sweep('displacement', noise=1e-5, seed=3, true=paper_truth(True))
    prob, _ = build_problem(sw, 'home+lengths', 'displacement', NOMINAL)
    fits = [reg.fit(prob, solver=s) for s in reg.SOLVERS]
    assert all(f.success for f in fits)
    se = np.sqrt(np.diag(covariance(fits[0].residuals, fits[0].jac)))
    for f in fits[1:]:
        # the same minimum, to a small fraction of a standard error
        assert np.all(np.abs(f.x - fits[0].x) < 0.05 * se)


def test_warm_start_reaches_the_full_data_minimum():
    rng = np.random.default_rng(7)
    center = paper_grid().mean(axis=0)
    targets = center + rng.uniform(-0.025, 0.025, (reg.WARM_START_MIN + 2000, 2))
    sw = simulate_sweep(paper_truth(True), targets, mode='absolute', noise=1e-5, rng=rng)
    prob, _ = build_problem(sw, 'home+lengths', 'absolute', NOMINAL)
    warm = reg.gauss_newton(prob)
    cold = reg.gauss_newton(prob, warm_start=False)
    assert warm.success and cold.success
    cov = covariance(cold.residuals, cold.jac)
    assert np.all(np.abs(warm.x - cold.x) < 0.02 * np.sqrt(np.diag(cov)))


def test_weighting_by_std_uses_the_noisier_axis_less():
    # y readings 20 times noisier than x: the weighted fit must beat the unweighted one
    true = paper_truth(False)
    err_w, err_u = [], []
    for seed in range(30):
        sw = simulate_sweep(true, paper_grid(), mode='absolute', noise=(1e-6, 2e-5),
                            rng=np.random.default_rng(seed))
        err_w.append(identify(sw, weighted=True).home_position - true.home)
        err_u.append(identify(sw, weighted=False).home_position - true.home)
    rmse_w = np.sqrt(np.mean(np.square(err_w)))
    rmse_u = np.sqrt(np.mean(np.square(err_u)))
    assert rmse_w < 0.5 * rmse_u


def test_robust_loss_resists_outliers():
    true = paper_truth(False)
    sw = sweep('absolute', noise=1e-5, seed=11)
    bad = [3, 20, 41]
    meas = sw.meas.copy()
    meas[bad] += np.array([3e-4, -2e-4])        # three readings 30 sigma off
    sw = dataclasses.replace(sw, meas=meas)
    plain = identify(sw)
    robust = identify(sw, robust=True)
    assert robust.success, robust.message
    e_plain = np.max(np.abs(plain.home_position - true.home))
    e_robust = np.max(np.abs(robust.home_position - true.home))
    assert e_robust < 0.2 * e_plain
    assert set(bad) <= set(robust.methods['nlr'].outliers)
    assert 'outlying' in ' '.join(robust.warnings)


def test_problem_checks_inputs_with_plain_messages():
    sw = sweep()
    with pytest.raises(ValueError, match='mode must be one of'):
        mf.make_problem(sw.dq, sw.meas, mode='relative', nominal=NOMINAL)
    with pytest.raises(ValueError, match='finite'):
        bad = sw.meas.copy()
        bad[0, 0] = np.nan
        mf.make_problem(sw.dq, bad, mode='absolute', nominal=NOMINAL)
    with pytest.raises(ValueError, match='shape'):
        mf.make_problem(sw.dq[:, :1], sw.meas, mode='absolute', nominal=NOMINAL)
    with pytest.raises(ValueError, match='free the same link twice'):
        mf.make_problem(sw.dq, sw.meas, mode='absolute', nominal=NOMINAL, free=('l1', 'l11'))
    with pytest.raises(ValueError, match='unknown parameter'):
        mf.make_problem(sw.dq, sw.meas, mode='absolute', nominal=NOMINAL, free=('theta3',))
    with pytest.raises(ValueError, match='solver must be'):
        reg.fit(mf.make_problem(sw.dq, sw.meas, mode='absolute', nominal=NOMINAL),
                solver='newton')


def test_report_fields_and_json():
    import json
    sw = sweep('displacement', noise=1e-5, seed=2, true=paper_truth(True))
    rep = identify(sw, method='both', param_set='home+lengths')
    assert rep.success, rep.message
    assert rep.preferred == 'nlr'
    assert set(rep.methods) == {'nlr', 'iterative'}
    assert rep.home_position.shape == (2,) and rep.link_lengths.shape == (3,)
    assert rep.link_lengths_extended is None and rep.frame_rotation is None
    assert set(rep.ci95) == {'theta10', 'theta20', 'e', 'l1', 'l2'}
    for key in ('mean', 'max', 'variance', 'rms'):
        assert rep.after[key] < rep.before[key]
    d = json.loads(json.dumps(rep.to_dict(), allow_nan=False))
    for key in ('success', 'home_position', 'link_lengths', 'ci95', 'covariance', 'before',
                'after', 'condition_number', 'methods', 'iterations'):
        assert key in d
    assert len(d['methods']['iterative']['eg_history']) >= 2
    assert '\n' not in rep.message
