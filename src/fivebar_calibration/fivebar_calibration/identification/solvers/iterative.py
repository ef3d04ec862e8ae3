"""The paper's iterative geometric method (III.A): drive the global mean error E_G to zero.

With the home estimate theta0 the model predicts the reading h_i(theta0) of every point; the
global error is the mean error vector (paper eq. 10, model minus measurement)::

    E_G(theta0) = 1/n sum_i (h_i(theta0) - m_i)          (2-vector, m)

and the home is updated until the update is below ``tol`` (paper: 5e-4 rad). Two updates:

* ``'sensitivity'`` (default): Newton on E_G = 0 with E_G's real 2 x 2 sensitivity
  G = dE_G/dtheta0 = 1/n sum_i dh_i/dtheta0 (analytic, model_fit.model_jacobian):
  delta = -G^-1 E_G. In absolute mode G is close to the manipulator Jacobian at the home point and
  the method is nearly as accurate as the regression. In displacement mode h_i depends on the home
  only through P_i - P_zero, G is nearly singular (a pure home shift moves all points almost
  alike and the zero point with them) and the noise in E_G is amplified: it converges, but is
  tens of times less accurate than the regression (docs/paper.md; measured by ``study``).
* ``'home_jacobian'``: the paper's literal update through the manipulator Jacobian at the home
  point, delta = -J_home^-1 E_G (rotated into the interferometer frame). It matches the
  sensitivity update in absolute mode; in displacement mode E_G hardly changes with the home, so
  it walks off and does not converge. Kept to show that.

The method frees the home only (E_G has two components); the lengths and the frame rotation stay
at the problem's fixed values. Its covariance is the delta-method (sandwich) one of an estimator
solving E_G = 0: cov = G^-1 Sigma_E G^-T with Sigma_E = 1/n^2 sum_i diag(sigma_i^2), sigma_i the
readings' standard deviations when the problem has them, else s^2 = |r|^2 / (2n - 2) from the
residuals at the estimate (conservative: E_G = 0 does not minimise them, so where the estimate
is off they hold more than the noise).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fivebar_calibration.identification import methods as mth
from fivebar_calibration.identification import model_fit as mf
from fivebar_calibration.identification import param_sets as ps
from fivebar_interfaces_py.model import kinematics as kin
from fivebar_interfaces_py.model import measurement as meas_eq

UPDATES = ('sensitivity', 'home_jacobian')
DEFAULT_TOL = 5e-4
#: A home estimate this far (rad) from the start means the iteration walked off.
MAX_EXCURSION = 0.5


@dataclass
class IterativeResult:
    """Outcome of the iterative method (scipy-like: success, status, message)."""

    x: np.ndarray                      # (2,) home estimate, rad
    success: bool
    status: int                        # 1 converged, 0 iteration limit, -1 singular, -2 diverged
    message: str
    n_iter: int
    eg_history: list[float]            # |E_G| at each estimate, m (first: at the start)
    x_history: list[np.ndarray] = field(default_factory=list)
    eg: np.ndarray | None = None       # final E_G (2,), m
    sensitivity: np.ndarray | None = None   # final G (2, 2), m/rad
    residuals: np.ndarray | None = None     # (2N,) weighted residuals at x
    cov: np.ndarray | None = None           # (2, 2), rad^2
    dof: int = 0


def global_error(x: np.ndarray, problem: mf.FitProblem) -> np.ndarray:
    """E_G (2,), m: mean of model-minus-measured readings (unweighted, as the paper)."""
    return np.mean(mf.predict(x, problem) - problem.meas, axis=0)


def _sensitivity(x: np.ndarray, problem: mf.FitProblem) -> np.ndarray:
    return mf.model_jacobian(x, problem).mean(axis=0)


def _home_jacobian(x: np.ndarray, problem: mf.FitProblem) -> np.ndarray:
    p, rot = problem.params(x)
    # d(reading)/dtheta0 at the home point itself: the paper's "inverse kinematics" update
    return meas_eq.rotation_matrix(rot).T @ kin.jacobian(p.home, p)


def iterate(
    problem: mf.FitProblem, x0: np.ndarray | None = None, *, tol: float = DEFAULT_TOL,
    max_iter: int = 200, update: str = 'sensitivity', refine: bool = True,
) -> IterativeResult:
    """Run the iterative method on a home-only problem (the methods.ITERATIVE_SET parameters).

    Stops when the largest update component is below ``tol`` rad. With ``refine`` (default) the
    update that met the tolerance is applied too, so the result is one step past it: Newton's
    quadratic convergence then makes it exact to far below ``tol`` at no extra cost.
    """
    home = ps.get(mth.ITERATIVE_SET).free
    if tuple(problem.names) != home:
        raise ValueError(f'the iterative method identifies the home only: free {", ".join(home)}')
    if update not in UPDATES:
        raise ValueError(f'update must be one of {", ".join(UPDATES)}, got {update!r}')
    if not tol > 0:
        raise ValueError('tol must be positive')
    x = np.array(problem.x0 if x0 is None else x0, dtype=float)
    eg = global_error(x, problem)
    history, xs = [float(np.linalg.norm(eg))], [x.copy()]
    status, message = 0, f'no convergence in {max_iter} iterations'
    g = None
    it = 0
    start_scale = max(history[0], 1e-300)
    for it in range(1, max_iter + 1):
        g = _sensitivity(x, problem) if update == 'sensitivity' else _home_jacobian(x, problem)
        if np.linalg.cond(g) > 1e12:
            status, message = -1, 'the update matrix is singular'
            break
        delta = -np.linalg.solve(g, eg)
        small = np.max(np.abs(delta)) < tol
        if not small or refine:
            x = x + delta
            eg = global_error(x, problem)
            history.append(float(np.linalg.norm(eg)))
            xs.append(x.copy())
        if (not np.all(np.isfinite(x)) or history[-1] > 1e3 * start_scale
                or np.max(np.abs(x - xs[0])) > MAX_EXCURSION):
            status, message = -2, (f'diverged: the home moved more than {MAX_EXCURSION:g} rad '
                                   f'or |E_G| grew (|E_G| = {history[-1]:.3g} m)')
            break
        if small:
            status, message = 1, f'converged: update below {tol:g} rad after {it} iterations'
            break
    result = IterativeResult(x, status == 1, status, message, it, history, xs, eg)
    if g is not None and np.all(np.isfinite(x)):
        _attach_covariance(result, problem)
    return result


def _attach_covariance(result: IterativeResult, problem: mf.FitProblem) -> None:
    x = result.x
    r = mf.residuals(x, problem)
    n = problem.n_points
    dof = 2 * n - 2
    result.residuals = r
    result.dof = dof
    g = _sensitivity(x, problem)
    result.sensitivity = g
    if dof < 1:
        return
    # E_G = 0 does not minimise the residuals, so they overstate the noise wherever the
    # estimate is off (displacement mode): use the readings' own std when the problem has them
    if problem.sigma is not None:
        var = problem.sigma ** 2
    else:
        var = np.full((n, 2), float(r @ r) / dof)
    sigma_e = np.diag(var.sum(axis=0)) / n ** 2
    try:
        g_inv = np.linalg.inv(g)
    except np.linalg.LinAlgError:
        return
    result.cov = g_inv @ sigma_e @ g_inv.T
