"""Nonlinear regression of the free parameters (paper III.B): Gauss-Newton, LM and TRF.

``fit(problem, solver=...)`` minimises the sum of squared (weighted) residuals of
``model_fit.residuals`` with the analytic Jacobian of ``model_fit.jacobian``:

* ``'gn'`` (default, the paper's method): Gauss-Newton on the column-scaled Jacobian (scale =
  column norms at the start, so radians and metres weigh alike), step halving when the cost
  rises. It stops when the next step would be below ``xtol`` relative to the scaled parameters,
  or below ``stat_tol`` standard errors of every parameter (iterating further cannot change the
  estimate in any way that matters statistically; with noise-free data the standard errors
  vanish and the first rule decides), or when the cost stalls. Both rules are tested before the
  step is taken, so the result keeps the exact residuals of its x. With many points (more than
  ``WARM_START_MIN``) it first converges on an evenly spread subsample and continues on all
  points from there: the full-data iterations then start within the subsample's standard
  errors, which saves most of them, and may reuse the Jacobian for up to ``MAX_CHORD_STEPS``
  steps (chord steps; the Jacobian returned is then that of an iterate at most that many steps
  back, which differs by ~1e-4 relative: immaterial for the covariance).
* ``'lm'`` / ``'trf'``: ``scipy.optimize.least_squares`` with the analytic Jacobian and
  ``x_scale`` set to the same column scaling.
* ``robust=True``: a first ordinary fit, a robust scale s from the median absolute deviation of
  its residuals (1.4826 MAD), then ``least_squares(method='trf', loss='cauchy',
  f_scale=2.385 s)`` from there (95 % efficient for Gaussian noise; the influence of a far
  outlier decays as 1/r, where soft-L1 keeps it at f_scale). Points with a residual component
  beyond 4 s (s re-estimated from the robust fit) are reported as outliers. The covariance then
  uses the IRLS weights rho'(z) = 1 / (1 + z).

The result carries the residuals and the Jacobian at the solution, which ``statistics`` turns
into intervals and covariances.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from fivebar_calibration.identification import model_fit as mf

SOLVERS = ('gn', 'lm', 'trf')
#: Gauss-Newton warm-starts on a subsample above this many points.
WARM_START_MIN = 8192
WARM_START_POINTS = 2048
ROBUST_F_SCALE = 2.385
ROBUST_OUTLIER = 4.0
#: Full-data steps after a warm start that may reuse the Jacobian before it is re-evaluated.
MAX_CHORD_STEPS = 2


@dataclass
class FitResult:
    """Outcome of one regression (scipy-like: success, status, message)."""

    x: np.ndarray
    names: tuple[str, ...]
    success: bool
    status: int                 # >0 converged (1 step, 2 statistical, 3 cost stalled), <=0 not
    message: str
    solver: str
    n_iter: int
    nfev: int
    njev: int
    residuals: np.ndarray       # (2N,) weighted residuals at x
    jac: np.ndarray             # (2N, p) weighted Jacobian at x
    cost: float                 # 0.5 * sum(residuals**2)
    robust_weights: np.ndarray | None = None   # (2N,) IRLS weights when robust
    outliers: list[int] = field(default_factory=list)   # row numbers of outlying points
    x_history: list[np.ndarray] = field(default_factory=list)

    @property
    def values(self) -> dict[str, float]:
        return dict(zip(self.names, (float(v) for v in self.x), strict=True))


# The products over the 2N rows are einsum loops, not BLAS: the threaded BLAS wakes its worker
# threads for every call, and on a busy 2-core machine they then spin on the cores the fit needs
# (r @ r took 7 ms against einsum's 0.06 ms for 2e5 rows at load 3, J^T r 6 ms against 0.5 ms).
def _half_sq(r: np.ndarray) -> float:
    """0.5 |r|^2."""
    return 0.5 * float(np.einsum('i,i->', r, r))


def _column_scale(jac: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.einsum('ij,ij->j', jac, jac))
    # a column that is identically zero (parameter without effect) keeps unit scale; the
    # identifiability check refuses such sets before any fit
    return np.where(d > 0, d, 1.0)


def _scaled_inverse(jt: np.ndarray, d: np.ndarray) -> np.ndarray | None:
    """(Js^T Js)^-1 of the column-scaled Jacobian Js = J / d (jt = J^T, parameter-major), None
    when singular. Computed once per Jacobian: chord steps reuse it."""
    a = np.einsum('ij,kj->ik', jt, jt) / np.outer(d, d)
    try:
        inv = np.linalg.inv(np.linalg.cholesky(a))
    except np.linalg.LinAlgError:
        return None
    return inv.T @ inv


def _gn_step(jt: np.ndarray, d: np.ndarray, a_inv: np.ndarray | None,
             r: np.ndarray) -> np.ndarray:
    """Scaled GN step dz (x moves by dz / d): normal equations, least squares when singular."""
    if a_inv is not None:
        return -(a_inv @ (np.einsum('ij,j->i', jt, r) / d))
    step, *_ = np.linalg.lstsq(jt.T / d, -r, rcond=None)
    return step


def gauss_newton(
    problem: mf.FitProblem, x0: np.ndarray | None = None, *, max_iter: int = 100,
    xtol: float = 1e-12, stat_tol: float = 1e-2, ftol: float = 1e-15,
    warm_start: bool = True,
) -> FitResult:
    """Gauss-Newton with column scaling and step halving (see the module docstring)."""
    x = np.array(problem.x0 if x0 is None else x0, dtype=float)
    nfev = njev = 0
    history = []
    warm = warm_start and problem.n_points > WARM_START_MIN
    if warm:
        rows = np.unique(np.linspace(0, problem.n_points - 1, WARM_START_POINTS).astype(int))
        sub = gauss_newton(problem.subset(rows), x, max_iter=max_iter, xtol=xtol,
                           stat_tol=stat_tol, ftol=ftol, warm_start=False)
        if sub.success:
            x = sub.x
        else:
            warm = False
        nfev, njev = sub.nfev, sub.njev
        history.extend(sub.x_history)
    r = mf.residuals(x, problem)
    if not np.all(np.isfinite(r)):
        return _fail(problem, x, r, 'residuals are not finite at the initial point', 'gn', nfev)
    jt = mf.jacobian_pm(x, problem)          # (p, 2N): J^T J and J^T r are BLAS products
    nfev, njev = nfev + 1, njev + 1
    d = _column_scale(jt.T)
    a_inv = _scaled_inverse(jt, d)
    cost = _half_sq(r)
    status, message = 0, f'maximum number of iterations ({max_iter}) reached'
    n_dof = max(r.size - x.size, 1)
    it = 0
    chord = 0
    for it in range(1, max_iter + 1):  # noqa: B007 - it is reported after the loop
        dz = _gn_step(jt, d, a_inv, r)
        if not np.all(np.isfinite(dz)):
            status, message = -1, 'the Gauss-Newton step is not finite (singular Jacobian)'
            break
        # Converged when the next step would not matter: tested before taking it, so the
        # result keeps the exact residuals and Jacobian of x.
        if np.linalg.norm(dz) <= xtol * (xtol + np.linalg.norm(d * x)):
            status, message = 1, 'converged: step below xtol'
            break
        if a_inv is not None:
            # standard errors of the scaled parameters, nlparci's s^2 = |r|^2 / (n - p)
            se = np.sqrt(np.maximum(np.diag(a_inv), 0.0) * 2.0 * cost / n_dof)
            if np.all(np.abs(dz) <= stat_tol * se):
                status, message = 2, f'converged: next step below {stat_tol:g} standard errors'
                break
        t = 1.0
        while True:
            xn = x + t * dz / d
            rn = mf.residuals(xn, problem)
            nfev += 1
            cn = _half_sq(rn) if np.all(np.isfinite(rn)) else np.inf
            if cn <= cost or t < 1e-6:
                break
            t *= 0.5
        if not cn <= cost:
            status, message = -2, 'no decrease of the cost along the Gauss-Newton step'
            break
        decrease = cost - cn
        x, r, cost = xn, rn, cn
        history.append(x.copy())
        if warm and chord < MAX_CHORD_STEPS:
            # After a warm start the full-data iterates move by about a subsample standard
            # error, over which the Jacobian changes by ~1e-4 relative: keep it (a chord step)
            # and save the most expensive evaluation. Its fixed point differs from the exact
            # one by that relative change times the step, far below stat_tol standard errors.
            chord += 1
        else:
            jt = mf.jacobian_pm(x, problem)
            a_inv = _scaled_inverse(jt, d)
            njev += 1
            chord = 0
        if decrease <= ftol * cost:
            status, message = 3, 'converged: cost stalled'
            break
    return FitResult(x, problem.names, status > 0, status, message, 'gn', it, nfev, njev, r,
                     jt.T, cost, x_history=history)


def _fail(problem, x, r, message, solver, nfev):
    p = x.size
    return FitResult(x, problem.names, False, -3, message, solver, 0, nfev, 0, r,
                     np.zeros((r.size, p)), np.inf)


def _scipy(problem: mf.FitProblem, x0: np.ndarray, method: str, loss: str = 'linear',
           f_scale: float = 1.0) -> FitResult:
    r0 = mf.residuals(x0, problem)
    if not np.all(np.isfinite(r0)):
        return _fail(problem, x0, r0, 'residuals are not finite at the initial point', method, 1)
    scale = 1.0 / _column_scale(mf.jacobian(x0, problem))
    res = least_squares(mf.residuals, x0, jac=mf.jacobian, args=(problem,), method=method,
                        x_scale=scale, loss=loss, f_scale=f_scale, xtol=1e-12, ftol=1e-12,
                        gtol=1e-12, max_nfev=200 * (x0.size + 1))
    r = mf.residuals(res.x, problem)
    j = mf.jacobian(res.x, problem)
    return FitResult(res.x, problem.names, bool(res.success), int(res.status), res.message,
                     method, int(res.nfev), int(res.nfev), int(res.njev or 0), r, j,
                     _half_sq(r))


def fit(
    problem: mf.FitProblem, *, solver: str = 'gn', robust: bool = False,
    x0: np.ndarray | None = None,
) -> FitResult:
    """Regress the free parameters of ``problem``; see the module docstring for the solvers."""
    if solver not in SOLVERS:
        raise ValueError(f'solver must be one of {", ".join(SOLVERS)}, got {solver!r}')
    x0 = np.array(problem.x0 if x0 is None else x0, dtype=float)
    if x0.shape != (problem.n_free,) or not np.all(np.isfinite(x0)):
        raise ValueError(f'x0 must be {problem.n_free} finite values')
    first = gauss_newton(problem, x0) if solver == 'gn' else _scipy(problem, x0, solver)
    if not robust or not first.success:
        return first
    scale = 1.4826 * float(np.median(np.abs(first.residuals)))
    if not scale > 0:
        return first   # an exact fit has nothing to down-weight
    f_scale = ROBUST_F_SCALE * scale
    res = _scipy(problem, first.x, 'trf', loss='cauchy', f_scale=f_scale)
    z = (res.residuals / f_scale) ** 2
    res.robust_weights = 1.0 / (1.0 + z)      # cauchy: rho'(z)
    s_rob = 1.4826 * float(np.median(np.abs(res.residuals)))
    far = np.abs(res.residuals.reshape(-1, 2)) > ROBUST_OUTLIER * s_rob
    res.outliers = [int(i) for i in np.flatnonzero(far.any(axis=1))]
    res.solver = f'{solver}+trf(cauchy)'
    res.n_iter += first.n_iter
    res.nfev += first.nfev
    res.njev += first.njev
    return res
