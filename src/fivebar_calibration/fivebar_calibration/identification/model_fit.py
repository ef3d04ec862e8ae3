"""Residuals and analytic Jacobian of the measurement model w.r.t. a chosen set of free parameters.

The model of one averaged interferometer reading (docs/paper.md; ``fivebar_interfaces_py``'s
``kinematics.forward`` and ``measurement.to_measurement_frame``)::

    q_i = theta0 + dq_i,                  P_i = F(q_i, L)
    displacement:  h_i = R(phi)^T (P_i - F(theta0 + zero_dq, L))
    absolute:      h_i = R(phi)^T P_i

with theta0 = (theta10, theta20) the joint angles at the home index, L the link lengths and phi
the rotation of the interferometer frame against the base frame. The zero point of displacement
mode moves with the parameters: its Jacobian enters every row (dh_i = R^T (dP_i - dP_zero)).

The full parameter vector is ``FULL_NAMES`` = kinematics.PARAM_NAMES + ('rotation',). A fit frees
a subset of it, named in ``param_sets`` (the registry of free parameters and named sets); ``l1``
and ``l2`` tie both legs' links (l11 = l12, l21 = l22) as the paper's model does. Free
parameters are in SI (rad, m).

Residuals follow scipy's ``fun(x, *args)`` form, measured minus model (m - h, the sign every
``*residuals`` of this package has; ``*errors`` are believed minus measured), divided by the
reading's standard deviation when one is given, flattened as (x_0, y_0, x_1, y_1, ...)::

    least_squares(residuals, problem.x0, jac=jacobian, args=(problem,))

Everything is vectorised over the points; one forward call covers the points and the zero point,
and the Jacobian at the x of the last residuals reuses that forward call and its terms (elbows
and end points: ``kinematics.forward_terms``; the Jacobian is written from the kinematics'
factors, ``param_jacobian_factors``, straight into its final layout). ``jacobian_pm`` is the
Jacobian parameter-major, (p, 2N) C-contiguous, the form Gauss-Newton works with (J^T J and
J^T r as BLAS products); ``jacobian`` is its transpose, a view in Fortran order.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from fivebar_calibration.identification import param_sets as ps
from fivebar_interfaces_py.model import kinematics as kin
from fivebar_interfaces_py.model import measurement as meas_eq

# The free parameters and the named sets live in param_sets; these are views of it.
FULL_NAMES = ps.FULL_NAMES
FULL_UNITS = ps.FULL_UNITS
#: Free-parameter names and the full-vector entries each one moves.
FREE_TO_FULL = {n: p.slots for n, p in ps.PARAMETERS.items()}
FREE_UNITS = {n: p.unit for n, p in ps.PARAMETERS.items()}


def free_names(param_set: str | Sequence[str]) -> tuple[str, ...]:
    """Free names of a named set or an explicit sequence, checked (ValueError with a reason)."""
    if isinstance(param_set, str):
        return ps.get(param_set).free
    names = tuple(param_set)
    if not names:
        raise ValueError('at least one free parameter is needed')
    unknown = [n for n in names if n not in FREE_TO_FULL]
    if unknown:
        raise ValueError(f'unknown parameter(s) {", ".join(unknown)}; '
                         f'known: {", ".join(FREE_TO_FULL)}')
    slots = [s for n in names for s in FREE_TO_FULL[n]]
    if len(set(slots)) != len(slots):
        raise ValueError(f'parameters {", ".join(names)} free the same link twice '
                         '(l1 ties l11 and l12, l2 ties l21 and l22)')
    return names


@dataclass
class FitProblem:
    """Data and fixed parameters of one identification; build it with ``make_problem``.

    ``base`` is the full vector (FULL_NAMES) holding the values of the parameters that are not
    free; ``tie`` maps the free vector x into it: full = base_fixed + tie @ x.
    """

    dq: np.ndarray                 # (N, 2) joint increments from the home index, rad
    meas: np.ndarray               # (N, 2) averaged readings, m (interferometer frame)
    sigma: np.ndarray | None       # (N, 2) standard deviation of each reading, m, or None
    mode: str
    zero_dq: np.ndarray            # (2,) joint increments at which the beams were zeroed, rad
    names: tuple[str, ...]
    base: np.ndarray               # (8,) full vector: fixed values (free slots overwritten)
    tie: np.ndarray                # (8, p) full-vector slots moved by each free parameter
    _cache: dict = field(default_factory=dict, repr=False)
    # (2, N[+1]) contiguous joint-increment columns, the zero point appended in displacement
    # mode: one add gives the joint angles of every forward call (the arrays are not changed
    # after construction)
    _dq_cols: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        dq = np.asarray(self.dq, dtype=float)
        if self.mode == meas_eq.DISPLACEMENT:
            dq = np.vstack([dq, np.asarray(self.zero_dq, dtype=float)])
        self._dq_cols = np.ascontiguousarray(dq.T)

    @property
    def n_points(self) -> int:
        return int(self.dq.shape[0])

    @property
    def n_free(self) -> int:
        return len(self.names)

    @property
    def x0(self) -> np.ndarray:
        """Free values taken from ``base`` (a tied pair starts at its mean)."""
        return (self.tie.T @ self.base) / self.tie.sum(axis=0)

    def full(self, x: np.ndarray) -> np.ndarray:
        """Full vector (FULL_NAMES) for free values x."""
        fixed = self.base * (self.tie.sum(axis=1) == 0)
        return fixed + self.tie @ np.asarray(x, dtype=float)

    def params(self, x: np.ndarray) -> tuple[kin.FiveBarParams, float]:
        """(robot parameters, frame rotation) for free values x."""
        v = self.full(x)
        return kin.FiveBarParams.from_vector(v[:7]), float(v[7])

    def subset(self, rows: np.ndarray) -> FitProblem:
        """The same problem on a subset of the points (validation, pose selection)."""
        rows = np.asarray(rows)
        return FitProblem(self.dq[rows], self.meas[rows],
                          None if self.sigma is None else self.sigma[rows], self.mode,
                          self.zero_dq, self.names, self.base.copy(), self.tie)

    def with_free(self, names: Sequence[str], x: np.ndarray | None = None) -> FitProblem:
        """The same data with another free set, fixed values taken at x (default x0)."""
        base = self.full(self.x0 if x is None else x)
        names = free_names(names)
        return FitProblem(self.dq, self.meas, self.sigma, self.mode, self.zero_dq, names, base,
                          _tie_matrix(names))


def _tie_matrix(names: Sequence[str]) -> np.ndarray:
    tie = np.zeros((len(FULL_NAMES), len(names)))
    for j, n in enumerate(names):
        for slot in FREE_TO_FULL[n]:
            tie[FULL_NAMES.index(slot), j] = 1.0
    return tie


def _as_points(name: str, a, n: int | None = None) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f'{name} must have shape (N, 2), got {arr.shape}')
    if n is not None and arr.shape[0] != n:
        raise ValueError(f'{name} has {arr.shape[0]} rows, expected {n}')
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{name} must be finite')
    return arr


def make_problem(
    dq: np.ndarray, meas: np.ndarray, *, mode: str, nominal: kin.FiveBarParams,
    free: str | Sequence[str] = 'home', zero_dq: Sequence[float] | np.ndarray = (0.0, 0.0),
    sigma: np.ndarray | None = None, rotation: float = 0.0,
) -> FitProblem:
    """Check the inputs and build a FitProblem; ValueError with a plain reason when they are bad.

    ``nominal`` gives the starting values and the values of the parameters that are not free;
    ``sigma`` (N, 2) the standard deviation of each reading (None: unweighted).
    """
    if mode not in meas_eq.MODES:
        raise ValueError(f'mode must be one of {", ".join(meas_eq.MODES)}, got {mode!r}')
    dq = _as_points('dq', dq)
    meas = _as_points('meas', meas, dq.shape[0])
    if dq.shape[0] < 1:
        raise ValueError('no points')
    if sigma is not None:
        sigma = _as_points('sigma', sigma, dq.shape[0])
        if np.any(sigma <= 0):
            raise ValueError('sigma must be positive')
    z = np.asarray(zero_dq, dtype=float)
    if z.shape != (2,) or not np.all(np.isfinite(z)):
        raise ValueError('zero_dq must be two finite numbers')
    reason = nominal.validate()
    if reason:
        raise ValueError(f'nominal parameters: {reason}')
    if not np.isfinite(rotation):
        raise ValueError('rotation must be finite')
    names = free_names(free)
    base = np.append(nominal.vector(), float(rotation))
    return FitProblem(dq, meas, sigma, mode, z, names, base, _tie_matrix(names))


def _joint_angles(problem: FitProblem, p: kin.FiveBarParams) -> np.ndarray:
    """Absolute joint angles of the points, the zero point appended in displacement mode."""
    # a (N[+1], 2) view of (2, N[+1]) contiguous columns: the kinematics reads q[..., 0] and
    # q[..., 1] as contiguous arrays
    return (problem._dq_cols + p.home[:, None]).T


def _forward(x: np.ndarray, problem: FitProblem):
    """Forward kinematics at x, cached for the last x (residuals then jacobian at the same x)."""
    key = np.asarray(x, dtype=float).tobytes()
    if problem._cache.get('key') != key:
        p, rot = problem.params(x)
        q = _joint_angles(problem, p)
        # reach only: singularity measures are not needed on every evaluation; the terms
        # (elbow, A1 -> A2, end point) serve the Jacobian at the same x, and the last x's
        # terms (held by this cache only, its key dropped first) give their arrays to the new
        problem._cache.pop('key', None)
        res, terms = kin.forward_terms(q, p, reuse=problem._cache.pop('terms', None))
        problem._cache.clear()
        problem._cache.update(key=key, p=p, rot=rot, q=q, c=res.values, status=res.status,
                              terms=terms)
    c = problem._cache
    return c['p'], c['rot'], c['c'], c['status']


def _readings(problem: FitProblem, c: np.ndarray, rot: float) -> np.ndarray:
    n = problem.n_points
    zero = c[n] if problem.mode == meas_eq.DISPLACEMENT else None
    return meas_eq.to_measurement_frame(c[:n], problem.mode, zero, rot)


def predict(x: np.ndarray, problem: FitProblem) -> np.ndarray:
    """Model readings h(x), shape (N, 2), m, interferometer frame."""
    _, rot, c, _ = _forward(x, problem)
    return _readings(problem, c, rot)


def reach_status(x: np.ndarray, problem: FitProblem) -> np.ndarray:
    """Reach status (kinematics.OK or UNREACHABLE) of each point under x, shape (N,)."""
    return _forward(x, problem)[3][:problem.n_points]


def residuals(x: np.ndarray, problem: FitProblem) -> np.ndarray:
    """Weighted residuals (m - h(x)) / sigma, measured minus model, shape (2N,)."""
    r = problem.meas - predict(x, problem)
    if problem.sigma is not None:
        r /= problem.sigma
    return r.ravel()


def _side(terms) -> kin.Rhs:
    """Sum of one side's right-hand sides of tied parameters (None: all zero)."""
    total: kin.Rhs = None
    for t in terms:
        if t is not None:
            total = t if total is None else total + t
    return total


def _part(r: kin.Rhs, rows: slice) -> kin.Rhs:
    return r[rows] if isinstance(r, np.ndarray) else r


def _reading_jacobian(x: np.ndarray, problem: FitProblem, out: np.ndarray) -> None:
    """Write the unweighted dh/dx into ``out``, (p, 2, N) of any strides (the layout the caller
    needs is written directly from the kinematics' factors, ``param_jacobian_factors``: each
    free column once, tied links combined and the zero point taken off as it is written)."""
    p, rot, c, _ = _forward(x, problem)
    n = problem.n_points
    cache = problem._cache
    rhs, w1, w2 = kin.param_jacobian_factors(cache['q'], p, c, terms=cache['terms'])
    tie = problem.tie                                               # (8, p), 0/1 entries
    disp = problem.mode == meas_eq.DISPLACEMENT
    pts, zero = slice(0, n), slice(n, n + 1)
    for k in range(tie.shape[1]):
        slots = np.flatnonzero(tie[:7, k])
        if slots.size == 0:   # the frame rotation: no effect on the points themselves
            out[k] = 0.0
            continue
        # a tied pair (l1, l2) moves both links: their right-hand sides add
        r1, r2 = _side(rhs[s][0] for s in slots), _side(rhs[s][1] for s in slots)
        for i in range(2):
            kin.combine_factors(_part(r1, pts), _part(r2, pts), w1[i][pts], w2[i][pts],
                                out[k, i])
            if disp:   # the reading is relative to the zero point
                out[k, i] -= kin.combine_factors(_part(r1, zero), _part(r2, zero),
                                                 w1[i][zero], w2[i][zero], np.empty(1))
    v = c[:n] - c[n] if disp else c[:n]
    if rot != 0.0 or np.any(tie[7]):
        # rows are read as v R (measurement.py): d(v R) = dv R, and d(v R)/dphi = v dR/dphi
        rmat = meas_eq.rotation_matrix(rot)
        jx = out[:, 0].copy()
        out[:, 0] = jx * rmat[0, 0] + out[:, 1] * rmat[1, 0]
        out[:, 1] = jx * rmat[0, 1] + out[:, 1] * rmat[1, 1]
        if np.any(tie[7]):
            drot = np.array([[-np.sin(rot), -np.cos(rot)], [np.cos(rot), -np.sin(rot)]])
            out += tie[7][:, None, None] * (v @ drot).T[None]


def model_jacobian(x: np.ndarray, problem: FitProblem) -> np.ndarray:
    """Unweighted dh/dx, shape (N, 2, p)."""
    out = np.empty((problem.n_free, 2, problem.n_points))
    _reading_jacobian(x, problem, out)
    return out.transpose(2, 1, 0)                                   # (N, 2, p) view


def jacobian_pm(x: np.ndarray, problem: FitProblem) -> np.ndarray:
    """``jacobian`` parameter-major: shape (p, 2N), C-contiguous (its transpose is ``jacobian``).

    The form Gauss-Newton works with: J^T J and J^T r are then contiguous BLAS products.
    """
    n = problem.n_points
    out = np.empty((problem.n_free, n, 2))
    _reading_jacobian(x, problem, out.transpose(0, 2, 1))
    if problem.sigma is not None:
        np.divide(out, -problem.sigma, out=out)
    else:
        np.negative(out, out=out)
    return out.reshape(problem.n_free, 2 * n)


def jacobian(x: np.ndarray, problem: FitProblem) -> np.ndarray:
    """Jacobian of ``residuals``, -dh/dx / sigma, shape (2N, p) (Fortran order)."""
    return jacobian_pm(x, problem).T


def predicted_readings(dq: np.ndarray, params: kin.FiveBarParams, mode: str,
                       zero_dq: Sequence[float] | np.ndarray = (0.0, 0.0),
                       rotation: float = 0.0) -> np.ndarray:
    """Readings h (N, 2), m, that ``params`` predicts at joint increments dq (N, 2), rad."""
    dq = np.atleast_2d(np.asarray(dq, dtype=float))
    prob = make_problem(dq, np.zeros_like(dq), mode=mode, nominal=params, zero_dq=zero_dq,
                        rotation=rotation)
    return predict(prob.x0, prob)
