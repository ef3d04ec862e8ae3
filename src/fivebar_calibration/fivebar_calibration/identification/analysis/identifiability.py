"""Can the given points identify the free parameters? SVD of the scaled identification Jacobian.

``assess(problem, x)`` answers with an ``Identifiability`` record and refuses (identifiable =
False, a one-line message naming the parameter and the fix) on any of three grounds:

1. too few readings: N points give 2N readings; a fit of p parameters needs N >= p (at least as
   many spare readings as parameters, so s^2 has p degrees of freedom and the t quantile of the
   interval is below 4.3);
2. a structural degeneracy: the Jacobian with unit-norm columns (units drop out) has condition
   number above ``COND_MAX`` = 1e8, i.e. some combination of parameters moves the readings 1e8
   times less than the best one; the combination is the right singular vector of the smallest
   singular value ("least observable direction") and the parameter with the largest component in
   it is named;
3. the noise swamps a parameter: its predicted standard deviation (from the fit's covariance, or
   before the fit from the readings' std or a given noise level: noise^2 (J^T J)^-1, the
   Cramer-Rao bound) exceeds ``MAX_STD`` (0.01 rad for the angles, 1 mm for the lengths). A
   column-scaled condition number alone cannot see this: shrinking the grid in displacement mode
   shrinks every column alike, so the condition number stays small while the information goes.

The fix named is what helps: more points, a wider grid (with the span the points cover now), or
fewer free parameters: the next smaller registered set (``param_sets``), also given as data in
``suggested_param_set`` so that each interface can name its own flag for it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fivebar_calibration.identification import model_fit as mf
from fivebar_calibration.identification import param_sets as ps
from fivebar_interfaces_py.model import kinematics as kin

COND_MAX = 1e8
#: Largest acceptable standard deviation of an estimate (SI) by unit.
MAX_STD = {'rad': 0.01, 'm': 1e-3}


@dataclass
class Identifiability:
    """Result of ``assess``: identifiable or not, why, and the SVD figures."""

    identifiable: bool
    message: str
    names: tuple[str, ...]
    singular_values: list[float] = field(default_factory=list)   # of the unit-column Jacobian
    condition_number: float = float('inf')
    least_observable: dict[str, float] = field(default_factory=dict)
    weakest: str | None = None
    predicted_std: dict[str, float] | None = None
    std_source: str = ''
    suggested_param_set: str | None = None   # the smaller registered set to try when refused

    def to_dict(self) -> dict:
        return {
            'identifiable': self.identifiable, 'message': self.message,
            'names': list(self.names), 'singular_values': self.singular_values,
            'condition_number': self.condition_number,
            'least_observable': self.least_observable, 'weakest': self.weakest,
            'predicted_std': self.predicted_std, 'std_source': self.std_source,
            'suggested_param_set': self.suggested_param_set,
        }


def _direction(names, v) -> str:
    order = np.argsort(-np.abs(v))
    return ' '.join(f'{v[i]:+.2f} {names[i]}' for i in order if abs(v[i]) >= 0.05)


def _span_mm(problem: mf.FitProblem, x: np.ndarray) -> str:
    p, _ = problem.params(x)
    c = kin.forward(p.home + problem.dq, p).values
    w = (c.max(axis=0) - c.min(axis=0)) * 1e3
    return f'{w[0]:.1f} x {w[1]:.1f} mm'


def _smaller(param_set: str | None) -> str | None:
    return ps.PARAM_SETS[param_set].smaller if param_set in ps.PARAM_SETS else None


def _fix(problem: mf.FitProblem, x: np.ndarray, param_set: str | None) -> str:
    fix = f'measure more points or a wider grid (these span {_span_mm(problem, x)})'
    smaller = _smaller(param_set)
    if smaller:
        fix += f', or free fewer parameters (parameter set {smaller})'
    elif len(problem.names) > 2:
        fix += ', or free fewer parameters'
    return fix


def _refused(info: Identifiability, message: str, param_set: str | None) -> Identifiability:
    info.identifiable = False
    info.message = message
    info.suggested_param_set = _smaller(param_set)
    return info


def assess(
    problem: mf.FitProblem, x: np.ndarray | None = None, *, cov: np.ndarray | None = None,
    noise: float | None = None, param_set: str | None = None, jac: np.ndarray | None = None,
) -> Identifiability:
    """Identifiability of problem.names from problem's points at x (default x0); see module doc.

    ``cov`` is a fit's covariance (rad^2, m^2); without it the predicted standard deviations come
    from the readings' std (weighted problem) or ``noise`` (m per axis), else they are skipped.
    ``jac`` is ``model_fit.jacobian(x, problem)`` when the caller has it already.
    """
    x = np.array(problem.x0 if x is None else x, dtype=float)
    names = problem.names
    p = len(names)
    label = param_set or ', '.join(names)
    n = problem.n_points
    if n < p:
        return _refused(Identifiability(False, '', names),
                        f'too few points for {label}: {n} points give {2 * n} readings for {p} '
                        f'parameters, at least {p} points are needed; '
                        f'{_fix(problem, x, param_set)}', param_set)
    j = mf.jacobian(x, problem) if jac is None else np.asarray(jac, dtype=float)
    norms = np.linalg.norm(j, axis=0)
    dead = [names[i] for i in np.flatnonzero(~(norms > 0))]
    if dead:
        return _refused(Identifiability(False, '', names, weakest=dead[0]),
                        f'{", ".join(dead)} not identifiable: the readings do not depend on it '
                        f'at these points; {_fix(problem, x, param_set)}', param_set)
    _, s, vt = np.linalg.svd(j / norms, full_matrices=False)
    cond = float(s[0] / s[-1]) if s[-1] > 0 else float('inf')
    v = vt[-1]
    weakest = names[int(np.argmax(np.abs(v)))]
    info = Identifiability(True, '', names, [float(a) for a in s], cond,
                           {nm: float(c) for nm, c in zip(names, v, strict=True)}, weakest)
    if not cond <= COND_MAX:
        return _refused(info, f'{weakest} not identifiable from these points: the combination '
                              f'{_direction(names, v)} barely changes the readings (condition '
                              f'number {cond:.3g} > {COND_MAX:.0e}); '
                              f'{_fix(problem, x, param_set)}', param_set)
    if cov is None:
        jtj_inv = np.linalg.inv(j.T @ j)
        if problem.sigma is not None:
            cov, info.std_source = jtj_inv, "the readings' std"
        elif noise is not None and noise > 0:
            cov, info.std_source = jtj_inv * noise ** 2, f'noise {noise * 1e6:.3g} um'
    else:
        info.std_source = "the fit's covariance"
    if cov is None:
        info.message = f'identifiable (condition number {cond:.3g})'
        return info
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    info.predicted_std = {nm: float(a) for nm, a in zip(names, sd, strict=True)}
    limits = np.array([MAX_STD[ps.PARAMETERS[nm].unit] for nm in names])
    bad = np.flatnonzero(sd > limits)
    if bad.size:
        i = int(bad[np.argmax(sd[bad] / limits[bad])])
        par = ps.PARAMETERS[names[i]]
        shown = f'{sd[i] * par.scale:.3g} {par.shown}'
        limit = f'{limits[i] * par.scale:g} {par.shown}'
        info.weakest = names[i]
        return _refused(info, f'{names[i]} not identifiable from these points: its standard '
                              f'deviation would be {shown} (limit {limit}, from '
                              f'{info.std_source}); least observable direction '
                              f'{_direction(names, v)}; {_fix(problem, x, param_set)}',
                        param_set)
    info.message = f'identifiable (condition number {cond:.3g})'
    return info
