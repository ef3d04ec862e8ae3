"""Identification of the five-bar's home offsets and link lengths from interferometer sweeps.

Pure numpy/scipy (no rclpy). The facade is one call::

    from fivebar_calibration.identification import identify
    report = identify(sweep, method='nlr', param_set='home+lengths')
    if report.success:
        adopt(report.home_position, report.link_lengths)
    else:
        log(report.message)          # refused: nothing to adopt

``identify(sweep, *, method='nlr'|'iterative'|'both', param_set='home'|'home+lengths'|
'extended', mode=None, nominal=None, robust=False, weighted=True, solver='gn', tol=5e-4,
update='sensitivity', raise_on_refusal=False) -> IdentificationReport``; refusals come back as
``success=False`` with the reason in ``message`` (or raise ``IdentificationError`` with
``raise_on_refusal=True``). See ``facade`` for the report's fields and how before/after are
computed.

Helpers for verification and tools:

* ``position_errors(true, adopted, targets)``: P_d - P_a (N, 2) of a robot ``true`` driven by a
  controller using ``adopted`` (simulation: the true positioning error after calibration);
* ``reading_errors(sweep, params, rotation)`` / ``target_errors(sweep)``: the after / before
  error vectors of a sweep;
* ``holdout`` / ``kfold`` (validation), ``select_poses`` (optimal pose selection),
  ``assess`` (identifiability).

Modules: ``model_fit`` (residuals and analytic Jacobian, incl. frame rotation and the
displacement zero point), ``regression`` (Gauss-Newton, LM, TRF, robust), ``iterative`` (the
paper's E_G iteration), ``statistics`` (nlparci, covariance, chi-square, Table III figures),
``identifiability``, ``validation``, ``pose_selection``.
"""

from .facade import (METHODS, PARAM_SETS, IdentificationError, IdentificationReport,
                     MethodResult, build_problem, identify, position_errors, reading_errors,
                     target_errors)
from .identifiability import Identifiability, assess
from .pose_selection import PoseSelection, select_from_jacobian, select_poses
from .validation import ValidationResult, holdout, kfold

__all__ = [
    'METHODS', 'PARAM_SETS', 'IdentificationError', 'IdentificationReport', 'MethodResult',
    'build_problem', 'identify', 'position_errors', 'reading_errors', 'target_errors',
    'Identifiability', 'assess', 'PoseSelection', 'select_from_jacobian', 'select_poses',
    'ValidationResult', 'holdout', 'kfold',
]
