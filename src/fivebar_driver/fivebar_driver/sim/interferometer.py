"""The simulated two-beam laser interferometer: measurement model and beam state (pure numpy).

A reading is ``measurement.to_measurement_frame(P, mode, P_zero, rotation)`` plus Gaussian noise
(sigma per axis), quantised to ``resolution`` (the same equation the fit uses). ``rotation`` is the
beam misalignment plus the rig's frame rotation. The model also keeps what a real
interferometer keeps: where it was zeroed, a zero epoch, and whether it lost its count.

* Until the first ``zero`` a displacement interferometer counts from where it first saw the
  mirrors (its power-on reference); ``zeroed`` is false until then.
* A beam interruption loses the count: no valid reading until the next ``zero``, even after the
  beam is restored (an interferometer cannot know how far the mirror moved in the dark).
* Errors outside the fit's model (``plant_errors.SensorErrors``, from the sim profile's
  ``unmodelled``, off by default): each beam's cosine error (its reading times cos of its own
  angle to the axis of travel, unlike ``rotation``, which turns both beams as a frame) and a
  drift of each reading since the last zero (m/s, in the time of the readings' stamps).

``SimulatedInterferometer`` is the simulation as a ``sensor.SensorBackend``: the model fed with
the plant's ground truth, which the node subscribes to (``sim/ground_truth``) only for a backend
that takes it (``observe``), with the beam faults a simulation can inject.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from fivebar_driver.hardware.sensor import ERROR, OK, WARN, ParameterReader, Reading, SensorStatus
from fivebar_driver.sim.plant_errors import SensorErrors
from fivebar_interfaces_py.contract import names
from fivebar_interfaces_py.model import measurement

#: Ground truth older than this (wall s) is not measured: the driver is gone.
GROUND_TRUTH_TIMEOUT = 2.0


@dataclass(frozen=True)
class InterferometerConfig:
    mode: str = measurement.DISPLACEMENT
    noise_sigma: tuple[float, float] = (0.0, 0.0)   # m, per axis
    resolution: float = 0.0                         # m; 0 = no quantisation
    rotation: float = 0.0                           # rad, measurement frame vs base frame

    def validate(self) -> str | None:
        if self.mode not in measurement.MODES:
            return f'mode must be one of {", ".join(measurement.MODES)}, got {self.mode!r}'
        sigma = np.asarray(self.noise_sigma, dtype=float)
        if sigma.shape != (2,) or not np.all(np.isfinite(sigma)) or np.any(sigma < 0):
            return 'noise_sigma must be 2 finite numbers >= 0 (m)'
        if not (np.isfinite(self.resolution) and self.resolution >= 0):
            return 'resolution must be a finite number >= 0 (m)'
        if not np.isfinite(self.rotation):
            return 'rotation must be finite (rad)'
        return None


def quantise(values: np.ndarray, resolution: float) -> np.ndarray:
    if resolution <= 0:
        return np.asarray(values, dtype=float)
    return np.round(np.asarray(values, dtype=float) / resolution) * resolution


class InterferometerModel:
    """Readings of base-frame end points under a configuration, with zeroing and beam faults."""

    def __init__(self, config: InterferometerConfig, seed: int | None = None,
                 errors: SensorErrors | None = None):
        reason = config.validate()
        if reason:
            raise ValueError(reason)
        self.config = config
        self.errors = errors or SensorErrors()
        self.zero_time = 0.0          # s, when it was zeroed (the drift counts from there)
        self._rng = np.random.default_rng(seed)
        self.zero_point: np.ndarray | None = None
        self.zeroed = False
        self.zero_epoch = 0
        self.beam_blocked = False     # the beam is physically interrupted now
        self.count_lost = False       # it was interrupted since the last zero

    def reconfigure(self, config: InterferometerConfig) -> None:
        reason = config.validate()
        if reason:
            raise ValueError(reason)
        self.config = config

    @property
    def valid(self) -> bool:
        """Whether readings can be trusted now."""
        return not (self.beam_blocked or self.count_lost)

    def zero(self, point: np.ndarray, t: float = 0.0) -> None:
        """Zero the beams with the end point at ``point`` (base frame, m) at time ``t`` (s);
        clears a lost count."""
        self.zero_point = np.array(point, dtype=float)
        self.zero_time = float(t)
        self.zeroed = True
        self.zero_epoch += 1
        self.beam_blocked = False
        self.count_lost = False

    def interrupt(self) -> None:
        """The beam was interrupted: the count is lost until the next zero."""
        self.count_lost = True

    def set_blocked(self, blocked: bool) -> None:
        self.beam_blocked = bool(blocked)
        if blocked:
            self.count_lost = True

    def observe(self, point: np.ndarray, t: float = 0.0) -> None:
        """A displacement interferometer takes its power-on reference from the first point."""
        if self.zero_point is None:
            self.zero_point = np.array(point, dtype=float)
            self.zero_time = float(t)

    def ideal(self, points: np.ndarray) -> np.ndarray:
        """Noise-free, unquantised readings (..., 2) of base-frame points (..., 2)."""
        zero = self.zero_point if self.zero_point is not None else np.zeros(2)
        return measurement.to_measurement_frame(points, self.config.mode, zero,
                                                self.config.rotation)

    def read(self, points: np.ndarray, t: float | None = None) -> np.ndarray | None:
        """Readings (..., 2) with noise and quantisation, or None while the count is lost;
        ``t`` (s, the clock of ``zero``) the time of the reading, for the drift."""
        if not self.valid:
            return None
        m = self.ideal(points)
        if self.errors.active:
            m = self.errors.apply(m, 0.0 if t is None else t - self.zero_time)
        noise = self._rng.standard_normal(m.shape) * np.asarray(self.config.noise_sigma)
        return quantise(m + noise, self.config.resolution)


def _flag(value: bool) -> str:
    return names.FLAG_TRUE if value else names.FLAG_FALSE


class SimulatedInterferometer:
    """The simulated two-beam interferometer as a sensor backend, measuring the ground truth.

    ``frame_rotation`` (rad): the rig's (the sim profile's), added to ``beam_misalignment``.
    ``clock``: wall seconds, for the freshness of the ground truth. ``errors``: the profile's
    sensor-side errors (drift in the time of the ground truth's stamps).
    """

    source = f'ground truth on {names.SIM_GROUND_TRUTH}'

    def __init__(self, frame_rotation: float = 0.0, seed: int | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 errors: SensorErrors | None = None):
        self.frame_rotation = float(frame_rotation)
        self.model = InterferometerModel(InterferometerConfig(rotation=self.frame_rotation),
                                         seed, errors)
        self.truth: np.ndarray | None = None
        self.truth_stamp: Any = None
        self._truth_ns: int | None = None
        self._seen = -np.inf
        self._clock = clock

    # -- the simulation's input and faults ------------------------------------------------------
    def observe(self, xy: np.ndarray, stamp: Any, stamp_ns: int) -> bool:
        """A ground truth (base frame, m) true at ``stamp``; True when it ends a silence."""
        was_fresh = self.fresh
        self.truth, self.truth_stamp, self._truth_ns = xy, stamp, int(stamp_ns)
        self._seen = self._clock()
        self.model.observe(xy, self._truth_ns * 1e-9)
        return not was_fresh

    def interrupt(self) -> None:
        """Fault injection: the beam was interrupted, the count is lost until ``zero``."""
        self.model.interrupt()

    @property
    def fresh(self) -> bool:
        return self.truth is not None and self._clock() - self._seen < GROUND_TRUTH_TIMEOUT

    # -- SensorBackend ---------------------------------------------------------------------
    def check(self, changes: Mapping[str, Any]) -> str | None:
        return None   # mode and noise_sigma: params.check_interferometer_write, in the node

    def configure(self, read: ParameterReader) -> None:
        self.model.reconfigure(InterferometerConfig(
            mode=read(names.P_MODE), noise_sigma=tuple(read(names.P_NOISE_SIGMA)),
            resolution=read(names.P_RESOLUTION),
            rotation=self.frame_rotation + read(names.P_MISALIGNMENT)))
        self.model.set_blocked(read(names.P_BEAM_INTERRUPTED))

    @property
    def latest_stamp_ns(self) -> int | None:
        return self._truth_ns

    def sample(self) -> Reading | None:
        truth = self.truth
        if truth is None or not self.fresh:
            return None
        xy = self.model.read(truth, self._stamp_s())
        # stamped when the measured position was true, not when it is sent
        return None if xy is None else Reading(xy, self.truth_stamp)

    def zero(self) -> None:
        if self.truth is not None:
            self.model.zero(self.truth, self._stamp_s())

    def _stamp_s(self) -> float:
        """Time of the latest ground truth, s (its stamp)."""
        return 0.0 if self._truth_ns is None else self._truth_ns * 1e-9

    def status(self) -> SensorStatus:
        m = self.model
        values = {
            names.DIAG_MODE: m.config.mode,
            names.DIAG_ZEROED: _flag(m.zeroed),
            names.DIAG_BEAM: names.BEAM_OK if m.valid else names.BEAM_INTERRUPTED,
            names.DIAG_ZERO_EPOCH: m.zero_epoch,
            names.DIAG_ROTATION: float(m.config.rotation),
            names.DIAG_NOISE_SIGMA: [float(x) for x in m.config.noise_sigma],
            names.DIAG_RESOLUTION: float(m.config.resolution),
        }
        if not m.valid:
            why = 'beam interrupted' if m.beam_blocked else \
                'count lost after a beam interruption'
            return SensorStatus(ERROR, f'{why}: no samples until ~/zero', values)
        if not self.fresh:
            return SensorStatus(WARN, f'no {self.source}', values)
        if m.config.mode == measurement.DISPLACEMENT and not m.zeroed:
            return SensorStatus(WARN, 'not zeroed: counting from power-on', values)
        return SensorStatus(OK, 'measuring', values)
