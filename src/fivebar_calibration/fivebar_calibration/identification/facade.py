"""``identify(sweep, ...)``: the one call the calibration node and the ``identify`` CLI make.

It runs the chosen method(s) on a recorded ``Sweep`` and returns an ``IdentificationReport``:
identified parameters, 95 % intervals, covariance/correlation, before/after statistics, the
model-adequacy test and the identifiability assessment. Refusals (not identifiable, no
convergence, a result that cannot describe the robot) come back as ``success=False`` with a
one-line ``message`` and ``params`` equal to the nominal model, i.e. nothing to adopt; with
``raise_on_refusal=True`` they raise ``IdentificationError`` (carrying ``.report``) instead.
Bad arguments (unknown method or parameter-set names) raise ValueError at once.

Before/after statistics (Table III: mean, max, variance, RMS of per-point error norms, m):

* before: the error between the desired and the measured position with the nominal model, as
  the paper's experiment measures it. Absolute mode: e_i = P_d,i - m_i (targets vs readings).
  Displacement mode: the readings are displacements from the zero point, so the measured
  position is taken as the zero point's desired position plus the reading:
  e_i = (P_d,i - P_d,zero) - m_i with P_d,zero = F(nominal home + zero_dq, nominal) (the
  nominal home point when zero_dq = 0). No frame rotation is assumed.
* after: the error that remains at the measured points once the identified model is adopted,
  predicted from the fit: e_i = m_i - h_i(identified) (residuals, unweighted, m). Adopting the
  model makes the controller put the model's end point on P_d, so the robot lands off by the
  model's error there. In displacement mode this is the error of each point relative to the
  zero point: the zero point's own absolute error is not observable from displacements.

Verification helpers: ``position_errors(true, adopted, targets)`` gives the true positioning
error (N, 2) of a robot ``true`` driven by a controller that adopted ``adopted`` (simulation,
where the truth is known); ``reading_errors(sweep, params, rotation)`` the reading residuals
m_i - h_i(params) of a sweep under any parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from fivebar_interfaces_py import kinematics as kin
from fivebar_interfaces_py import measurement as meas_eq

from ..sweep_csv import Sweep
from . import identifiability as ident
from . import iterative as itm
from . import model_fit as mf
from . import regression as reg
from . import statistics as st

METHODS = ('nlr', 'iterative', 'both')
PARAM_SETS = tuple(mf.PARAM_SETS)
#: A fit that moved the home by more than this (rad) or a length by more than this fraction
#: went astray: refused rather than adopted.
MAX_HOME_SHIFT = 0.5
MAX_LENGTH_CHANGE = 0.1


class IdentificationError(ValueError):
    """A refused identification; ``.report`` holds the IdentificationReport with the reason."""

    def __init__(self, message: str, report: 'IdentificationReport | None' = None) -> None:
        super().__init__(message)
        self.report = report


@dataclass
class MethodResult:
    """One method's outcome. Values SI (rad, m); ``names`` are the free parameters."""

    name: str                          # 'nlr' | 'iterative'
    success: bool
    status: int
    message: str
    names: tuple[str, ...]
    estimates: dict[str, float]
    params: kin.FiveBarParams
    frame_rotation: float | None
    iterations: int
    solver: str
    nfev: int = 0
    eg_history: list[float] | None = None     # |E_G| per iteration, m (iterative)
    covariance: np.ndarray | None = None
    correlation: np.ndarray | None = None
    std: dict[str, float] = field(default_factory=dict)
    ci95: dict[str, tuple[float, float]] = field(default_factory=dict)
    condition_number: float | None = None
    chi2: st.Chi2Test | None = None
    after: dict[str, float] = field(default_factory=dict)
    dof: int = 0
    residual_rms: float | None = None         # RMS of the unweighted reading residuals, m
    outliers: list[int] = field(default_factory=list)   # sweep indices flagged (robust)
    jac: np.ndarray | None = field(default=None, repr=False)   # weighted Jacobian at the result

    def to_dict(self) -> dict:
        return _jsonable({
            'name': self.name, 'success': self.success, 'status': self.status,
            'message': self.message, 'free_parameters': list(self.names),
            'estimates': self.estimates, 'home_position': self.params.home,
            'link_lengths': self.params.link_lengths,
            'link_lengths_extended': _extended(self.params),
            'frame_rotation': self.frame_rotation, 'iterations': self.iterations,
            'solver': self.solver, 'nfev': self.nfev, 'eg_history': self.eg_history,
            'covariance': self.covariance, 'correlation': self.correlation, 'std': self.std,
            'ci95': {k: list(v) for k, v in self.ci95.items()},
            'condition_number': self.condition_number,
            'chi2': None if self.chi2 is None else self.chi2.to_dict(),
            'after': self.after, 'dof': self.dof, 'residual_rms': self.residual_rms,
            'outliers': self.outliers,
        })


@dataclass
class IdentificationReport:
    """What ``identify`` returns; see the module docstring for before/after."""

    success: bool
    message: str
    params: kin.FiveBarParams          # identified (preferred method), nominal when refused
    home_position: np.ndarray          # (2,) rad
    link_lengths: np.ndarray           # (3,) e, l1, l2, m
    link_lengths_extended: np.ndarray | None   # (5,) e, l11, l12, l21, l22, m (extended set)
    frame_rotation: float | None       # rad (extended set)
    ci95: dict[str, tuple[float, float]]
    before: dict[str, float]
    after: dict[str, float]
    methods: dict[str, MethodResult]
    preferred: str | None
    mode: str | None
    param_set: str
    nominal: kin.FiveBarParams
    n_points: int
    weighting: str
    identifiability: ident.Identifiability | None = None
    warnings: list[str] = field(default_factory=list)

    @property
    def covariance(self) -> np.ndarray | None:
        m = self.methods.get(self.preferred or '')
        return None if m is None else m.covariance

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict, SI units; non-finite numbers become None."""
        best = self.methods.get(self.preferred or '')
        return _jsonable({
            'success': self.success, 'message': self.message,
            'preferred_method': self.preferred, 'mode': self.mode,
            'param_set': self.param_set, 'n_points': self.n_points,
            'weighting': self.weighting,
            'home_position': self.home_position, 'link_lengths': self.link_lengths,
            'link_lengths_extended': self.link_lengths_extended,
            'frame_rotation': self.frame_rotation,
            'params': dict(zip(kin.PARAM_NAMES, self.params.vector())),
            'nominal': {'home_position': self.nominal.home,
                        'link_lengths': self.nominal.link_lengths},
            'ci95': {k: list(v) for k, v in self.ci95.items()},
            'covariance': None if best is None else best.covariance,
            'covariance_names': None if best is None else list(best.names),
            'iterations': None if best is None else best.iterations,
            'before': self.before, 'after': self.after,
            'condition_number': (None if self.identifiability is None
                                 else self.identifiability.condition_number),
            'identifiability': (None if self.identifiability is None
                                else self.identifiability.to_dict()),
            'methods': {k: v.to_dict() for k, v in self.methods.items()},
            'warnings': self.warnings,
            'units': {'angles': 'rad', 'lengths': 'm', 'variance': 'm^2'},
        })


def _extended(p: kin.FiveBarParams) -> np.ndarray:
    return np.array([p.e, p.l11, p.l12, p.l21, p.l22])


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj


# --------------------------------------------------------------------------- helpers

def reading_errors(sweep: Sweep, params: kin.FiveBarParams, rotation: float = 0.0,
                   mode: str | None = None) -> np.ndarray:
    """m_i - h_i(params, rotation), (N, 2), m: the readings' error under a model."""
    mode = mode or sweep.mode
    prob = mf.make_problem(sweep.dq, sweep.meas, mode=mode, nominal=params, free='home',
                           zero_dq=sweep.zero_dq, rotation=rotation)
    return sweep.meas - mf.predict(prob.x0, prob)


def target_errors(sweep: Sweep, nominal: kin.FiveBarParams | None = None,
                  mode: str | None = None) -> np.ndarray:
    """Desired minus measured position (N, 2), m, the paper's 'before' (module docstring)."""
    mode = mode or sweep.mode
    nominal = nominal or sweep.nominal
    if mode == meas_eq.DISPLACEMENT:
        zero = kin.forward(nominal.home + sweep.zero_dq, nominal).values
        return (sweep.targets - zero) - sweep.meas
    return sweep.targets - sweep.meas


def position_errors(true: kin.FiveBarParams, adopted: kin.FiveBarParams,
                    targets: np.ndarray) -> np.ndarray:
    """P_d - P_a (N, 2), m, for a robot ``true`` commanded by a controller using ``adopted``.

    The controller turns dq = I(P_d, adopted) - adopted.home from its home index; the robot
    reaches F(true.home + dq, true). Simulation only: it needs the truth.
    """
    targets = np.atleast_2d(np.asarray(targets, dtype=float))
    dq = kin.inverse(targets, adopted).values - adopted.home
    return targets - kin.forward(true.home + dq, true).values


def build_problem(sweep: Sweep, param_set: str, mode: str, nominal: kin.FiveBarParams,
                  weighted: bool = True) -> tuple[mf.FitProblem, str]:
    """The FitProblem of a sweep and a description of its weighting."""
    sigma = sweep.reading_sigma() if weighted else None
    if sigma is None:
        how = 'none (no std in the file)' if weighted else 'none (unweighted)'
    else:
        how = ('std / sqrt(n_samples) per reading' if np.any(sweep.std > 0)
               else 'noise_sigma / sqrt(n_samples)')
    prob = mf.make_problem(sweep.dq, sweep.meas, mode=mode, nominal=nominal, free=param_set,
                           zero_dq=sweep.zero_dq, sigma=sigma)
    return prob, how


def _noise_normalized(prob: mf.FitProblem, sweep: Sweep, resid: np.ndarray) -> np.ndarray | None:
    """Residuals in units of the reading noise (chi-square), None when no noise is known."""
    if prob.sigma is not None:
        return resid
    sig = Sweep.reading_sigma(sweep)
    return None if sig is None else resid / sig.ravel()


def _sanity(p: kin.FiveBarParams, nominal: kin.FiveBarParams, prob: mf.FitProblem,
            x: np.ndarray, sweep: Sweep) -> str | None:
    reason = p.validate()
    if reason:
        return f'the identified parameters are invalid: {reason}'
    if np.max(np.abs(p.home - nominal.home)) > MAX_HOME_SHIFT:
        return (f'the identified home is more than {MAX_HOME_SHIFT} rad from the nominal one: '
                'the fit went astray')
    ln, lp = _extended(nominal), _extended(p)
    if np.max(np.abs(lp - ln) / ln) > MAX_LENGTH_CHANGE:
        return (f'an identified length differs from nominal by more than '
                f'{MAX_LENGTH_CHANGE:.0%}: the fit went astray')
    bad = np.flatnonzero(mf.reach_status(x, prob) == kin.UNREACHABLE)
    if bad.size:
        return (f'the identified model cannot reach point index {sweep.index[bad[0]]}: '
                'the fit went astray')
    return None


def _method_nlr(sweep, prob, nominal, param_set, solver, robust) -> MethodResult:
    fitres = reg.fit(prob, solver=solver, robust=robust)
    p, rot = prob.params(fitres.x)
    free_rot = 'rotation' in prob.names
    res = MethodResult('nlr', fitres.success, fitres.status, fitres.message, prob.names,
                       fitres.values, p, rot if free_rot else None, fitres.n_iter,
                       fitres.solver, fitres.nfev)
    res.outliers = [int(sweep.index[i]) for i in fitres.outliers]
    res.jac = fitres.jac
    if not fitres.success:
        res.message = f'regression failed: {fitres.message}'
        return res
    n_res, n_free = fitres.residuals.size, prob.n_free
    res.dof = n_res - n_free
    try:
        cov = st.covariance(fitres.residuals, fitres.jac, fitres.robust_weights)
    except ValueError as exc:
        res.success, res.status, res.message = False, -10, str(exc)
        return res
    res.covariance = cov
    res.correlation = st.correlation(cov)
    res.std = dict(zip(prob.names, (float(v) for v in np.sqrt(np.diag(cov)))))
    if fitres.robust_weights is None:
        ci = st.nlparci(fitres.x, fitres.residuals, fitres.jac)
    else:
        ci = st.intervals_from_cov(fitres.x, cov, res.dof)
    res.ci95 = {n: (float(lo), float(hi)) for n, (lo, hi) in zip(prob.names, ci)}
    err = sweep.meas - mf.predict(fitres.x, prob)
    res.after = st.error_stats(err)
    res.residual_rms = float(np.sqrt(np.mean(err ** 2)))
    jn = fitres.jac / np.linalg.norm(fitres.jac, axis=0)
    s = np.linalg.svd(jn, compute_uv=False)
    res.condition_number = float(s[0] / s[-1]) if s[-1] > 0 else float('inf')
    suggestion = ("the robot differs from the paper's model: try --params extended"
                  if param_set != 'extended' else
                  'errors outside even the extended model remain (backlash, elasticity, a '
                  'misaligned mirror?)')
    res.chi2 = st.chi2_test(_noise_normalized(prob, sweep, fitres.residuals), n_free,
                            suggestion=suggestion)
    res.message = fitres.message
    return res


def _method_iterative(sweep, prob, tol, update) -> MethodResult:
    hprob = prob.with_free(mf.PARAM_SETS['home'])
    out = itm.iterate(hprob, tol=tol, update=update)
    p, _ = hprob.params(out.x)
    res = MethodResult('iterative', out.success, out.status, out.message, hprob.names,
                       dict(zip(hprob.names, (float(v) for v in out.x))), p, None, out.n_iter,
                       f'E_G {update} update, tol {tol:g} rad', out.n_iter + 1,
                       eg_history=list(out.eg_history))
    if out.residuals is None:
        return res
    res.dof = out.dof
    err = sweep.meas - mf.predict(out.x, hprob)
    res.after = st.error_stats(err)
    res.residual_rms = float(np.sqrt(np.mean(err ** 2)))
    if out.cov is not None:
        res.covariance = out.cov
        res.correlation = st.correlation(out.cov)
        res.std = dict(zip(hprob.names, (float(v) for v in np.sqrt(np.diag(out.cov)))))
        ci = st.intervals_from_cov(out.x, out.cov, out.dof)
        res.ci95 = {n: (float(lo), float(hi)) for n, (lo, hi) in zip(hprob.names, ci)}
    if out.sensitivity is not None:
        res.condition_number = float(np.linalg.cond(out.sensitivity))
    res.chi2 = st.chi2_test(_noise_normalized(hprob, sweep, out.residuals), 2)
    return res


# --------------------------------------------------------------------------- facade

def identify(
    sweep: Sweep, *, method: str = 'nlr', param_set: str = 'home', mode: str | None = None,
    nominal: kin.FiveBarParams | None = None, robust: bool = False, weighted: bool = True,
    solver: str = 'gn', tol: float = itm.DEFAULT_TOL, update: str = 'sensitivity',
    raise_on_refusal: bool = False,
) -> IdentificationReport:
    """Identify the robot from a sweep; see the module docstring.

    method: 'nlr' (regression), 'iterative' (paper III.A, home only) or 'both' (nlr preferred).
    param_set: 'home' | 'home+lengths' | 'extended' (the regression's free set).
    mode / nominal: override the sweep's meta. robust: Cauchy loss against outliers.
    weighted: weight readings by std / sqrt(n_samples) when the file has them.
    solver: 'gn' | 'lm' | 'trf'; tol, update: of the iterative method.
    """
    if method not in METHODS:
        raise ValueError(f'method must be one of {", ".join(METHODS)}, got {method!r}')
    if param_set not in PARAM_SETS:
        raise ValueError(f'param_set must be one of {", ".join(PARAM_SETS)}, got {param_set!r}')
    if solver not in reg.SOLVERS:
        raise ValueError(f'solver must be one of {", ".join(reg.SOLVERS)}, got {solver!r}')
    if update not in itm.UPDATES:
        raise ValueError(f'update must be one of {", ".join(itm.UPDATES)}, got {update!r}')
    if not isinstance(sweep, Sweep):
        raise ValueError('sweep must be a Sweep (fivebar_calibration.sweep_csv)')
    mode = mode or sweep.mode
    nominal = nominal or sweep.nominal
    if mode is not None and mode not in meas_eq.MODES:
        raise ValueError(f'mode must be one of {", ".join(meas_eq.MODES)}, got {mode!r}')

    def finish(success, message, params=None, methods=None, preferred=None, info=None,
               weighting='', warnings=None, after=None, ci95=None):
        params = params or nominal
        ext = param_set == 'extended' and success and preferred == 'nlr'
        rep = IdentificationReport(
            success, message, params, params.home, params.link_lengths,
            _extended(params) if ext else None,
            (methods[preferred].frame_rotation if ext else None),
            ci95 or {}, before, after or {}, methods or {}, preferred, mode, param_set,
            nominal, sweep.n_points, weighting, info, warnings or [])
        if not success and raise_on_refusal:
            raise IdentificationError(message, rep)
        return rep

    before = {}
    if mode is None:
        return finish(False, 'measurement mode unknown: the sweep has no mode line '
                             '(give mode= / --mode displacement|absolute)')
    before = st.error_stats(target_errors(sweep, nominal, mode))
    try:
        prob, weighting = build_problem(sweep, param_set, mode, nominal, weighted)
    except ValueError as exc:
        return finish(False, f'bad input: {exc}')
    noise = None
    if prob.sigma is None and sweep.meta.get('noise_sigma') is not None:
        noise = float(np.max(sweep.meta['noise_sigma'])) / math.sqrt(
            max(float(np.median(sweep.n_samples)), 1.0))
    info = ident.assess(prob, noise=noise, param_set=param_set)
    if not info.identifiable:
        return finish(False, f'refused: {info.message}', info=info, weighting=weighting)

    methods: dict[str, MethodResult] = {}
    warnings: list[str] = []
    if method in ('nlr', 'both'):
        methods['nlr'] = _method_nlr(sweep, prob, nominal, param_set, solver, robust)
    if method in ('iterative', 'both'):
        methods['iterative'] = _method_iterative(sweep, prob, tol, update)
        if param_set != 'home':
            warnings.append('the iterative method identifies the home only; lengths kept at '
                            'nominal')
    preferred = 'nlr' if 'nlr' in methods else 'iterative'
    best = methods[preferred]
    if method == 'both' and not methods['iterative'].success:
        warnings.append(f'iterative method: {methods["iterative"].message}')
    if not best.success:
        return finish(False, f'{preferred}: {best.message}', methods=methods,
                      preferred=preferred, info=info, weighting=weighting, warnings=warnings)
    x_best = np.array([best.estimates[n] for n in best.names])
    bprob = prob if preferred == 'nlr' else prob.with_free(mf.PARAM_SETS['home'])
    reason = _sanity(best.params, nominal, bprob, x_best, sweep)
    if reason:
        best.success = False
        return finish(False, f'{preferred}: refused: {reason}', methods=methods,
                      preferred=preferred, info=info, weighting=weighting, warnings=warnings)
    if best.covariance is not None:
        post = ident.assess(bprob, x_best, cov=best.covariance, param_set=param_set,
                            jac=best.jac)
        info = post
        if not post.identifiable:
            return finish(False, f'refused: {post.message}', methods=methods,
                          preferred=preferred, info=info, weighting=weighting,
                          warnings=warnings)
    if best.chi2 is not None and best.chi2.available and best.chi2.adequate is False:
        warnings.append(best.chi2.message)
    if best.outliers:
        warnings.append(f'{len(best.outliers)} outlying point(s) down-weighted: index '
                        f'{", ".join(str(i) for i in best.outliers[:10])}')
    a = best.after
    msg = (f'{preferred} ({param_set}, {mode}): home {best.params.theta10:.6f}, '
           f'{best.params.theta20:.6f} rad; mean error {before["mean"] * 1e3:.4g} -> '
           f'{a["mean"] * 1e3:.4g} mm')
    if warnings:
        msg += f'; warning: {warnings[0]}'
    return finish(True, msg, best.params, methods, preferred, info, weighting, warnings,
                  best.after, best.ci95)
