"""The measured sweep: the one record that crosses from measuring to identifying.

Pure numpy (no rclpy, no file format). A run's sweep produces a ``Sweep``; identification
consumes it; the sweep CSV (``formats.sweep_csv``) and the run's bag (``formats.bag_read``) are
formats of it. A ``Sweep`` is immutable: its arrays are read-only copies and its ``meta`` a
read-only mapping; ``with_meta`` and ``subset`` make new ones.

A reading row (``COLUMNS``, SI): index, target x/y (m, base frame), dq1/dq2 (rad, joint
increments from the home index), meas x/y (m, the averaged reading), std x/y (m, the sample
standard deviation of the averaged samples), n_samples. A sweep with sweep practice has one
row per reading with ``PRACTICE_COLUMNS`` more (``sweep.practice``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from fivebar_interfaces_py.model import kinematics as kin

COLUMNS = ('index', 'target_x', 'target_y', 'dq1', 'dq2', 'meas_x', 'meas_y', 'std_x', 'std_y',
           'n_samples')
#: The columns a sweep made with sweep practice adds (each reading one row): pass (1-based),
#: direction (arrival along +1 / -1 approach_direction, 0 direct), reference (1: a visit of the
#: drift reference point, whose index is the visit's number), t (s, the sensor's clock, from the
#: sweep's first reading).
PRACTICE_COLUMNS = ('pass', 'direction', 'reference', 't')


def _frozen(values: Any, dtype: type, shape: tuple) -> np.ndarray:
    out = np.array(values, dtype=dtype).reshape(shape)   # a copy: the caller's stays writable
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class Sweep:
    """A recorded sweep. Arrays in SI; ``meta`` holds at least mode, nominal and zero_dq.

    meta['mode']: 'displacement' | 'absolute' | None; meta['nominal']: the FiveBarParams the
    controller used (dq are relative to its home); meta['zero_dq']: (2,) rad; meta['noise_sigma']:
    (2,) m per sample or None; other keys as read.
    """

    targets: np.ndarray        # (N, 2) m, base frame
    dq: np.ndarray             # (N, 2) rad
    meas: np.ndarray           # (N, 2) m, interferometer frame
    std: np.ndarray            # (N, 2) m, sample std of the averaged samples
    n_samples: np.ndarray      # (N,) int
    index: np.ndarray          # (N,) int
    meta: Mapping[str, Any] = field(default_factory=dict)
    #: sweep practice (a file with PRACTICE_COLUMNS): drift, reversal errors, readings per
    #: point, JSON-ready (``combine_readings``); None for one reading per point
    practice: dict | None = None

    def __post_init__(self) -> None:
        targets = _frozen(self.targets, float, (-1, 2))
        n = targets.shape[0]
        put = object.__setattr__   # frozen: set once, here
        put(self, 'targets', targets)
        for name, dtype, shape in (('dq', float, (n, 2)), ('meas', float, (n, 2)),
                                   ('std', float, (n, 2)), ('n_samples', int, (n,)),
                                   ('index', int, (n,))):
            put(self, name, _frozen(getattr(self, name), dtype, shape))
        meta = dict(self.meta)
        meta.setdefault('mode', None)
        meta.setdefault('nominal', kin.NOMINAL)
        meta['zero_dq'] = np.asarray(meta.get('zero_dq', (0.0, 0.0)), dtype=float).reshape(2)
        ns = meta.get('noise_sigma')
        meta['noise_sigma'] = None if ns is None else np.broadcast_to(
            np.asarray(ns, dtype=float), (2,)).copy()
        put(self, 'meta', MappingProxyType(meta))

    def with_meta(self, **changes: Any) -> Sweep:
        """The same sweep with these meta keys changed or added."""
        return dataclasses.replace(self, meta={**self.meta, **changes})

    @property
    def n_points(self) -> int:
        return int(self.targets.shape[0])

    @property
    def mode(self) -> str | None:
        return self.meta['mode']

    @property
    def nominal(self) -> kin.FiveBarParams:
        return self.meta['nominal']

    @property
    def zero_dq(self) -> np.ndarray:
        return self.meta['zero_dq']

    def subset(self, rows: Sequence[int] | np.ndarray) -> Sweep:
        rows = np.asarray(rows)
        return Sweep(self.targets[rows], self.dq[rows], self.meas[rows], self.std[rows],
                     self.n_samples[rows], self.index[rows], self.meta)

    def reading_sigma(self) -> np.ndarray | None:
        """Standard deviation of each averaged reading (N, 2), m, or None when unknown.

        std / sqrt(n_samples) from the file; readings with std 0 (quantised or noise-free
        data) are floored at a tenth of the median of the others, so no weight is infinite.
        Without any positive std, meta noise_sigma / sqrt(n_samples); else None (unweighted).
        """
        n = np.maximum(self.n_samples, 1)[:, None]
        se = self.std / np.sqrt(n)
        pos = se[se > 0]
        if pos.size:
            return np.maximum(se, 0.1 * float(np.median(pos)))
        ns = self.meta.get('noise_sigma')
        if ns is not None and np.all(np.asarray(ns) > 0):
            return np.broadcast_to(np.asarray(ns, dtype=float), (self.n_points, 2)) / np.sqrt(n)
        return None


def make_meta(mode: str | None, nominal: kin.FiveBarParams = kin.NOMINAL,
              zero_dq: Sequence[float] = (0.0, 0.0), noise_sigma=None, *,
              param_set: str | None = None, **extra) -> dict:
    """A meta dict for ``SweepWriter`` / ``write_sweep`` (extra keys are written as strings).

    ``param_set``: the parameter set the sweep is identified with (``# param_set:`` line),
    which ``identify`` then uses unless told otherwise.
    """
    meta = {'mode': mode, 'nominal': nominal, 'zero_dq': np.asarray(zero_dq, dtype=float)}
    if noise_sigma is not None:
        meta['noise_sigma'] = noise_sigma
    if param_set is not None:
        meta['param_set'] = param_set
    meta.update(extra)
    return meta
