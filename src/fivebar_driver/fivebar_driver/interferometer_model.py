"""The simulated two-beam laser interferometer: measurement model and beam state (pure numpy).

A reading is ``measurement.to_measurement_frame(P, mode, P_zero, rotation)`` plus Gaussian noise
(sigma per axis), quantised to ``resolution`` (the same equation the fit uses). ``rotation`` is the
beam misalignment plus the rig's frame rotation. The model also keeps what a real
interferometer keeps: where it was zeroed, a zero epoch, and whether it lost its count.

* Until the first ``zero`` a displacement interferometer counts from where it first saw the
  mirrors (its power-on reference); ``zeroed`` is false until then.
* A beam interruption loses the count: no valid reading until the next ``zero``, even after the
  beam is restored (an interferometer cannot know how far the mirror moved in the dark).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fivebar_interfaces_py import measurement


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

    def __init__(self, config: InterferometerConfig, seed: int | None = None):
        reason = config.validate()
        if reason:
            raise ValueError(reason)
        self.config = config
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

    def zero(self, point: np.ndarray) -> None:
        """Zero the beams with the end point at ``point`` (base frame, m); clears a lost count."""
        self.zero_point = np.array(point, dtype=float)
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

    def observe(self, point: np.ndarray) -> None:
        """A displacement interferometer takes its power-on reference from the first point."""
        if self.zero_point is None:
            self.zero_point = np.array(point, dtype=float)

    def ideal(self, points: np.ndarray) -> np.ndarray:
        """Noise-free, unquantised readings (..., 2) of base-frame points (..., 2)."""
        zero = self.zero_point if self.zero_point is not None else np.zeros(2)
        return measurement.to_measurement_frame(points, self.config.mode, zero,
                                                self.config.rotation)

    def read(self, points: np.ndarray) -> np.ndarray | None:
        """Readings (..., 2) with noise and quantisation, or None while the count is lost."""
        if not self.valid:
            return None
        m = self.ideal(points)
        noise = self._rng.standard_normal(m.shape) * np.asarray(self.config.noise_sigma)
        return quantise(m + noise, self.config.resolution)
