"""``identify(sweep, ...)``: the one call the calibration node and the ``identify`` CLI make.

It runs the chosen method(s) (``methods``) on a recorded ``Sweep`` for a registered parameter
set (``param_sets``) and returns an ``IdentificationReport`` (``results``): identified
parameters, 95 % intervals, covariance/correlation, before/after statistics, the model-adequacy
verdict (``adequacy``) and the identifiability assessment. Refusals (not identifiable, no
convergence, a result that cannot describe the robot) come back as ``success=False`` with a
one-line ``message`` and ``params`` equal to the nominal model, i.e. nothing to adopt; with
``raise_on_refusal=True`` they raise ``IdentificationError`` (carrying ``.report``) instead.
Bad arguments (unknown method or parameter-set names) raise ValueError at once. Messages name no
interface's flags: suggestions are data (``adequacy.suggested_param_set``,
``identifiability.suggested_param_set``) for each interface to phrase.

Signs: ``*_errors`` are believed minus measured (desired or model position minus the
measurement), ``*_residuals`` measured minus model.

Before/after statistics (Table III: mean, max, variance, RMS of per-point error norms, m):

* before: the error between the desired and the measured position with the nominal model, as
  the paper's experiment measures it. Absolute mode: e_i = P_d,i - m_i (targets vs readings).
  Displacement mode: the readings are displacements from the zero point, so the measured
  position is taken as the zero point's desired position plus the reading:
  e_i = (P_d,i - P_d,zero) - m_i with P_d,zero = F(nominal home + zero_dq, nominal) (the
  nominal home point when zero_dq = 0). No frame rotation is assumed.
* after: what remains at the measured points once the identified model is adopted, predicted
  from the fit: r_i = m_i - h_i(identified) (residuals, unweighted, m). Adopting the model
  makes the controller put the model's end point on P_d, so the robot lands off by the model's
  error there. In displacement mode this is the error of each point relative to the zero
  point: the zero point's own absolute error is not observable from displacements.

Verification helpers: ``position_errors(true, adopted, targets)`` gives the true positioning
error P_d - P_a (N, 2) of a robot ``true`` driven by a controller that adopted ``adopted``
(simulation, where the truth is known); ``reading_residuals(sweep, params, rotation)`` the
residuals m_i - h_i(params) of a sweep's readings under any parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fivebar_calibration.identification import methods as mth
from fivebar_calibration.identification import model_fit as mf
from fivebar_calibration.identification import param_sets as ps
from fivebar_calibration.identification.analysis import identifiability as ident
from fivebar_calibration.identification.analysis import residual_patterns as rpat
from fivebar_calibration.identification.analysis import statistics as st
from fivebar_calibration.identification.results import (
    IdentificationError,
    IdentificationReport,
    MethodResult,
    extended_lengths,
    jsonable,
)
from fivebar_calibration.identification.solvers import iterative as itm
from fivebar_calibration.identification.solvers import regression as reg
from fivebar_calibration.sweep.record import Sweep
from fivebar_interfaces_py.model import kinematics as kin
from fivebar_interfaces_py.model import measurement as meas_eq

__all__ = ['IdentificationError', 'IdentificationReport', 'MethodResult', 'build_problem',
           'identify', 'jsonable', 'position_errors', 'reading_residuals', 'target_errors']

#: A fit that moved the home by more than this (rad) or a length by more than this fraction
#: went astray: refused rather than adopted.
MAX_HOME_SHIFT = 0.5
MAX_LENGTH_CHANGE = 0.1


# --------------------------------------------------------------------------- helpers

def reading_residuals(sweep: Sweep, params: kin.FiveBarParams, rotation: float = 0.0,
                      mode: str | None = None) -> np.ndarray:
    """m_i - h_i(params, rotation), (N, 2), m: measured minus model readings."""
    mode = mode or sweep.mode
    if mode is None:   # neither given nor in the sweep: make_problem's refusal of a bad mode
        raise ValueError(f'mode must be one of {", ".join(meas_eq.MODES)}, got None')
    return sweep.meas - mf.predicted_readings(sweep.dq, params, mode, sweep.zero_dq, rotation)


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
    ln, lp = ps.per_link_lengths(nominal), ps.per_link_lengths(p)
    if np.max(np.abs(lp - ln) / ln) > MAX_LENGTH_CHANGE:
        return (f'an identified length differs from nominal by more than '
                f'{MAX_LENGTH_CHANGE:.0%}: the fit went astray')
    bad = np.flatnonzero(mf.reach_status(x, prob) == kin.UNREACHABLE)
    if bad.size:
        return (f'the identified model cannot reach point index {sweep.index[bad[0]]}: '
                'the fit went astray')
    return None


def _method_nlr(sweep: Sweep, prob: mf.FitProblem, solver: str, robust: bool) -> MethodResult:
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
    res.std = dict(zip(prob.names, (float(v) for v in np.sqrt(np.diag(cov))), strict=True))
    if fitres.robust_weights is None:
        ci = st.nlparci(fitres.x, fitres.residuals, fitres.jac)
    else:
        ci = st.intervals_from_cov(fitres.x, cov, res.dof)
    res.ci95 = {n: (float(lo), float(hi)) for n, (lo, hi) in zip(prob.names, ci, strict=True)}
    err = sweep.meas - mf.predict(fitres.x, prob)
    res.after = st.error_stats(err)
    res.residual_rms = float(np.sqrt(np.mean(err ** 2)))
    jn = fitres.jac / np.linalg.norm(fitres.jac, axis=0)
    s = np.linalg.svd(jn, compute_uv=False)
    res.condition_number = float(s[0] / s[-1]) if s[-1] > 0 else float('inf')
    res.chi2 = st.chi2_test(_noise_normalized(prob, sweep, fitres.residuals), n_free)
    res.message = fitres.message
    return res


def _method_iterative(sweep: Sweep, prob: mf.FitProblem, tol: float,
                      update: str) -> MethodResult:
    hprob = prob.with_free(ps.get(mth.ITERATIVE_SET).free)
    out = itm.iterate(hprob, tol=tol, update=update)
    p, _ = hprob.params(out.x)
    res = MethodResult('iterative', out.success, out.status, out.message, hprob.names,
                       dict(zip(hprob.names, (float(v) for v in out.x), strict=True)), p, None,
                       out.n_iter,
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
        res.std = dict(zip(hprob.names, (float(v) for v in np.sqrt(np.diag(out.cov))),
                           strict=True))
        ci = st.intervals_from_cov(out.x, out.cov, out.dof)
        res.ci95 = {n: (float(lo), float(hi)) for n, (lo, hi) in zip(hprob.names, ci, strict=True)}
    if out.sensitivity is not None:
        res.condition_number = float(np.linalg.cond(out.sensitivity))
    res.chi2 = st.chi2_test(_noise_normalized(hprob, sweep, out.residuals), 2)
    return res


# --------------------------------------------------------------------------- facade

@dataclass
class _Run:
    """The state of one ``identify`` call, and how it turns into a report."""

    sweep: Sweep
    mode: str | None
    nominal: kin.FiveBarParams
    param_set: str
    raise_on_refusal: bool
    before: dict = field(default_factory=dict)
    weighting: str = ''
    info: ident.Identifiability | None = None
    methods: dict[str, MethodResult] = field(default_factory=dict)
    preferred: str | None = None
    warnings: list[str] = field(default_factory=list)
    patterns: dict = field(default_factory=dict)   # residual_patterns.Analysis per method
    mode_check: tuple[str, str] | None = None   # (the mode the readings look like, why)

    def identified_set(self) -> ps.ParamSet:
        """The set the preferred method frees (the iterative method frees the home only)."""
        return ps.get(self.param_set if self.preferred == 'nlr' else mth.ITERATIVE_SET)

    def adequacy(self) -> st.Adequacy | None:
        """The chi-square verdict of the preferred method, None when there is none."""
        best = self.methods.get(self.preferred or '')
        if best is None or best.chi2 is None:
            return None
        if best.chi2.adequate is False and best.name not in self.patterns:
            # a failed or refused fit's residuals say nothing about what the model lacks
            self.patterns[best.name] = rpat.for_fit(
                self.sweep, best.params, best.names, self.mode, best.frame_rotation or 0.0
            ) if best.success else rpat.Analysis(
                False, message='the fit failed, so its residuals name no cause')
        return st.Adequacy.from_test(best.chi2, self.identified_set().larger,
                                     self.patterns.get(best.name))

    def finish(self, success: bool, message: str) -> IdentificationReport:
        if not success and self.mode_check is not None:
            message += f'; {self.mode_check[1]}'
        best = self.methods.get(self.preferred or '')
        pset = self.identified_set()
        if success:
            assert best is not None   # success means the preferred method succeeded
            params, after, ci95 = best.params, best.after, best.ci95
            ext = extended_lengths(pset.driver_parameters(params))
            rotation = best.frame_rotation if pset.frees_rotation else None
        else:
            params, after, ci95, ext, rotation = self.nominal, {}, {}, None, None
        rep = IdentificationReport(
            success, message, params, params.home, params.link_lengths, ext, rotation, ci95,
            self.before, after, self.methods, self.preferred, self.mode, self.param_set,
            self.nominal, self.sweep.n_points, self.weighting, self.info, self.warnings,
            pset.name if success else None, self.adequacy(),
            self.mode_check[0] if self.mode_check else None)
        if not success and self.raise_on_refusal:
            raise IdentificationError(message, rep)
        return rep


def _check_arguments(sweep: Sweep, method: str, param_set: str, solver: str, update: str,
                     mode: str | None) -> None:
    mth.check(method)
    ps.get(param_set)
    if solver not in reg.SOLVERS:
        raise ValueError(f'solver must be one of {", ".join(reg.SOLVERS)}, got {solver!r}')
    if update not in itm.UPDATES:
        raise ValueError(f'update must be one of {", ".join(itm.UPDATES)}, got {update!r}')
    if not isinstance(sweep, Sweep):
        raise ValueError('sweep must be a Sweep (fivebar_calibration.formats.sweep_csv)')
    if mode is not None and mode not in meas_eq.MODES:
        raise ValueError(f'mode must be one of {", ".join(meas_eq.MODES)}, got {mode!r}')


def _noise_level(prob: mf.FitProblem, sweep: Sweep) -> float | None:
    """Noise of one averaged reading from meta noise_sigma, m, when the fit is unweighted."""
    if prob.sigma is not None or sweep.meta.get('noise_sigma') is None:
        return None
    return float(np.max(sweep.meta['noise_sigma'])) / math.sqrt(
        max(float(np.median(sweep.n_samples)), 1.0))


def identify(
    sweep: Sweep, *, method: str = mth.DEFAULT_METHOD, param_set: str = ps.DEFAULT,
    mode: str | None = None, nominal: kin.FiveBarParams | None = None, robust: bool = False,
    weighted: bool = True, solver: str = 'gn', tol: float = itm.DEFAULT_TOL,
    update: str = 'sensitivity', raise_on_refusal: bool = False,
) -> IdentificationReport:
    """Identify the robot from a sweep; see the module docstring.

    method: one of methods.METHODS ('nlr' regression, 'iterative' paper III.A home only,
    'both' nlr preferred). param_set: one of param_sets.PARAM_SETS (the regression's free set).
    mode / nominal: override the sweep's meta. robust: Cauchy loss against outliers.
    weighted: weight readings by std / sqrt(n_samples) when the file has them.
    solver: 'gn' | 'lm' | 'trf'; tol, update: of the iterative method.
    """
    _check_arguments(sweep, method, param_set, solver, update, mode)
    run = _Run(sweep, mode or sweep.mode, nominal or sweep.nominal, param_set, raise_on_refusal)
    if run.mode is None:
        return run.finish(False, 'measurement mode unknown: the sweep has no mode line and no '
                                 'mode was given')
    run.before = st.error_stats(target_errors(sweep, run.nominal, run.mode))
    other = meas_eq.ABSOLUTE if run.mode == meas_eq.DISPLACEMENT else meas_eq.DISPLACEMENT
    run.mode_check = rpat.mode_mismatch(
        run.before, st.error_stats(target_errors(sweep, run.nominal, other)), run.mode)
    if run.mode_check is not None:
        run.warnings.append(run.mode_check[1])
    try:
        prob, run.weighting = build_problem(sweep, param_set, run.mode, run.nominal, weighted)
    except ValueError as exc:
        return run.finish(False, f'bad input: {exc}')
    run.info = ident.assess(prob, noise=_noise_level(prob, sweep), param_set=param_set)
    if not run.info.identifiable:
        return run.finish(False, f'refused: {run.info.message}')
    for name in mth.RUNS[method]:
        run.methods[name] = (_method_nlr(sweep, prob, solver, robust) if name == 'nlr'
                             else _method_iterative(sweep, prob, tol, update))
    kept = [n for n in ps.get(param_set).free if n not in ps.get(mth.ITERATIVE_SET).free]
    if 'iterative' in run.methods and kept:
        run.warnings.append(f'the iterative method identifies parameter set '
                            f'{mth.ITERATIVE_SET} only; {", ".join(kept)} kept at nominal')
    run.preferred = mth.RUNS[method][0]
    for name, res in run.methods.items():
        if name != run.preferred and not res.success:
            run.warnings.append(f'{name} method: {res.message}')
    return _adopt(run, prob)


def _adopt(run: _Run, prob: mf.FitProblem) -> IdentificationReport:
    """Check the preferred method's result and turn it into the report."""
    assert run.preferred is not None   # identify sets it before adopting
    best = run.methods[run.preferred]
    if not best.success:
        return run.finish(False, f'{run.preferred}: {best.message}')
    x_best = np.array([best.estimates[n] for n in best.names])
    bprob = prob.with_free(best.names) if best.names != prob.names else prob
    reason = _sanity(best.params, run.nominal, bprob, x_best, run.sweep)
    if reason:
        best.success = False
        return run.finish(False, f'{run.preferred}: refused: {reason}')
    if best.covariance is not None:
        run.info = ident.assess(bprob, x_best, cov=best.covariance, param_set=run.param_set,
                                jac=best.jac)
        if not run.info.identifiable:
            return run.finish(False, f'refused: {run.info.message}')
    adequacy = run.adequacy()
    if adequacy is not None and not adequacy.adequate:
        run.warnings.insert(0, adequacy.text)   # the first warning goes into the message
    if best.outliers:
        run.warnings.append(f'{len(best.outliers)} outlying point(s) down-weighted: index '
                            f'{", ".join(str(i) for i in best.outliers[:10])}')
    msg = (f'{run.preferred} ({run.identified_set().name}, {run.mode}): home '
           f'{best.params.theta10:.6f}, {best.params.theta20:.6f} rad; mean error '
           f'{run.before["mean"] * 1e3:.4g} -> {best.after["mean"] * 1e3:.4g} mm')
    if run.warnings:
        msg += f'; warning: {run.warnings[0]}'
    return run.finish(True, msg)
