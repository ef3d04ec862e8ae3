"""The hardware seam of the driver: two motors with incremental encoders and home switches.

Shaped like a ros2_control ``SystemInterface`` (configure, activate, deactivate, read, write), so
that a real motor drive can replace ``SimulatedMotorBackend`` without touching the controller or
the node. The controller writes encoder-relative position setpoints (rad from the counter's zero,
with a feed-forward velocity) or asks for homing; ``read`` returns encoder counts, velocities and
the homing outcome. Homing runs in the drive, as on drives with a homing mode: drive to the
switch, on to the next index, zero the counter there.

The simulation is an ideal servo: it follows each setpoint exactly. It owns the truth (profile):
the physical angle of motor i is ``phi_zero[i] + offset[i]`` where ``phi_zero`` is the angle at
which the counter was zeroed (power-on angle, then the home index). ``ground_truth`` gives the
true end point for simulated sensors only; a real backend has none.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fivebar_driver import motor
from fivebar_driver.profiles import SimProfile
from fivebar_interfaces_py import kinematics


@dataclass
class MotorCommand:
    """Setpoint (rad from the counter's zero) with feed-forward velocity, or a homing request."""

    position: np.ndarray | None = None
    velocity: np.ndarray | None = None
    home: bool = False
    abort_homing: bool = False


@dataclass
class MotorState:
    counts: np.ndarray                     # int64 (2,), since the counter was zeroed
    velocity: np.ndarray                   # rad/s (2,)
    homing: bool = False
    homed: bool = False                    # the counter was zeroed on an index by homing
    homing_done: bool = False              # a homing sequence finished in this read
    switch_to_index: np.ndarray = field(default_factory=lambda: np.zeros(2))  # rad, measured
    fault: str = ''


@dataclass(frozen=True)
class BackendConfig:
    counts_per_revolution: int = 2 ** 22
    index_per_revolution: int = 64
    switch_sigma: float = 0.0              # rad, trigger noise of the home switches
    homing_velocity: float = 0.5           # rad/s
    seed: int | None = None


class SimulatedMotorBackend:
    """Two simulated direct-drive motors driving the true five-bar of a profile."""

    def __init__(self, profile: SimProfile):
        self.profile = profile
        self.config = BackendConfig()
        self._active = False
        self._homing: list[motor.HomingSequence] | None = None

    # -- lifecycle -------------------------------------------------------------------------
    def configure(self, config: BackendConfig) -> None:
        self.config = config
        truth = self.profile.truth
        # the encoders are mounted so that an index pulse lies exactly at the true home angle
        base = motor.EncoderSpec(int(config.counts_per_revolution),
                                 int(config.index_per_revolution))
        self.encoders = [motor.with_index_at(base, float(a)) for a in truth.home]
        self.switches = [motor.HomeSwitch(float(a), float(config.switch_sigma))
                         for a in self.profile.switch_angles]
        self._rng = np.random.default_rng(config.seed)
        self._phi_zero = np.array(self.profile.start, dtype=float)  # counter zero at power-on
        self._offset = np.zeros(2)
        self._velocity = np.zeros(2)
        self._homed = False
        self._homing = None
        self._switch_to_index = np.zeros(2)
        self._fault = ''

    def activate(self) -> None:
        self._active = True

    def deactivate(self) -> None:
        self._active = False
        self._velocity = np.zeros(2)
        self._homing = None

    @property
    def step(self) -> float:
        return self.encoders[0].step

    # -- cyclic interface ------------------------------------------------------------------
    def write(self, command: MotorCommand) -> None:
        if not self._active:
            self._fault = 'backend not active'
            return
        if command.abort_homing:
            self._homing = None
            self._velocity = np.zeros(2)
        if command.home:
            phi = self.true_angles()
            self._homing = [motor.HomingSequence(phi[i], self.switches[i], self.encoders[i],
                                                 self.config.homing_velocity, self._rng)
                            for i in range(2)]
            self._homed = False
            return
        if command.position is not None and self._homing is None:
            self._offset = np.array(command.position, dtype=float)
            self._velocity = (np.zeros(2) if command.velocity is None
                              else np.array(command.velocity, dtype=float))

    def read(self, period: float) -> MotorState:
        """Advance the plant by ``period`` simulated seconds and read the encoders."""
        done = False
        if self._active and self._homing is not None:
            for i, seq in enumerate(self._homing):
                self._offset[i] = seq.step(period) - self._phi_zero[i]
            self._velocity = np.array([s.direction * s.velocity for s in self._homing])
            if all(s.done for s in self._homing):
                # zero the counters on the index pulses
                self._phi_zero = np.array([s.index_angle for s in self._homing])
                self._offset = np.zeros(2)
                self._velocity = np.zeros(2)
                self._switch_to_index = np.array([s.switch_to_index for s in self._homing])
                self._homing = None
                self._homed = done = True
        return MotorState(
            counts=self.encoders[0].counts(self._offset), velocity=self._velocity.copy(),
            homing=self._homing is not None, homed=self._homed, homing_done=done,
            switch_to_index=self._switch_to_index.copy(), fault=self._fault)

    # -- simulation only -------------------------------------------------------------------
    def true_angles(self) -> np.ndarray:
        """Physical joint angles, rad (the plant's truth)."""
        return self._phi_zero + self._offset

    def ground_truth(self, offsets: np.ndarray | None = None) -> np.ndarray:
        """True end point (..., 2), m: forward kinematics of the true angles, true robot.

        ``offsets`` (..., 2): setpoints (rad from the counter's zero) to evaluate instead of the
        present position, e.g. a whole planned move at once.
        """
        q = self.true_angles() if offsets is None else self._phi_zero + np.asarray(offsets)
        return kinematics.forward(q, self.profile.truth).values
