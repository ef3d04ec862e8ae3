"""Statistics of a fit: nlparci intervals, covariance, correlation, chi-square, error statistics.

* ``nlparci(x, resid, jac)``: 95 % intervals exactly as MATLAB's ``nlparci`` computes them:
  dof = n - p, s^2 = |r|^2 / dof, var_j = s^2 [(J^T J)^-1]_jj through the QR factor of J
  (``v = sum(inv(R)**2, axis=1) * s^2``), half-width t_{1-alpha/2, dof} * sqrt(var_j).
* ``covariance`` / ``correlation``: s^2 (J^T J)^-1 and its normalised form; with IRLS weights
  (robust fits) s^2 and J^T J carry the weights.
* ``chi2_test``: model adequacy. With the reading standard deviations known (weighted fit) the
  sum of squared weighted residuals follows chi^2(n - p) when the model is right; a p-value
  below ``alpha`` (default 1e-3) says the model leaves more than the noise. ``Adequacy`` is
  the structured verdict an identification reports (with the parameter set to try next).
* ``error_stats``: Table III statistics of position-error vectors (N, 2): per-point norms, their
  mean, max, sample variance (ddof = 1, MATLAB's ``var``) and RMS, in m (m^2 for variance).

Residuals and Jacobians are those of ``model_fit`` (weighted when the problem is).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np


def _special() -> Any:
    """scipy.special, imported at first use: the report's error figures (``error_stats``) need
    only numpy, and a calibration node imports them at start. Its distribution functions rather
    than scipy.stats' (which calls them): the same quantiles, without the 0.4-0.7 s of CPU
    that importing scipy.stats costs every process that identifies."""
    from scipy import special  # start-up: see above
    return special


def _check(resid: np.ndarray, jac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r = np.asarray(resid, dtype=float).ravel()
    j = np.asarray(jac, dtype=float)
    if j.ndim != 2 or j.shape[0] != r.size:
        raise ValueError(f'jacobian must have shape ({r.size}, p), got {j.shape}')
    if r.size <= j.shape[1]:
        raise ValueError(f'{r.size} residuals for {j.shape[1]} parameters leave no degrees of '
                         'freedom for the variance')
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(j))):
        raise ValueError('residuals and jacobian must be finite')
    return r, j


def _r_inverse(j: np.ndarray) -> np.ndarray:
    r_factor = np.linalg.qr(j, mode='r')
    p = j.shape[1]
    if np.linalg.matrix_rank(r_factor) < p:
        raise ValueError('the jacobian is rank deficient: the parameters are not identifiable')
    return np.linalg.solve(r_factor, np.eye(p))


def nlparci(x: np.ndarray, resid: np.ndarray, jac: np.ndarray,
            alpha: float = 0.05) -> np.ndarray:
    """(p, 2) confidence intervals [lo, hi] of MATLAB's nlparci (see module docstring)."""
    r, j = _check(resid, jac)
    n, p = j.shape
    dof = n - p
    mse = float(r @ r) / dof
    r_inv = _r_inverse(j)
    v = np.sum(r_inv ** 2, axis=1) * mse
    delta = np.sqrt(v) * _special().stdtrit(dof, 1.0 - alpha / 2.0)
    x = np.asarray(x, dtype=float)
    return np.column_stack([x - delta, x + delta])


def covariance(resid: np.ndarray, jac: np.ndarray, weights: np.ndarray | None = None,
               ) -> np.ndarray:
    """s^2 (J^T W J)^-1 with s^2 = sum(w r^2) / (n - p); W = I unless IRLS weights are given."""
    r, j = _check(resid, jac)
    if weights is not None:
        w = np.sqrt(np.asarray(weights, dtype=float).ravel())
        r, j = r * w, j * w[:, None]
    n, p = j.shape
    mse = float(r @ r) / (n - p)
    r_inv = _r_inverse(j)
    return (r_inv @ r_inv.T) * mse


def correlation(cov: np.ndarray) -> np.ndarray:
    sd = np.sqrt(np.diag(cov))
    sd = np.where(sd > 0, sd, 1.0)
    return cov / np.outer(sd, sd)


def intervals_from_cov(x: np.ndarray, cov: np.ndarray, dof: int,
                       alpha: float = 0.05) -> np.ndarray:
    """t intervals x +- t_{1-alpha/2, dof} sqrt(diag(cov)), (p, 2)."""
    t = _special().stdtrit(max(dof, 1), 1.0 - alpha / 2.0)
    delta = np.sqrt(np.maximum(np.diag(cov), 0.0)) * t
    return np.column_stack([x - delta, x + delta])


@dataclass
class Chi2Test:
    """Model adequacy: is the weighted residual sum of squares consistent with the noise?"""

    available: bool
    chi2: float | None = None
    dof: int | None = None
    reduced: float | None = None          # chi2 / dof: ~1 when the residuals are noise
    p_value: float | None = None          # P(chi2_dof >= chi2)
    adequate: bool | None = None
    message: str = ''

    def to_dict(self) -> dict:
        return asdict(self)


def chi2_test(normalized_resid: np.ndarray | None, n_free: int,
              alpha: float = 1e-3) -> Chi2Test:
    """Chi-square test of residuals already divided by their noise standard deviations.

    ``None`` (no noise level known) gives an unavailable test with a message saying so. The
    messages name no interface's flags: ``Adequacy`` carries the suggestion as data.
    """
    if normalized_resid is None:
        return Chi2Test(False, message='no noise level known (no std in the file and no '
                                       'noise_sigma): chi-square test not available')
    r = np.asarray(normalized_resid, dtype=float).ravel()
    dof = r.size - n_free
    if dof < 1:
        return Chi2Test(False, message='no degrees of freedom left for the chi-square test')
    chi2 = float(r @ r)
    p = float(_special().chdtrc(dof, chi2))
    red = chi2 / dof
    if p < alpha:
        return Chi2Test(True, chi2, dof, red, p, False,
                        f'model inadequate: residuals are {np.sqrt(red):.3g} x the measurement '
                        f'noise (chi2 = {chi2:.4g}, dof = {dof}, p = {p:.2g})')
    low = float(_special().chdtr(dof, chi2))
    if low < alpha:
        msg = (f'residuals are smaller than the stated noise ({np.sqrt(red):.3g} x, '
               f'p = {low:.2g}): the std column overstates the noise')
        return Chi2Test(True, chi2, dof, red, p, True, msg)
    return Chi2Test(True, chi2, dof, red, p, True,
                    f'residuals consistent with the measurement noise (chi2/dof = {red:.3g}, '
                    f'p = {p:.2g})')


@dataclass
class Adequacy:
    """The model-adequacy verdict of an identification, as data for each interface to phrase.

    ``suggested_param_set`` names the registered set to try when the model is inadequate: the
    one the residual pattern's nested tests name (None when it is adequate, no larger set
    exists, or the residual pattern names no larger set); ``text`` is a sentence without any
    flag. ``causes``: the likely unmodelled causes the residual pattern suggests
    (``residual_patterns.Cause.to_dict()``, detected ones in the order selected: ``name``,
    ``cause``, ``share`` of the residual variance,
    ``p_value``, ``estimates`` SI with their ``uncertainty`` (1 sd), ``remedy`` key,
    ``remedy_text``; a larger set's ``param_set`` and nested ``steps``, an outlier's
    ``points``), empty when adequate or none is detected.
    """

    adequate: bool
    chi2: float
    dof: int
    p_value: float
    reduced: float
    suggested_param_set: str | None
    text: str
    causes: list[dict[str, Any]] = field(default_factory=list)

    @classmethod
    def from_test(cls, test: Chi2Test, larger: str | None,
                  patterns: Any = None) -> Adequacy | None:
        """The verdict of an available test (None otherwise); ``larger``: the next larger set;
        ``patterns``: the ``residual_patterns.Analysis`` of the fit's residuals (or None).

        An inadequate model suggests the larger set the residual pattern names (the nested
        tests' ``param_set`` of its ``larger_set`` cause), else none: a pattern outside every
        set (backlash is not removed by more lengths), an analysis that names no cause (the
        larger sets were tested and explain nothing) and one that could not be made (it cannot
        tell) suggest no set on a guess. Without an analysis (``patterns`` None) the next
        larger set is suggested, as the only thing left to try."""
        if not test.available:
            return None
        # an available test has all its figures
        assert test.chi2 is not None and test.dof is not None and test.p_value is not None
        assert test.reduced is not None
        text, suggest = test.message, None if test.adequate else larger
        found = list(patterns.detected) if patterns is not None and not test.adequate else []
        if patterns is not None and not test.adequate:
            suggest = next((getattr(c, 'param_set', None) or larger for c in found
                            if c.name == 'larger_set'), None)
            if found:
                text += '; the residuals suggest ' + '; '.join(c.evidence() for c in found)
                if suggest is None and larger:
                    text += ' (a larger parameter set does not model it)'
            elif getattr(patterns, 'available', True):
                text += ('; no residual pattern tested (a larger parameter set, direction, '
                         'once per revolution, time, beam scale, a single point) explains it: '
                         'the cause is unknown')
            else:
                text += f'; the cause cannot be told: {patterns.message}'
        if not test.adequate and larger is None:
            text += '; errors outside even the largest model remain' + (
                ' (backlash, elasticity, a misaligned mirror?)' if patterns is None else '')
        return cls(bool(test.adequate), float(test.chi2), int(test.dof), float(test.p_value),
                   float(test.reduced), suggest, text, [c.to_dict() for c in found])

    def to_dict(self) -> dict:
        return asdict(self)


def error_stats(err: np.ndarray) -> dict[str, float]:
    """Table III statistics of error vectors (N, 2) or norms (N,), m: mean, max, variance, rms."""
    e = np.asarray(err, dtype=float)
    d = np.linalg.norm(e, axis=-1) if e.ndim == 2 else np.abs(e)
    n = int(d.size)
    if n == 0:
        return {'n': 0, 'mean': float('nan'), 'max': float('nan'), 'variance': float('nan'),
                'rms': float('nan')}
    return {
        'n': n,
        'mean': float(d.mean()),
        'max': float(d.max()),
        'variance': float(d.var(ddof=1)) if n > 1 else 0.0,
        'rms': float(np.sqrt(np.mean(d * d))),
    }
