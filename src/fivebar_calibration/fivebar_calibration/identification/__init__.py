"""Identification of the five-bar's home offsets and link lengths from interferometer sweeps.

Pure numpy/scipy (no rclpy). The facade is one call::

    from fivebar_calibration.identification import identify
    report = identify(sweep, method=DEFAULT_METHOD, param_set=DEFAULT_PARAM_SET)
    if report.success:
        adopt(report.driver_parameters())   # {driver parameter name: values}, SI
    else:
        log(report.message)                 # refused: nothing to adopt

``identify(sweep, *, method=DEFAULT_METHOD, param_set=DEFAULT_PARAM_SET, mode=None,
nominal=None, robust=False, weighted=True, solver='gn', tol=5e-4, update='sensitivity',
raise_on_refusal=False) -> IdentificationReport``; refusals come back as ``success=False`` with
the reason in ``message`` (or raise ``IdentificationError`` with ``raise_on_refusal=True``).
``report.adequacy`` is the chi-square verdict (``adequate``, ``chi2``, ``p_value``,
``suggested_param_set``, ``text``). See ``facade`` for how before/after are computed.

One registry per concept: ``PARAM_SETS`` / ``DEFAULT_PARAM_SET`` (``param_sets``: free
parameters, units and display, the mapping to the driver's parameters) and ``METHODS`` /
``DEFAULT_METHOD`` (``methods``).

Signs: ``*_errors`` are believed minus measured, ``*_residuals`` measured minus model.

* ``position_errors(true, adopted, targets)``: P_d - P_a (N, 2) of a robot ``true`` driven by a
  controller using ``adopted`` (simulation: the true positioning error after calibration);
* ``target_errors(sweep)``: desired minus measured, the 'before' of a sweep;
  ``reading_residuals(sweep, params, rotation)``: measured minus model readings, its 'after';
* ``holdout`` / ``kfold`` (validation), ``select_poses`` (optimal pose selection),
  ``assess`` (identifiability).

Modules: ``param_sets`` and ``methods`` (the registries), ``model_fit`` (residuals and analytic
Jacobian, incl. frame rotation and the displacement zero point), ``regression`` (Gauss-Newton,
LM, TRF, robust), ``iterative`` (the paper's E_G iteration), ``statistics`` (nlparci,
covariance, chi-square, Table III figures), ``results`` (the report types),
``identifiability``, ``validation``, ``pose_selection``.
"""

from importlib import import_module
from typing import TYPE_CHECKING, Any

from fivebar_calibration.identification.methods import DEFAULT_METHOD, METHODS
from fivebar_calibration.identification.param_sets import DEFAULT as DEFAULT_PARAM_SET
from fivebar_calibration.identification.param_sets import PARAM_SETS, ParamSet

if TYPE_CHECKING:
    from fivebar_calibration.identification.analysis.identifiability import Identifiability, assess
    from fivebar_calibration.identification.analysis.pose_selection import (
        PoseSelection,
        select_from_jacobian,
        select_poses,
    )
    from fivebar_calibration.identification.analysis.statistics import Adequacy
    from fivebar_calibration.identification.analysis.validation import (
        ValidationResult,
        holdout,
        kfold,
    )
    from fivebar_calibration.identification.facade import (
        IdentificationError,
        IdentificationReport,
        MethodResult,
        build_problem,
        identify,
        position_errors,
        reading_residuals,
        target_errors,
    )

#: Where each name of the facade lives. They load on first use (PEP 562): the registries above
#: are all that a node needs to declare its parameters, and importing the fit (scipy.optimize,
#: scipy.stats: ~0.8 s) waits for the first identification.
_LAZY = {
    **dict.fromkeys(('IdentificationError', 'IdentificationReport', 'MethodResult',
                     'build_problem', 'identify', 'position_errors', 'reading_residuals',
                     'target_errors'), 'facade'),
    **dict.fromkeys(('Identifiability', 'assess'), 'analysis.identifiability'),
    **dict.fromkeys(('PoseSelection', 'select_from_jacobian', 'select_poses'),
                    'analysis.pose_selection'),
    'Adequacy': 'analysis.statistics',
    **dict.fromkeys(('ValidationResult', 'holdout', 'kfold'), 'analysis.validation'),
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    value = getattr(import_module(f'.{module}', __name__), name)
    globals()[name] = value
    return value

__all__ = [
    'DEFAULT_METHOD', 'DEFAULT_PARAM_SET', 'METHODS', 'PARAM_SETS', 'ParamSet', 'Adequacy',
    'IdentificationError', 'IdentificationReport', 'MethodResult', 'build_problem', 'identify',
    'position_errors', 'reading_residuals', 'target_errors', 'Identifiability', 'assess',
    'PoseSelection', 'select_from_jacobian', 'select_poses', 'ValidationResult', 'holdout',
    'kfold',
]
