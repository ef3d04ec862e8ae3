"""Incremental encoder, index pulses, home switch and homing of one motor (pure numpy).

The physical angle ``phi`` of a motor is what the plant knows (rad, the joint angle of
docs/paper.md). The encoder knows only counts since its counter was last zeroed. Homing, as on the
paper's robot (section I): drive in the positive direction until the photoelectric switch
triggers, go on to the next index pulse (64 per revolution), zero the counter there. The switch
triggers with Gaussian noise, so homing is repeatable only while the switch keeps clear of every
index pulse; ``index_margin`` turns that into a check the driver can make from what it measures,
the distance from the switch trigger to the index.

Every function of angles is vectorised (any array shape); no rclpy here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

TWO_PI = 2.0 * np.pi

# Homing phases
BACKOFF = 'backoff'          # started on the switch: leave it in the negative direction first
SEEK_SWITCH = 'seek_switch'  # positive until the switch triggers
SEEK_INDEX = 'seek_index'    # positive until the next index pulse
DONE = 'done'


@dataclass(frozen=True)
class EncoderSpec:
    """Incremental encoder with index pulses.

    ``index_phase`` is the physical angle (rad) of one index pulse; the others follow every
    2 pi / index_per_revolution.
    """

    counts_per_revolution: int = 2 ** 22
    index_per_revolution: int = 64
    index_phase: float = 0.0

    def __post_init__(self) -> None:
        if int(self.counts_per_revolution) < 1 or int(self.index_per_revolution) < 1:
            raise ValueError('counts and index pulses per revolution must be positive')

    @property
    def step(self) -> float:
        """Angle of one count, rad."""
        return TWO_PI / self.counts_per_revolution

    @property
    def index_spacing(self) -> float:
        """Angle between index pulses, rad (5.625 deg for 64 per revolution)."""
        return TWO_PI / self.index_per_revolution

    def counts(self, offset: npt.ArrayLike) -> np.ndarray:
        """Counter value (int64) for an angle ``offset`` (rad) from the counter's zero."""
        return np.round(np.asarray(offset, dtype=float) / self.step).astype(np.int64)

    def angle(self, counts: npt.ArrayLike) -> np.ndarray:
        """Angle (rad) from the counter's zero of a counter value."""
        return np.asarray(counts, dtype=float) * self.step

    def next_index(self, phi: npt.ArrayLike) -> np.ndarray:
        """Physical angle of the first index pulse strictly after ``phi`` (positive direction)."""
        k = np.floor((np.asarray(phi, dtype=float) - self.index_phase) / self.index_spacing) + 1
        return self.index_phase + k * self.index_spacing

    def index_clearance(self, phi: npt.ArrayLike) -> np.ndarray:
        """Distance (rad, >= 0) from ``phi`` to the nearest index pulse on either side."""
        r = np.mod(np.asarray(phi, dtype=float) - self.index_phase, self.index_spacing)
        return np.minimum(r, self.index_spacing - r)


def with_index_at(spec: EncoderSpec, phi: float) -> EncoderSpec:
    """The same encoder mounted so that an index pulse lies exactly at ``phi``."""
    return EncoderSpec(spec.counts_per_revolution, spec.index_per_revolution,
                       float(np.mod(phi, spec.index_spacing)))


@dataclass(frozen=True)
class HomeSwitch:
    """Photoelectric home switch: active for phi >= angle; its edge triggers with noise sigma."""

    angle: float
    sigma: float = 0.0

    def active(self, phi: npt.ArrayLike) -> np.ndarray:
        return np.asarray(phi, dtype=float) >= self.angle

    def trigger_angles(self, rng: np.random.Generator, size: int | tuple = ()) -> np.ndarray:
        """Angles at which the switch triggers on successive positive approaches."""
        return self.angle + self.sigma * rng.standard_normal(size)


def homing_index(trigger: npt.ArrayLike, spec: EncoderSpec) -> np.ndarray:
    """Index pulse (physical angle, rad) that homing zeroes on after a trigger at ``trigger``."""
    return spec.next_index(trigger)


def index_risk(switch_to_index: npt.ArrayLike, index_spacing: float,
               margin: float) -> np.ndarray:
    """True where a measured switch-to-index distance lies within ``margin`` of an index.

    A distance near 0 means the index came right after the trigger: noise a little larger would
    have missed it and homed one index later. A distance near a full spacing means the trigger
    came right after an index: homing may land one index early or late.
    """
    d = np.asarray(switch_to_index, dtype=float)
    return (d < margin) | (d > index_spacing - margin)


def switch_risk(switch: HomeSwitch, spec: EncoderSpec, margin: float) -> bool:
    """Design check: does the switch edge itself lie within ``margin`` of an index pulse?"""
    return bool(spec.index_clearance(switch.angle) < margin)


class HomingSequence:
    """The homing sequence of one motor, advanced in steps of simulated time.

    ``step`` moves the physical angle at ``velocity``; it stops exactly on the events (switch
    trigger, index pulse) so that the result does not depend on the step length. When done,
    ``index_angle`` is the index where the counter was zeroed and ``switch_to_index`` is the
    distance from the trigger to it, both as the drive measures them.
    """

    def __init__(self, phi: float, switch: HomeSwitch, spec: EncoderSpec, velocity: float,
                 rng: np.random.Generator):
        if not velocity > 0.0:
            raise ValueError('homing velocity must be positive')
        self.switch, self.spec, self.velocity, self._rng = switch, spec, float(velocity), rng
        self.phi = float(phi)
        self.trigger = np.nan
        self.index_angle = np.nan
        # back off far enough that the noisy edge cannot already be behind us
        self._clear = switch.angle - max(6.0 * switch.sigma, 0.25 * spec.index_spacing)
        self.phase = BACKOFF if bool(switch.active(self.phi)) else SEEK_SWITCH
        if self.phase == SEEK_SWITCH:
            self._arm()

    def _arm(self) -> None:
        self.trigger = float(self.switch.trigger_angles(self._rng))
        if self.trigger <= self.phi:
            # the edge's noise put it behind us: a real switch would trigger at once
            self.trigger = self.phi

    @property
    def done(self) -> bool:
        return self.phase == DONE

    @property
    def switch_to_index(self) -> float:
        return self.index_angle - self.trigger

    @property
    def direction(self) -> float:
        return -1.0 if self.phase == BACKOFF else (0.0 if self.phase == DONE else 1.0)

    def step(self, dt: float) -> float:
        """Advance by dt seconds; returns the new physical angle."""
        travel = self.velocity * max(float(dt), 0.0)
        if self.phase == BACKOFF:
            if self.phi - travel <= self._clear:
                self.phi = self._clear
                self.phase = SEEK_SWITCH
                self._arm()
            else:
                self.phi -= travel
        elif self.phase == SEEK_SWITCH:
            if self.phi + travel >= self.trigger:
                self.phi = self.trigger
                self.index_angle = float(homing_index(self.trigger, self.spec))
                self.phase = SEEK_INDEX
            else:
                self.phi += travel
        elif self.phase == SEEK_INDEX:
            if self.phi + travel >= self.index_angle:
                self.phi = self.index_angle
                self.phase = DONE
            else:
                self.phi += travel
        return self.phi
