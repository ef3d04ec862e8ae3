"""The interferometer's measurement equation, shared by the simulated sensor and the fit.

Pure numpy. The interferometer frame is the base frame turned counter-clockwise by ``rotation``
(rad), so a base-frame vector v reads R(rotation)^T v. Two models (docs/paper.md, paper V.A):

* ``displacement``: m = R^T (P - P_zero), the beams zeroed with the end point at P_zero;
* ``absolute``:     m = R^T P, base-frame positions as a registered tracker gives them.
"""

from __future__ import annotations

import numpy as np

DISPLACEMENT = 'displacement'
ABSOLUTE = 'absolute'
MODES = (DISPLACEMENT, ABSOLUTE)


def rotation_matrix(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def to_measurement_frame(points: np.ndarray, mode: str, zero_point: np.ndarray | None = None,
                         rotation: float = 0.0) -> np.ndarray:
    """Noise-free readings (..., 2) of base-frame points (..., 2) under ``mode``."""
    if mode not in MODES:
        raise ValueError(f'mode must be one of {", ".join(MODES)}, got {mode!r}')
    v = np.asarray(points, dtype=float)
    if mode == DISPLACEMENT:
        if zero_point is None:
            raise ValueError('displacement mode needs the zero point')
        v = v - np.asarray(zero_point, dtype=float)
    if rotation == 0.0:
        # R(0) = I: the same readings without the (..., 2) @ (2, 2) product, a BLAS call (its
        # threads then spin on the cores a fit needs) that costs more than the rest here
        return v if mode == DISPLACEMENT else v.copy()
    # row vectors: (R^T v^T)^T = v R
    return v @ rotation_matrix(rotation)
