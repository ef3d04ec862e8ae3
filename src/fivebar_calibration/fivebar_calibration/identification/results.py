"""The data types ``identify`` returns: one method's result and the identification report.

Pure numpy (no rclpy). Values SI (rad, m); ``to_dict`` gives JSON-ready dicts (non-finite
numbers become None). What the adopted model means for the driver and for people comes from the
parameter-set registry (``param_sets``): ``IdentificationReport.driver_parameters()`` and
``values()``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fivebar_calibration.identification import param_sets as ps
from fivebar_calibration.identification.analysis import identifiability as ident
from fivebar_calibration.identification.analysis import statistics as st
from fivebar_interfaces_py.contract import names as contract
from fivebar_interfaces_py.model import kinematics as kin


class IdentificationError(ValueError):
    """A refused identification; ``.report`` holds the IdentificationReport with the reason."""

    def __init__(self, message: str, report: IdentificationReport | None = None) -> None:
        super().__init__(message)
        self.report = report


@dataclass
class MethodResult:
    """One method's outcome. Values SI (rad, m); ``names`` are the free parameters."""

    name: str                          # a single method of methods.SINGLE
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
        return jsonable({
            'name': self.name, 'success': self.success, 'status': self.status,
            'message': self.message, 'free_parameters': list(self.names),
            'estimates': self.estimates, 'home_position': self.params.home,
            'link_lengths': self.params.link_lengths,
            'link_lengths_extended': ps.per_link_lengths(self.params),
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
    """What ``identify`` returns; see the facade's docstring for before/after.

    ``param_set`` is the set asked for, ``identified_set`` the one the adopted method freed
    (the iterative method frees the home only), None when refused. ``adequacy`` is the
    chi-square verdict of the adopted method's fit (None when no noise level is known).
    ``suggested_mode`` is the measurement mode the readings look like when it is not the one
    the fit used (``residual_patterns.mode_mismatch``; the reason is the first warning), else
    None.
    """

    success: bool
    message: str
    params: kin.FiveBarParams          # identified (preferred method), nominal when refused
    home_position: np.ndarray          # (2,) rad
    link_lengths: np.ndarray           # (3,) e, l1, l2, m
    link_lengths_extended: np.ndarray | None   # (5,) e, l11, l12, l21, l22, m (per-link sets)
    frame_rotation: float | None       # rad (sets freeing the rotation)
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
    identified_set: str | None = None
    adequacy: st.Adequacy | None = None
    suggested_mode: str | None = None

    @property
    def covariance(self) -> np.ndarray | None:
        m = self.methods.get(self.preferred or '')
        return None if m is None else m.covariance

    def driver_parameters(self) -> dict[str, list[float]]:
        """{driver parameter name: values} adopting the identified model; {} when refused."""
        if not self.success or self.identified_set is None:
            return {}
        return ps.get(self.identified_set).driver_parameters(self.params)

    def values(self) -> dict[str, float]:
        """Identified values by parameter name (SI); {} when refused."""
        if not self.success or self.identified_set is None:
            return {}
        return ps.get(self.identified_set).values(self)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict, SI units; non-finite numbers become None."""
        best = self.methods.get(self.preferred or '')
        return jsonable({
            'success': self.success, 'message': self.message,
            'preferred_method': self.preferred, 'mode': self.mode,
            'param_set': self.param_set, 'identified_set': self.identified_set,
            'n_points': self.n_points, 'weighting': self.weighting,
            'home_position': self.home_position, 'link_lengths': self.link_lengths,
            'link_lengths_extended': self.link_lengths_extended,
            'frame_rotation': self.frame_rotation,
            'params': dict(zip(kin.PARAM_NAMES, self.params.vector(), strict=True)),
            'values': self.values(), 'driver_parameters': self.driver_parameters(),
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
            'adequacy': None if self.adequacy is None else self.adequacy.to_dict(),
            'suggested_mode': self.suggested_mode,
            'methods': {k: v.to_dict() for k, v in self.methods.items()},
            'warnings': self.warnings,
            'units': {'angles': 'rad', 'lengths': 'm', 'variance': 'm^2'},
        })


def extended_lengths(driver: dict[str, list[float]]) -> np.ndarray | None:
    """link_lengths_extended of a driver_parameters dict as an array, None when off ([])."""
    ext = driver.get(contract.P_LINK_LENGTHS_EXTENDED) or []
    return np.array(ext) if len(ext) else None


def jsonable(obj):
    """``obj`` with numpy values turned into JSON types; non-finite floats become None."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj
