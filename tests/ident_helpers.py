"""Shared helpers of the identification tests: import path and seeded synthetic sweeps."""

import sys
from pathlib import Path

try:
    import fivebar_calibration.identification  # noqa: F401
except ImportError:  # workspace not rebuilt since the package got its modules
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'src' / 'fivebar_calibration'))

import numpy as np  # noqa: E402
from fivebar_interfaces_py import kinematics as kin  # noqa: E402

from fivebar_calibration.study import (paper_grid, paper_truth,  # noqa: E402,F401
                                       simulate_sweep)

SRC = Path(__file__).resolve().parents[1] / 'src' / 'fivebar_calibration'
NOMINAL = kin.NOMINAL
#: A robot outside the paper's model: four different links (m), used with a rotated frame.
FOUR_LINKS = kin.FiveBarParams(np.radians(40.0), np.radians(140.0), 0.02502, 0.07012, 0.06991,
                               0.09988, 0.10015)


def sweep(mode='displacement', noise=0.0, seed=0, true=None, targets=None, **kw):
    """Paper conditions by default: 8 x 8 grid, true home 40/140 deg, exact lengths."""
    return simulate_sweep(paper_truth(False) if true is None else true,
                          paper_grid() if targets is None else targets, mode=mode, noise=noise,
                          rng=np.random.default_rng(seed), **kw)
