"""Shared helpers of the identification tests: seeded synthetic sweeps, the CLIs in-process."""

import contextlib
import io
import os
import subprocess
from collections.abc import Callable, Sequence

import numpy as np

from fivebar_calibration.identification.study import paper_grid, paper_truth, simulate_sweep  # noqa: F401
from fivebar_calibration.sweep.record import Sweep
from fivebar_interfaces_py.model import kinematics as kin

#: A robot outside the paper's model: four different links (m), used with a rotated frame.
FOUR_LINKS = kin.FiveBarParams(np.radians(40.0), np.radians(140.0), 0.02502, 0.07012, 0.06991,
                               0.09988, 0.10015)


def sweep(mode='displacement', noise=0.0, seed=0, true=None, targets=None, **kw):
    """Paper conditions by default: 8 x 8 grid, true home 40/140 deg, exact lengths."""
    return simulate_sweep(paper_truth(False) if true is None else true,
                          paper_grid() if targets is None else targets, mode=mode, noise=noise,
                          rng=np.random.default_rng(seed), **kw)


def run_main(main: Callable[[Sequence[str]], int], *args: str,
             cwd=None) -> subprocess.CompletedProcess:
    """A command-line tool's ``main`` (what its installed entry point calls) run in this
    process with ``args``: its exit code, stdout and stderr as a CompletedProcess. Argument and
    file handling need no process of their own; each tool's installed executable is run as a
    process by one test of its own (test_identify_cli.test_installed_entry_point, ...)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.chdir(cwd or os.getcwd()), contextlib.redirect_stdout(out), \
            contextlib.redirect_stderr(err):
        code = main(list(args))
    return subprocess.CompletedProcess(list(args), code, out.getvalue(), err.getvalue())


def scaled(sw: Sweep, targets=1.0, dq=1.0, meas=1.0, std=1.0) -> Sweep:
    """The same sweep with columns written in another unit (a user's mistake: 1e3 for mm)."""
    return Sweep(sw.targets * targets, sw.dq * dq, sw.meas * meas, sw.std * std, sw.n_samples,
                 sw.index, sw.meta)
