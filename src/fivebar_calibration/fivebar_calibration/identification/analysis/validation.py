"""Validation on held-out points: a random split or k-fold cross-validation.

``holdout(sweep, fraction=0.25)`` fits on the other points and reports the before/after
statistics (facade docstring: before = desired vs measured with the nominal model, after =
reading residual under the identified model) on the training and on the held-out points.
``kfold(sweep, k=5)`` does that for each of k folds and pools the held-out errors, so every point
is predicted once by a model that never saw it. Extra keyword arguments go to ``identify``.

Held-out errors of a correct model approach the noise floor of one reading (for isotropic
Gaussian noise of standard deviation s per axis the mean error norm is s sqrt(pi/2)); a model
that misses an error source leaves more on the held-out points than on the training ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fivebar_calibration.identification import facade
from fivebar_calibration.identification.analysis import statistics as st
from fivebar_calibration.sweep.record import Sweep
from fivebar_interfaces_py.model import kinematics as kin


@dataclass
class ValidationResult:
    """Before/after statistics on training and held-out points (m), per fold and pooled."""

    scheme: str                      # 'holdout' | 'kfold'
    success: bool
    message: str
    train_before: dict = field(default_factory=dict)
    train_after: dict = field(default_factory=dict)
    test_before: dict = field(default_factory=dict)
    test_after: dict = field(default_factory=dict)
    folds: list[dict] = field(default_factory=list)
    test_index: np.ndarray | None = None       # sweep indices of the held-out points
    test_errors: np.ndarray | None = None      # (n_test, 2) held-out reading residuals, m

    def to_dict(self) -> dict:
        return facade.jsonable({
            'scheme': self.scheme, 'success': self.success, 'message': self.message,
            'train_before': self.train_before, 'train_after': self.train_after,
            'test_before': self.test_before, 'test_after': self.test_after,
            'folds': self.folds,
        })


def _evaluate(sweep: Sweep, train: np.ndarray, test: np.ndarray, kwargs: dict):
    tr, te = sweep.subset(train), sweep.subset(test)
    rep = facade.identify(tr, **kwargs)
    mode = kwargs.get('mode') or sweep.mode
    nominal = kwargs.get('nominal') or sweep.nominal
    fold = {'n_train': int(train.size), 'n_test': int(test.size), 'success': rep.success,
            'message': rep.message}
    if not rep.success:
        return rep, fold, None, None, None
    rot = rep.frame_rotation or 0.0
    e_test = facade.reading_residuals(te, rep.params, rot, mode)
    e_train = facade.reading_residuals(tr, rep.params, rot, mode)
    b_test = facade.target_errors(te, nominal, mode)
    fold.update(estimates=dict(zip(kin.PARAM_NAMES, rep.params.vector(), strict=True)),
                train_after=st.error_stats(e_train), test_after=st.error_stats(e_test),
                test_before=st.error_stats(b_test))
    return rep, fold, e_train, e_test, b_test


def holdout(sweep: Sweep, *, fraction: float = 0.25, seed: int = 0,
            **identify_kwargs) -> ValidationResult:
    """Fit on a random (1 - fraction) of the points, evaluate on the rest."""
    if not 0.0 < fraction < 1.0:
        raise ValueError('fraction must be between 0 and 1')
    n = sweep.n_points
    n_test = int(round(fraction * n))
    if n_test < 1 or n - n_test < 1:
        raise ValueError(f'{n} points cannot be split with fraction {fraction:g}')
    perm = np.random.default_rng(seed).permutation(n)
    test, train = np.sort(perm[:n_test]), np.sort(perm[n_test:])
    rep, fold, e_train, e_test, b_test = _evaluate(sweep, train, test, identify_kwargs)
    res = ValidationResult('holdout', rep.success, rep.message, folds=[fold])
    if rep.success:
        _fill(res, sweep.subset(train), identify_kwargs, e_train, b_test, e_test,
              sweep.index[test])
        res.message = (f'held-out mean error {res.test_after["mean"] * 1e3:.4g} mm on '
                       f'{n_test} points (training {res.train_after["mean"] * 1e3:.4g} mm)')
    return res


def _fill(res: ValidationResult, train: Sweep, identify_kwargs: dict, e_train: np.ndarray,
          b_test: np.ndarray, e_test: np.ndarray, test_index: np.ndarray) -> None:
    """The before/after statistics of a validation (training rows ``train``)."""
    res.train_before = st.error_stats(facade.target_errors(
        train, identify_kwargs.get('nominal'), identify_kwargs.get('mode')))
    res.train_after = st.error_stats(e_train)
    res.test_before = st.error_stats(b_test)
    res.test_after = st.error_stats(e_test)
    res.test_index = test_index
    res.test_errors = e_test


def kfold(sweep: Sweep, *, k: int = 5, seed: int = 0, **identify_kwargs) -> ValidationResult:
    """k-fold cross-validation; pooled held-out statistics over all points."""
    n = sweep.n_points
    if not 2 <= k <= n:
        raise ValueError(f'k must be between 2 and the number of points ({n}), got {k}')
    perm = np.random.default_rng(seed).permutation(n)
    folds_idx = np.array_split(perm, k)
    folds, tests, e_tests, b_tests, e_trains = [], [], [], [], []
    ok = True
    first_failure = ''
    for test in folds_idx:
        test = np.sort(test)
        train = np.setdiff1d(np.arange(n), test)
        rep, fold, e_train, e_test, b_test = _evaluate(sweep, train, test, identify_kwargs)
        folds.append(fold)
        if not rep.success:
            ok = False
            first_failure = first_failure or rep.message
            continue
        tests.append(test)
        e_tests.append(e_test)
        b_tests.append(b_test)
        e_trains.append(e_train)
    if not ok:
        return ValidationResult('kfold', False, f'a fold failed: {first_failure}', folds=folds)
    test_rows = np.concatenate(tests)
    e_test = np.concatenate(e_tests)
    res = ValidationResult('kfold', True, '', folds=folds)
    _fill(res, sweep, identify_kwargs, np.concatenate(e_trains), np.concatenate(b_tests), e_test,
          sweep.index[test_rows])
    res.message = (f'{k}-fold held-out mean error {res.test_after["mean"] * 1e3:.4g} mm '
                   f'(training {res.train_after["mean"] * 1e3:.4g} mm)')
    return res
