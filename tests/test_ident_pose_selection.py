"""Optimal pose selection: D-optimality / O1 with greedy selection and Fedorov exchange."""

import numpy as np
import pytest
from ident_helpers import paper_grid, paper_truth

from fivebar_calibration.identification import select_from_jacobian, select_poses
from fivebar_calibration.identification.analysis.pose_selection import (
    candidate_jacobian,
    observability,
)
from fivebar_interfaces_py.model.kinematics import NOMINAL


def _logdet(jac, rows):
    j = jac[rows].reshape(-1, jac.shape[-1])
    return np.linalg.slogdet(j.T @ j)[1]


def test_selection_beats_random_subsets_and_greedy():
    cands = paper_grid(8, 0.025)
    jac = candidate_jacobian(cands, mode='displacement', param_set='home+lengths')
    sel = select_from_jacobian(jac, 12)
    assert sel.indices.shape == (12,) and len(set(sel.indices.tolist())) == 12
    assert np.all(np.diff(sel.indices) > 0)
    best = _logdet(jac, sel.indices)
    rng = np.random.default_rng(0)
    randoms = [_logdet(jac, rng.choice(64, 12, replace=False)) for _ in range(200)]
    assert best > max(randoms)
    # no single swap improves it (exchange converged)
    for pos in range(12):
        for cand in range(0, 64, 7):
            if cand in sel.indices:
                continue
            trial = sel.indices.copy()
            trial[pos] = cand
            assert _logdet(jac, trial) <= best + 1e-9


def test_o1_selects_the_d_optimal_points_and_reports_o1():
    jac = candidate_jacobian(paper_grid(6, 0.025), mode='absolute', param_set='home+lengths')
    d = select_from_jacobian(jac, 8, 'D')
    o1 = select_from_jacobian(jac, 8, 'O1')
    assert np.array_equal(d.indices, o1.indices)
    norms = np.linalg.norm(jac.reshape(-1, 5), axis=0)
    obs = observability(jac[d.indices] / norms)
    assert o1.o1 == pytest.approx(obs['o1'])
    s = np.linalg.svd((jac[d.indices] / norms).reshape(-1, 5), compute_uv=False)
    assert obs['o1'] == pytest.approx(np.prod(s) ** (1 / 5) / np.sqrt(16))


def test_sixteen_chosen_points_match_the_grid_in_displacement_mode():
    # analytic (Cramer-Rao) position accuracy over the 64-point grid after calibration; the
    # Monte Carlo version of this figure is in bench/bench_identification_accuracy.py
    from fivebar_calibration.identification import model_fit as mf
    from fivebar_interfaces_py.model import kinematics as kin
    true = paper_truth(True)
    grid = paper_grid()
    cands = paper_grid(25, 0.025)
    sel = select_poses(cands, 16, mode='displacement', nominal=NOMINAL,
                       param_set='home+lengths')

    def position_mse(targets):
        dq = kin.inverse(targets, NOMINAL).values - NOMINAL.home
        prob = mf.make_problem(dq, np.zeros_like(dq), mode='displacement', nominal=true,
                               free='home+lengths')
        j = mf.jacobian(prob.x0, prob)
        cov = np.linalg.inv(j.T @ j)
        x0 = prob.x0
        h = 1e-7

        def err(x):
            p, _ = prob.params(x)
            d = kin.inverse(grid, p).values - p.home
            return (grid - kin.forward(true.home + d, true).values).ravel()
        a = np.column_stack([(err(x0 + h * e) - err(x0 - h * e)) / (2 * h) for e in np.eye(5)])
        return np.trace(a @ cov @ a.T)

    ratio = np.sqrt(position_mse(cands[sel.indices]) / position_mse(grid))
    assert ratio <= 1.10


def test_arguments_checked():
    jac = candidate_jacobian(paper_grid(4, 0.02), mode='absolute', param_set='home')
    with pytest.raises(ValueError, match='k must be'):
        select_from_jacobian(jac, 17)
    with pytest.raises(ValueError, match='criterion'):
        select_from_jacobian(jac, 4, 'A')
    with pytest.raises(ValueError, match='fewer than'):
        select_from_jacobian(candidate_jacobian(paper_grid(4, 0.02), mode='absolute',
                                                param_set='extended'), 3)
    with pytest.raises(ValueError, match='out of reach'):
        candidate_jacobian(np.array([[0.0, 0.5]]), mode='absolute')


def test_node_adapter_signature():
    # the calibration node calls select_poses(points, k, nominal=...) and reads .indices
    sel = select_poses(paper_grid(5, 0.02), 6, nominal=NOMINAL)
    assert np.asarray(sel.indices).dtype.kind == 'i' and sel.indices.size == 6
