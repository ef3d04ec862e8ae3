"""Predicted accuracy of a calibrated robot: the identified covariance through the kinematics.

Pure numpy/scipy (no rclpy). Once the driver adopts the identified parameters p^, its
``corrected_pose`` at joint increments dq (from the home index) is F(p^.home + dq, p^); the
robot is at F(p.home + dq, p). To first order the difference is J_p(q) (p^ - p), with J_p the
end point's Jacobian with respect to the robot parameters (``kinematics.param_jacobian``; the
home angles enter through q). With Cov(p^) = S (the fit's s^2 (J^T W J)^-1 of the free
parameters, ``MethodResult.covariance``) the position error has the 2 x 2 covariance

    C(q) = J_p(q) T S T^T J_p(q)^T

(T maps the free parameters onto the robot's seven: l1 moves l11 and l12 together; the frame
rotation moves only the interferometer's readings, not the robot, and drops out). The 95 %
region of the end point is the ellipse e^T C^-1 e <= k; its radius figure is the semi-major
axis times sqrt(k) (``radius95``), the circle that holds the ellipse. k = chi2_0.95(2) = 5.99
when C is known; S carries the fit's estimate s^2 of the noise scale, so with the fit's
degrees of freedom given k = 2 F_0.95(2, dof) (6.19 at dof 93, the 7 x 7 grid's
home+lengths fit), as the parameters' t intervals (``statistics.nlparci``) do in one dimension.

The figures are absolute, in ``fivebar_base`` (the error of ``corrected_pose``); with
``zero_q`` they are relative to the end point at zero_q (what a displacement-mode verification,
zeroed there, can measure). They describe the noise's share of the error only: errors outside
the model (backlash, thermal drift) are not in the covariance, except that an inadequate model
inflates s^2 (bench/bench_prediction_coverage.py measures how optimistic that leaves it).

``accuracy_map`` evaluates the radius over a lattice of reachable, not near-singular poses of
the whole workspace and summarises it inside the calibrated region (the convex hull of the
swept points, ``swept_points``: the sweep in the calibrated model's frame) and over the
workspace. Everything is in SI (m); reports convert to µm.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import spatial, special

from fivebar_calibration.identification import param_sets as ps
from fivebar_interfaces_py.model import kinematics as kin

#: chi-square 95 % quantile with 2 degrees of freedom (C known).
CHI2_95_2D = float(special.chdtri(2, 0.05))   # the chi2 quantile (scipy.stats' chi2.ppf)
#: Default lattice step of the workspace map, m.
DEFAULT_STEP = 0.002


def robot_tie(names: Sequence[str]) -> np.ndarray:
    """(7, p) map from free parameters ``names`` to kinematics.PARAM_NAMES (rotation: none)."""
    tie = np.zeros((len(kin.PARAM_NAMES), len(names)))
    for j, name in enumerate(names):
        try:
            slots = ps.PARAMETERS[name].slots
        except KeyError:
            raise ValueError(f'unknown parameter {name!r}; known: '
                             f'{", ".join(ps.PARAMETERS)}') from None
        for slot in slots:
            if slot in kin.PARAM_NAMES:
                tie[kin.PARAM_NAMES.index(slot), j] = 1.0
    return tie


def _check_cov(cov: np.ndarray, names: Sequence[str]) -> np.ndarray:
    c = np.asarray(cov, dtype=float)
    if c.shape != (len(names), len(names)):
        raise ValueError(f'covariance must be {len(names)} x {len(names)} for parameters '
                         f'{", ".join(names)}, got shape {c.shape}')
    if not np.all(np.isfinite(c)):
        raise ValueError('covariance must be finite')
    return 0.5 * (c + c.T)


def position_covariance(q: np.ndarray, params: kin.FiveBarParams, cov: np.ndarray,
                        names: Sequence[str], zero_q: np.ndarray | None = None) -> np.ndarray:
    """Covariance (..., 2, 2), m^2, of the end point at absolute joint angles q (..., 2).

    ``cov`` (p, p) is the covariance of the free parameters ``names`` (SI); ``zero_q`` (2,)
    makes it the covariance relative to the end point there (displacement mode).
    """
    s = _check_cov(cov, names)
    tie = robot_tie(names)
    q = np.asarray(q, dtype=float)
    jac = kin.param_jacobian(q, params) @ tie                       # (..., 2, p)
    if zero_q is not None:
        jac = jac - kin.param_jacobian(np.asarray(zero_q, dtype=float), params) @ tie
    return jac @ s @ np.swapaxes(jac, -1, -2)


def semi_axes(cov2: np.ndarray) -> np.ndarray:
    """(..., 2) standard deviations along the principal axes (major, minor), m."""
    c = np.asarray(cov2, dtype=float)
    a, b, d = c[..., 0, 0], 0.5 * (c[..., 0, 1] + c[..., 1, 0]), c[..., 1, 1]
    mid, half = 0.5 * (a + d), np.sqrt(0.25 * (a - d) ** 2 + b * b)
    return np.sqrt(np.clip(np.stack([mid + half, mid - half], axis=-1), 0.0, None))


def quantile95(dof: int | None = None) -> float:
    """k of the 95 % ellipse e^T C^-1 e <= k: 2 F_0.95(2, dof) with the noise scale estimated
    from dof residual degrees of freedom, chi2_0.95(2) without (module docstring)."""
    if dof is None:
        return CHI2_95_2D
    if dof < 1:
        raise ValueError(f'dof must be at least 1, got {dof}')
    return float(2.0 * special.fdtri(2, dof, 0.95))   # the F quantile (f.ppf)


def radius95(cov2: np.ndarray, dof: int | None = None) -> np.ndarray:
    """The 95 % radius figure (...,), m: semi-major axis of the 95 % ellipse."""
    return semi_axes(cov2)[..., 0] * np.sqrt(quantile95(dof))


def mahalanobis2(err: np.ndarray, cov2: np.ndarray) -> np.ndarray:
    """e^T C^-1 e (...,) of error vectors (..., 2) under covariances (..., 2, 2)."""
    e = np.asarray(err, dtype=float)
    sol = np.linalg.solve(np.asarray(cov2, dtype=float), e[..., None])[..., 0]
    return np.sum(e * sol, axis=-1)


def inside95(err: np.ndarray, cov2: np.ndarray, dof: int | None = None) -> np.ndarray:
    """True where the error vector (..., 2) lies inside the predicted 95 % ellipse."""
    return mahalanobis2(err, cov2) <= quantile95(dof)


@dataclass
class Workspace:
    """A lattice over the workspace: axes xs (nx,), ys (ny,), m; ``mask`` (ny, nx) the
    reachable, not near-singular nodes (within joint limits), ``points``/``q`` (K, 2) them."""

    xs: np.ndarray
    ys: np.ndarray
    mask: np.ndarray
    points: np.ndarray
    q: np.ndarray


def workspace(params: kin.FiveBarParams, step: float = DEFAULT_STEP,
              margin: float = kin.DEFAULT_SINGULARITY_MARGIN,
              lower: Sequence[float] | None = None,
              upper: Sequence[float] | None = None) -> Workspace:
    """The reachable lattice of ``params`` (believed joint angles inside [lower, upper])."""
    if not (np.isfinite(step) and step > 0):
        raise ValueError(f'step must be positive (m), got {step}')
    reach = max(params.l11 + params.l21, params.l12 + params.l22)
    xs = np.arange(-params.e - reach, params.e + reach + 0.5 * step, step)
    ys = np.arange(-reach, reach + 0.5 * step, step)
    xx, yy = np.meshgrid(xs, ys)
    pts = np.column_stack([xx.ravel(), yy.ravel()])
    res = kin.inverse(pts, params, margin)
    ok = res.ok
    for bound, sign in ((lower, 1.0), (upper, -1.0)):
        if bound is not None and len(bound) == 2:
            ok &= np.all(sign * (res.values - np.asarray(bound, dtype=float)) >= 0, axis=1)
    return Workspace(xs, ys, ok.reshape(xx.shape), pts[ok], res.values[ok])


def swept_points(params: kin.FiveBarParams, dq: np.ndarray) -> np.ndarray:
    """(N, 2) m: where ``params`` (the calibrated model) puts the end point at the sweep's joint
    increments ``dq`` (N, 2) rad from the home index: the points the robot swept, in the frame
    of the ``corrected_pose`` it reports once calibrated. The sweep's targets are the nominal
    model's points, which the robot never reached (millimetres off before calibration)."""
    dq = np.atleast_2d(np.asarray(dq, dtype=float))
    return kin.forward(params.home + dq, params, classify=False).values


def inside_hull(points: np.ndarray, region: np.ndarray) -> np.ndarray:
    """(K,) True for points inside the convex hull of ``region`` (M, 2); none if degenerate."""
    region = np.atleast_2d(np.asarray(region, dtype=float))
    if region.shape[0] < 3:
        return np.zeros(len(points), dtype=bool)
    try:
        tri = spatial.Delaunay(region)
    except spatial.QhullError:   # collinear points span no area
        return np.zeros(len(points), dtype=bool)
    return tri.find_simplex(np.asarray(points, dtype=float), tol=1e-12) >= 0


def hull_outline(region: np.ndarray) -> np.ndarray:
    """Closed outline (V + 1, 2) of the convex hull of ``region``, m; the points if degenerate."""
    region = np.atleast_2d(np.asarray(region, dtype=float))
    try:
        v = spatial.ConvexHull(region).vertices
    except (spatial.QhullError, ValueError):
        return region
    return region[np.append(v, v[0])]


def _stats(values: np.ndarray) -> dict[str, float | int | None]:
    if values.size == 0:
        return {'n': 0, 'mean': None, 'max': None, 'median': None}
    return {'n': int(values.size), 'mean': float(values.mean()), 'max': float(values.max()),
            'median': float(np.median(values))}


@dataclass
class AccuracyMap:
    """The predicted 95 % radius over the workspace lattice (NaN off the reachable nodes), m:
    absolute (``radius``) and, in displacement mode, relative to the zero point."""

    space: Workspace
    radius: np.ndarray            # (ny, nx) m, absolute (fivebar_base)
    region: np.ndarray            # (M, 2) the calibrated (sweep) points, m
    region_radius: np.ndarray     # (M,) the absolute radius at those points, m
    inside: np.ndarray            # (ny, nx) bool: lattice nodes inside the region's hull
    margin: float
    names: tuple[str, ...]
    dof: int | None = None                     # the fit's residual degrees of freedom
    relative: np.ndarray | None = None         # (ny, nx) m, relative to the zero point
    region_relative: np.ndarray | None = None  # (M,) m
    zero_point: np.ndarray | None = None       # (2,) m

    def quantile_text(self) -> str:
        return 'chi2_0.95(2)' if self.dof is None else f'2 F_0.95(2, {self.dof})'

    def _figures(self, radius: np.ndarray, at_region: np.ndarray) -> dict:
        r_in = np.concatenate([radius[self.inside & self.space.mask], at_region])
        r = radius[self.space.mask]
        return {'sweep_region': _stats(r_in[np.isfinite(r_in)]),
                'workspace': _stats(r[np.isfinite(r)])}

    def summary(self) -> dict:
        """JSON-ready figures, m: inside the region (its lattice nodes and the points
        themselves) and over the reachable workspace; absolute, and relative to the zero
        point when there is one."""
        out: dict[str, Any] = {
            'quantity': 'radius of the predicted 95 % position region (semi-major axis of the '
                        f'95 % ellipse x sqrt({self.quantile_text()}) = '
                        f'{np.sqrt(quantile95(self.dof)):.4f} sigma)',
            'frame': 'fivebar_base (absolute: the error of corrected_pose)', 'units': 'm',
            'free_parameters': list(self.names),
            'region': 'convex hull of the swept points (calibrated model)',
            'lattice_step': float(self.space.xs[1] - self.space.xs[0])
            if self.space.xs.size > 1 else None,
            'singularity_margin': self.margin, 'workspace_nodes': int(self.space.mask.sum()),
        }
        out.update(self._figures(self.radius, self.region_radius))
        if self.relative is not None and self.region_relative is not None:
            out['relative_to_zero_point'] = dict(
                self._figures(self.relative, self.region_relative),
                zero_point=None if self.zero_point is None else self.zero_point.tolist())
        return out


def accuracy_map(params: kin.FiveBarParams, cov: np.ndarray, names: Sequence[str],
                 region: np.ndarray, *, step: float = DEFAULT_STEP,
                 margin: float = kin.DEFAULT_SINGULARITY_MARGIN,
                 lower: Sequence[float] | None = None, upper: Sequence[float] | None = None,
                 zero_q: np.ndarray | None = None, dof: int | None = None) -> AccuracyMap:
    """The predicted 95 % radius over the workspace of ``params``; ``region`` (M, 2) the swept
    points (m, in the frame of ``params``: ``swept_points``) whose hull is the calibrated
    region; ``zero_q`` (2,) rad adds the figures relative to the end point there
    (displacement mode); ``dof`` the fit's residual degrees of freedom (``quantile95``)."""
    names = tuple(names)
    region = np.atleast_2d(np.asarray(region, dtype=float))
    space = workspace(params, step, margin, lower, upper)
    q_region = kin.inverse(region, params).values
    xx, yy = np.meshgrid(space.xs, space.ys)
    inside = inside_hull(np.column_stack([xx.ravel(), yy.ravel()]), region).reshape(xx.shape)

    def radii(zq: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        grid = np.full(space.mask.shape, np.nan)
        grid[space.mask] = radius95(position_covariance(space.q, params, cov, names, zq), dof)
        return grid, radius95(position_covariance(q_region, params, cov, names, zq), dof)

    absolute, at_region = radii(None)
    out = AccuracyMap(space, absolute, region, at_region, inside, float(margin), names, dof)
    if zero_q is not None:
        out.relative, out.region_relative = radii(np.asarray(zero_q, dtype=float))
        out.zero_point = kin.forward(np.asarray(zero_q, dtype=float), params).values
    return out


def from_report(report, region: np.ndarray, zero_dq: Sequence[float] = (0.0, 0.0),
                **kwargs) -> AccuracyMap | None:
    """The map of an IdentificationReport's adopted method (relative figures too in
    displacement mode, zeroed at home + zero_dq); None when it has no covariance. ``region``:
    the swept points in the identified model's frame (``swept_points(report.params, dq)``)."""
    best = report.methods.get(report.preferred or '')
    if not report.success or best is None or best.covariance is None:
        return None
    zero_q = (report.params.home + np.asarray(zero_dq, dtype=float)
              if report.mode == 'displacement' else None)
    return accuracy_map(report.params, best.covariance, best.names, region, zero_q=zero_q,
                        dof=best.dof or None, **kwargs)
