"""Averaging interferometer samples into one reading per sweep point.

Pure numpy (no rclpy). A reading is the mean of N valid samples: samples that are not finite, or
implausibly large, are dropped and counted; the rest pass a MAD (median absolute deviation) test
per axis, robust to a minority of wild samples from a rogue publisher or a glitch. The standard
deviation reported is the sample standard deviation (ddof = 1) of the samples kept, the weight the
identification gives the row.

``SampleWindow`` collects the samples of one point as they arrive and tells when it has enough;
the node feeds it from its subscription and waits on it with a timeout. Its reading keeps the raw
samples it averaged and their stamps (``Reading.samples``, ``Reading.stamps``): a run's bag
records them, and ``average`` of the same samples with the same settings gives the same reading.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

#: 1.4826 * MAD estimates sigma for Gaussian noise.
MAD_TO_SIGMA = 1.482602218505602


class SamplingError(ValueError):
    """Not enough valid samples for a reading; the message is the one-line reason."""


def _no_samples() -> np.ndarray:
    return np.zeros((0, 2))


@dataclass(frozen=True)
class Reading:
    """An averaged reading (m) with the statistics of its samples.

    ``samples`` (M, 2) m are the raw samples the average was taken of, in arrival order, with
    those it rejected (NaN for a message that could not be read), and ``stamps`` (M,) their own
    stamps (int64 ns, exact); both empty when the reading was made from bare samples
    (``average``).
    """

    mean: np.ndarray
    std: np.ndarray
    n: int
    nonfinite: int = 0
    implausible: int = 0
    outliers: int = 0
    samples: np.ndarray = field(default_factory=_no_samples, repr=False)
    stamps: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64), repr=False)

    @property
    def rejected(self) -> int:
        return self.nonfinite + self.implausible + self.outliers


def mad_inliers(samples: np.ndarray, k: float = 5.0, min_scale: float = 1e-9) -> np.ndarray:
    """Boolean mask (N,) of samples (N, 2) within k robust sigmas of the median on both axes.

    ``min_scale`` (m) keeps noise-free or coarsely quantised data (MAD = 0) from rejecting
    everything off the median.
    """
    x = np.asarray(samples, dtype=float)
    if x.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    med = median_rows(x)
    dev = np.abs(x - med)
    scale = np.maximum(MAD_TO_SIGMA * median_rows(dev), min_scale)
    return np.all(dev <= k * scale, axis=1)


def median_rows(x: np.ndarray) -> np.ndarray:
    """``np.median(x, axis=0)`` of finite samples (N >= 1, ...), the same values, by a sort: for
    the few samples of a point np.median's own machinery costs ~10 times the sort (the run's
    thread judges each point's window with it while the next command waits)."""
    s = np.sort(x, axis=0)
    m = s.shape[0] // 2
    return s[m] if s.shape[0] % 2 else (s[m - 1] + s[m]) / 2.0


def average(samples: np.ndarray, min_samples: int = 1, mad_k: float = 5.0,
            max_abs: float = math.inf, min_scale: float = 1e-9) -> Reading:
    """Robust average of raw samples (N, 2), m; SamplingError if fewer than min_samples remain."""
    x = np.asarray(samples, dtype=float).reshape(-1, 2)
    finite = np.all(np.isfinite(x), axis=1)
    plausible = finite & np.all(np.abs(np.where(finite[:, None], x, 0.0)) <= max_abs, axis=1)
    kept = x[plausible]
    mask = mad_inliers(kept, mad_k, min_scale) if mad_k > 0 else np.ones(len(kept), bool)
    good = kept[mask]
    counts = dict(nonfinite=int((~finite).sum()), implausible=int((finite & ~plausible).sum()),
                  outliers=int((~mask).sum()))
    if good.shape[0] < max(min_samples, 1):
        raise SamplingError(
            f'{good.shape[0]} valid samples of {x.shape[0]}, need {max(min_samples, 1)} '
            f'({counts["nonfinite"]} not finite, {counts["implausible"]} implausible, '
            f'{counts["outliers"]} outliers)')
    std = good.std(axis=0, ddof=1) if good.shape[0] > 1 else np.zeros(2)
    return Reading(good.mean(axis=0), std, int(good.shape[0]), counts['nonfinite'],
                   counts['implausible'], counts['outliers'])


@dataclass
class SampleWindow:
    """Samples of one point stamped at or after ``start`` (s), until ``count`` valid ones.

    ``offer`` takes every sample that arrives (stamp in s, xy or None for a message that could not
    be read); samples stamped before ``start`` (taken while the robot was still settling) are
    ignored. Outliers do not count towards ``count``: the window keeps collecting until ``count``
    samples pass the MAD test, or ``max_samples`` raw samples arrived.
    """

    start: float
    count: int
    max_samples: int = 0
    mad_k: float = 5.0
    max_abs: float = math.inf
    min_scale: float = 1e-9
    raw: list = field(default_factory=list)
    stamps: list = field(default_factory=list)
    early: int = 0
    _averaged: tuple | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.count < 1:
            raise ValueError(f'samples per point must be at least 1, got {self.count}')
        if self.max_samples <= 0:
            self.max_samples = 3 * self.count + 10

    def offer(self, stamp: float, xy, stamp_ns: int | None = None) -> bool:
        """Take a sample; False when it is stamped before ``start`` (and ignored).

        ``stamp_ns``: the exact stamp (ns) when the caller has it (a message's header), else
        ``stamp`` rounded to ns."""
        if stamp < self.start:
            self.early += 1
            return False
        self.raw.append((math.nan, math.nan) if xy is None else (float(xy[0]), float(xy[1])))
        self.stamps.append(round(stamp * 1e9) if stamp_ns is None else int(stamp_ns))
        return True

    @property
    def exhausted(self) -> bool:
        return len(self.raw) >= self.max_samples

    def done(self) -> bool:
        """Enough valid samples, or too many raw ones to keep trying."""
        if len(self.raw) < self.count:
            return False
        if self.exhausted:
            return True
        try:
            return self._average(self._raw()).n >= self.count
        except SamplingError:
            return False

    def _raw(self) -> np.ndarray:
        return np.array(self.raw, dtype=float).reshape(-1, 2)

    def _average(self, raw: np.ndarray) -> Reading:
        # a complete window's average, kept until the next sample: ``done`` then ``reading``
        # of the same samples average them once (a refusal is not kept: it is the rare case)
        if self._averaged is not None and self._averaged[0] == len(raw):
            return self._averaged[1]
        result = average(raw, self.count, self.mad_k, self.max_abs, self.min_scale)
        self._averaged = (len(raw), result)
        return result

    def reading(self) -> Reading:
        """The robust average so far, with the raw samples and their stamps; SamplingError with
        the reason when it is not enough."""
        raw = self._raw()
        return dataclasses.replace(self._average(raw), samples=raw,
                                   stamps=np.array(self.stamps, dtype=np.int64))


def noise_floor(std: np.ndarray, n: np.ndarray) -> float:
    """Expected mean |error| (m) of one averaged reading, from its samples' std (M, 2) and count.

    The averaged reading's error per axis has sigma std/sqrt(n); the norm of a 2-D Gaussian with
    equal sigma s per axis is Rayleigh distributed with mean s*sqrt(pi/2). The floor is the mean
    of that over the points, with s the RMS of the two axes.
    """
    std = np.asarray(std, dtype=float).reshape(-1, 2)
    n = np.maximum(np.asarray(n, dtype=float).reshape(-1), 1.0)
    if std.shape[0] == 0:
        return math.nan
    s = np.sqrt(0.5 * np.sum(std ** 2, axis=1) / n)
    return float(np.mean(s) * math.sqrt(math.pi / 2.0))


def follows(expected_step: np.ndarray, measured_step: np.ndarray, sigma: float,
            rel: float = 0.5) -> str | None:
    """Why a reading did not follow the robot, or None.

    Between two measured points the readings must move about as the targets did (the nominal
    model is off by a few per cent, an index slip by some ten): a reading still showing the
    previous point (a lagging sensor) moves by nothing. Refused when the step differs from the
    expected one by more than ``rel`` of it plus 20 sigma of the readings' noise (m).
    """
    e = np.asarray(expected_step, dtype=float)
    m = np.asarray(measured_step, dtype=float)
    off = float(np.linalg.norm(m - e))
    if off > rel * float(np.linalg.norm(e)) + 20.0 * sigma:
        return (f'the reading moved {np.linalg.norm(m) * 1e3:.3f} mm where the target moved '
                f'{np.linalg.norm(e) * 1e3:.3f} mm')
    return None
