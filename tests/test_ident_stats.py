"""Statistics: nlparci against its formula, covariance, chi-square adequacy, Table III figures."""

import dataclasses

import numpy as np
import pytest
from ident_helpers import FOUR_LINKS, paper_grid, paper_truth, sweep
from scipy import stats as sst

from fivebar_calibration.identification import build_problem, identify
from fivebar_calibration.identification.analysis import statistics as st
from fivebar_calibration.identification.solvers import regression as reg
from fivebar_calibration.identification.study import simulate_sweep
from fivebar_interfaces_py.model.kinematics import NOMINAL


def _nlparci_by_formula(x, r, j, alpha=0.05):
    # written out independently: s^2 = |r|^2 / (n - p), C = s^2 (J^T J)^-1, t quantile
    n, p = j.shape
    s2 = np.sum(r ** 2) / (n - p)
    c = s2 * np.linalg.inv(j.T @ j)
    half = sst.t.ppf(1 - alpha / 2, n - p) * np.sqrt(np.diag(c))
    return np.column_stack([x - half, x + half]), c


def test_nlparci_matches_the_formula_on_a_linear_problem():
    rng = np.random.default_rng(0)
    j = rng.normal(size=(40, 3))
    r = rng.normal(size=40)
    x = np.array([1.0, -2.0, 0.5])
    ci = st.nlparci(x, r, j)
    want, c = _nlparci_by_formula(x, r, j)
    assert np.allclose(ci, want, rtol=1e-12, atol=0)
    assert np.allclose(st.covariance(r, j), c, rtol=1e-12)


@pytest.mark.parametrize('mode', ['displacement', 'absolute'])
def test_report_intervals_match_the_formula(mode):
    sw = sweep(mode, noise=1e-5, seed=5, true=paper_truth(True))
    rep = identify(sw, param_set='home+lengths')
    assert rep.success, rep.message
    prob, _ = build_problem(sw, 'home+lengths', mode, NOMINAL)
    x = np.array([rep.methods['nlr'].estimates[n] for n in prob.names])
    from fivebar_calibration.identification import model_fit as mf
    want, c = _nlparci_by_formula(x, mf.residuals(x, prob), mf.jacobian(x, prob))
    got = np.array([rep.ci95[n] for n in prob.names])
    assert np.allclose(got, want, rtol=0, atol=1e-12 + 1e-9 * np.abs(want).max())
    assert np.allclose(rep.methods['nlr'].covariance, c, rtol=1e-6)
    corr = np.asarray(rep.methods['nlr'].correlation)
    assert np.allclose(np.diag(corr), 1.0) and np.all(np.abs(corr) <= 1 + 1e-12)


def test_interval_coverage_sanity():
    # a quick coverage check (the 1000-trial figure is in bench/): 120 trials, home, absolute
    true = paper_truth(False)
    inside = []
    for seed in range(120):
        rep = identify(sweep('absolute', noise=1e-5, seed=seed), param_set='home')
        lo = np.array([rep.ci95[n][0] for n in ('theta10', 'theta20')])
        hi = np.array([rep.ci95[n][1] for n in ('theta10', 'theta20')])
        inside.append((lo <= true.home) & (true.home <= hi))
    cover = np.mean(inside)
    # binomial sd for 240 (correlated) indicators is about 1.4 %; wide band, not flaky
    assert 0.88 <= cover <= 0.995


def test_chi2_accepts_the_right_model():
    rep = identify(sweep('absolute', noise=1e-5, seed=8), param_set='home')
    chi2 = rep.methods['nlr'].chi2
    assert chi2.available and chi2.adequate
    assert 0.6 < chi2.reduced < 1.5
    assert chi2.dof == 2 * 64 - 2
    assert rep.adequacy.adequate and rep.adequacy.suggested_param_set is None
    assert rep.adequacy.dof == chi2.dof and rep.adequacy.p_value == chi2.p_value
    assert not any('inadequate' in w for w in rep.warnings)


def test_chi2_flags_an_unmodelled_robot_and_suggests_extended():
    # four different links and a rotated frame: home+lengths leaves far more than the noise
    sw = simulate_sweep(FOUR_LINKS, paper_grid(), mode='absolute', noise=2e-6, rotation=5e-4,
                        rng=np.random.default_rng(1))
    rep = identify(sw, param_set='home+lengths')
    chi2 = rep.methods['nlr'].chi2
    assert chi2.available and not chi2.adequate
    # the verdict is data: the suggestion is a set name, the text names no interface's flag
    ad = rep.adequacy
    assert not ad.adequate and ad.suggested_param_set == 'extended'
    assert ad.p_value < 1e-3 and ad.chi2 == pytest.approx(chi2.chi2) and ad.dof == 2 * 64 - 5
    assert 'inadequate' in ad.text and '--params' not in ad.text and 'param_set' not in ad.text
    assert ad.text in rep.warnings
    assert rep.to_dict()['adequacy']['suggested_param_set'] == 'extended'
    ext = identify(sw, param_set='extended')
    assert ext.adequacy.adequate, ext.adequacy.text
    assert ext.adequacy.suggested_param_set is None


def test_chi2_rejects_the_home_model_when_lengths_are_off_and_suggests_home_plus_lengths():
    # the paper's dL (30 um) against 1 um noise: the home alone cannot absorb it
    rep = identify(sweep('absolute', noise=1e-6, seed=2, true=paper_truth(True)),
                   param_set='home')
    assert rep.adequacy is not None and not rep.adequacy.adequate
    assert rep.adequacy.suggested_param_set == 'home+lengths'


def test_chi2_rejecting_the_largest_set_suggests_nothing():
    # backlash-like error no registered model describes: a sign-dependent 20 um offset
    sw = simulate_sweep(FOUR_LINKS, paper_grid(), mode='absolute', noise=1e-6, rotation=5e-4,
                        rng=np.random.default_rng(4))
    meas = sw.meas.copy()
    meas[:, 0] += 20e-6 * np.sign(sw.dq[:, 0])
    sw = dataclasses.replace(sw, meas=meas)
    rep = identify(sw, param_set='extended')
    assert not rep.adequacy.adequate
    assert rep.adequacy.suggested_param_set is None
    assert 'outside even the largest model' in rep.adequacy.text


def test_chi2_unavailable_without_noise_level():
    sw = sweep('absolute', noise=0.0)
    rep = identify(sw)
    assert not rep.methods['nlr'].chi2.available
    assert 'not available' in rep.methods['nlr'].chi2.message
    assert rep.adequacy is None and rep.to_dict()['adequacy'] is None


def test_error_stats_definitions():
    e = np.array([[3.0, 4.0], [0.0, 1.0], [0.0, 0.0], [6.0, 8.0]]) * 1e-3
    d = np.array([5.0, 1.0, 0.0, 10.0]) * 1e-3
    s = st.error_stats(e)
    assert s['n'] == 4
    assert s['mean'] == pytest.approx(d.mean())
    assert s['max'] == pytest.approx(0.010)
    assert s['variance'] == pytest.approx(np.var(d, ddof=1))
    assert s['rms'] == pytest.approx(np.sqrt(np.mean(d ** 2)))


def test_before_statistics_match_the_independent_figures():
    # REFERENCE.md: Table III regression+lengths values as the truth, nominal controller,
    # 7 x 7 grid +-25 mm, displacement model: before mean 0.95 mm, max 1.82 mm
    from fivebar_interfaces_py.model import kinematics as kin
    true = kin.FiveBarParams.from_lengths((0.734212, 2.420469),
                                          (0.024889896, 0.069854834, 0.099864719))
    sw = simulate_sweep(true, paper_grid(7), mode='displacement')
    rep = identify(sw)
    assert rep.before['mean'] == pytest.approx(0.95e-3, abs=0.01e-3)
    assert rep.before['max'] == pytest.approx(1.82e-3, abs=0.01e-3)


def test_statistics_check_inputs():
    with pytest.raises(ValueError, match='degrees of freedom'):
        st.nlparci(np.zeros(2), np.zeros(2), np.eye(2))
    with pytest.raises(ValueError, match='shape'):
        st.covariance(np.zeros(5), np.zeros((4, 2)))
    with pytest.raises(ValueError, match='rank deficient'):
        st.covariance(np.ones(6), np.ones((6, 2)))


def test_robust_covariance_uses_weights():
    sw = sweep('absolute', noise=1e-5, seed=3)
    prob, _ = build_problem(sw, 'home', 'absolute', NOMINAL)
    res = reg.fit(prob, robust=True)
    c = st.covariance(res.residuals, res.jac, res.robust_weights)
    plain = st.covariance(res.residuals, res.jac)
    # clean data: the weights are near 1, the two covariances close
    assert np.allclose(c, plain, rtol=0.3)
