"""Validation on held-out points: split and k-fold."""

import math

import numpy as np
import pytest
from ident_helpers import FOUR_LINKS, paper_grid, paper_truth, sweep

from fivebar_calibration.identification import holdout, kfold
from fivebar_calibration.identification.study import simulate_sweep

SIGMA = 1e-5
FLOOR = SIGMA * math.sqrt(math.pi / 2)     # mean |noise| of one 2-D reading


def test_kfold_right_model_reaches_the_noise_floor():
    sw = sweep('displacement', noise=SIGMA, seed=1, true=paper_truth(True))
    res = kfold(sw, k=8, param_set='home+lengths')
    assert res.success, res.message
    assert sorted(res.test_index.tolist()) == list(range(64))   # every point held out once
    assert len(res.folds) == 8 and all(f['success'] for f in res.folds)
    assert 0.7 * FLOOR < res.test_after['mean'] < 1.35 * FLOOR
    assert res.test_before['mean'] > 50 * FLOOR
    # held-out errors exceed the training residuals a little (the fit saw those)
    assert res.test_after['rms'] >= res.train_after['rms']


def test_holdout_wrong_model_leaves_more_than_noise():
    # the paper's dL (30 um) against 1 um noise: a home-only fit cannot absorb it
    sw = sweep('displacement', noise=SIGMA / 10, seed=2, true=paper_truth(True))
    wrong = holdout(sw, fraction=0.25, seed=0, param_set='home')
    right = holdout(sw, fraction=0.25, seed=0, param_set='home+lengths')
    assert wrong.success and right.success
    assert wrong.test_after['mean'] > 2 * right.test_after['mean']
    assert wrong.folds[0]['n_test'] == 16 and wrong.folds[0]['n_train'] == 48
    d = right.to_dict()
    assert set(d) >= {'train_before', 'train_after', 'test_before', 'test_after'}


def test_extended_set_on_a_robot_outside_the_paper_model():
    sw = simulate_sweep(FOUR_LINKS, paper_grid(), mode='absolute', noise=SIGMA, rotation=5e-4,
                        rng=np.random.default_rng(3))
    ext = kfold(sw, k=4, param_set='extended')
    hl = kfold(sw, k=4, param_set='home+lengths')
    assert ext.success and hl.success
    assert ext.test_after['mean'] < 1.3 * FLOOR
    assert hl.test_after['mean'] > 2 * ext.test_after['mean']


def test_validation_checks_arguments():
    sw = sweep('absolute', noise=SIGMA)
    with pytest.raises(ValueError, match='fraction'):
        holdout(sw, fraction=1.5)
    with pytest.raises(ValueError, match='k must be'):
        kfold(sw, k=1)


def test_failing_fold_is_reported():
    sw = sweep('absolute', noise=SIGMA).subset(range(10))
    res = kfold(sw, k=5, param_set='extended')      # 8 training points for 8 parameters: ok,
    assert res.success or 'fold failed' in res.message
    res = kfold(sw.subset(range(6)), k=3, param_set='extended')   # 4 training points: refused
    assert not res.success and 'fold failed' in res.message
