"""The paper's iterative E_G method: convergence in both models, the two updates, accuracy."""

import numpy as np
import pytest
from ident_helpers import paper_truth, sweep

from fivebar_calibration.identification import build_problem, identify
from fivebar_calibration.identification.solvers import iterative as itm
from fivebar_interfaces_py.model.kinematics import NOMINAL

MODES = ('displacement', 'absolute')


def _problem(mode, **kw):
    sw = sweep(mode, **kw)
    return build_problem(sw, 'home', mode, NOMINAL)[0]


@pytest.mark.parametrize('mode', MODES)
def test_exact_recovery_without_noise(mode):
    true = paper_truth(False)
    res = itm.iterate(_problem(mode))
    assert res.success, res.message
    assert np.max(np.abs(res.x - true.home)) < 1e-9
    # |E_G| falls from the nominal-home value to rounding
    assert res.eg_history[0] > 1e-4
    assert res.eg_history[-1] < 1e-12
    assert len(res.eg_history) == res.n_iter + 1


@pytest.mark.parametrize('mode', MODES)
def test_eg_history_decreases_monotonically_with_noise(mode):
    res = itm.iterate(_problem(mode, noise=1e-5, seed=4))
    assert res.success, res.message
    h = np.array(res.eg_history)
    assert np.all(np.diff(h) < 0)
    assert res.n_iter <= 10


def test_tolerance_is_the_update_size():
    prob = _problem('absolute', noise=1e-5, seed=1)
    res = itm.iterate(prob, tol=5e-4, refine=False)
    steps = np.abs(np.diff(np.array(res.x_history), axis=0)).max(axis=1)
    assert res.success and np.all(steps[:-1] >= 0) and steps[-1] >= 5e-4
    # the next update (not taken) is below the tolerance
    g = itm._sensitivity(res.x, prob)
    assert np.max(np.abs(np.linalg.solve(g, itm.global_error(res.x, prob)))) < 5e-4


def test_paper_update_converges_in_absolute_mode_only():
    true = paper_truth(False)
    # linear convergence (J_home only approximates E_G's sensitivity), to the same fixed point
    absolute = itm.iterate(_problem('absolute'), update='home_jacobian', tol=1e-11)
    assert absolute.success, absolute.message
    assert np.max(np.abs(absolute.x - true.home)) < 1e-9
    # displacement mode: E_G barely depends on a pure home shift, the literal update walks off
    disp = itm.iterate(_problem('displacement'), update='home_jacobian', max_iter=300)
    assert not disp.success
    assert disp.status in (0, -2)


def test_displacement_mode_is_far_less_accurate_than_the_regression():
    # REFERENCE.md: converges, but tens of times less accurate than the regression
    true = paper_truth(False)
    e_it, e_nlr = [], []
    for seed in range(25):
        sw = sweep('displacement', noise=1e-5, seed=seed)
        rep = identify(sw, method='both')
        e_it.append(rep.methods['iterative'].params.home - true.home)
        e_nlr.append(rep.methods['nlr'].params.home - true.home)
        assert rep.methods['iterative'].success
    ratio = np.sqrt(np.mean(np.square(e_it))) / np.sqrt(np.mean(np.square(e_nlr)))
    assert ratio > 10


def test_absolute_mode_is_close_to_the_regression():
    true = paper_truth(False)
    e_it, e_nlr = [], []
    for seed in range(25):
        rep = identify(sweep('absolute', noise=1e-5, seed=seed), method='both')
        e_it.append(rep.methods['iterative'].params.home - true.home)
        e_nlr.append(rep.methods['nlr'].params.home - true.home)
    ratio = np.sqrt(np.mean(np.square(e_it))) / np.sqrt(np.mean(np.square(e_nlr)))
    assert ratio < 1.3


def test_iterative_interval_covers_on_average():
    true = paper_truth(False)
    inside = []
    for seed in range(60):
        m = identify(sweep('absolute', noise=1e-5, seed=seed), method='iterative') \
            .methods['iterative']
        lo = np.array([m.ci95[n][0] for n in m.names])
        hi = np.array([m.ci95[n][1] for n in m.names])
        inside.append((lo <= true.home) & (true.home <= hi))
    assert 0.85 <= np.mean(inside) <= 1.0


def test_checks_inputs():
    sw = sweep()
    prob = build_problem(sw, 'home+lengths', 'absolute', NOMINAL)[0]
    with pytest.raises(ValueError, match='home only'):
        itm.iterate(prob)
    with pytest.raises(ValueError, match='update must be'):
        itm.iterate(_problem('absolute'), update='newton')
    with pytest.raises(ValueError, match='tol must be positive'):
        itm.iterate(_problem('absolute'), tol=0.0)


def test_facade_iterative_with_lengths_notes_home_only():
    rep = identify(sweep('absolute', noise=1e-5), method='iterative', param_set='home+lengths')
    assert rep.success, rep.message
    assert any('identifies parameter set home only; e, l1, l2 kept at nominal' in w
               for w in rep.warnings)
    assert rep.param_set == 'home+lengths' and rep.identified_set == 'home'
    assert rep.link_lengths_extended is None and rep.values().keys() == {'theta10', 'theta20'}
    assert np.allclose(rep.link_lengths, NOMINAL.link_lengths)
