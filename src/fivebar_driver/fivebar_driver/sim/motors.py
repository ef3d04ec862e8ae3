"""The simulated motors: one ``MotorBackend`` implementation, and the plant's side of the seam.

``SimulatedMotorBackend`` is an ideal servo: it follows each setpoint exactly. It owns the truth
(profile): the physical angle of motor i is ``phi_zero[i] + offset[i]`` where ``phi_zero`` is the
angle at which the counter was zeroed (power-on angle, then the home index).

``SimulationSide`` is what only a simulation has: the true end point, which simulated sensors
measure. The node creates the ``sim/ground_truth`` publisher only when the backend offers this
side (``hardware.MotorHardware.simulation``) and hands it the publish callback; a real backend
has nothing of the kind to provide. No rclpy here.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from fivebar_driver.control import motor
from fivebar_driver.hardware.backend import BackendConfig, MotorCommand, MotorState
from fivebar_driver.sim import plant_errors
from fivebar_driver.sim.profiles import SimProfile
from fivebar_interfaces_py.model import kinematics

if TYPE_CHECKING:
    from fivebar_driver.control.controller import Plan


class SimulatedMotorBackend:
    """Two simulated direct-drive motors driving the true five-bar of a profile."""

    def __init__(self, profile: SimProfile, switch_sigma: float = 0.0, seed: int | None = None):
        """``switch_sigma``: trigger noise of the home switches, rad; ``seed`` of that noise."""
        self.profile = profile
        self.switch_sigma = float(switch_sigma)
        self.seed = seed
        self.config = BackendConfig()
        self._active = False
        self._homing: list[motor.HomingSequence] | None = None
        self.simulation = SimulationSide(self)

    # -- lifecycle -------------------------------------------------------------------------
    def configure(self, config: BackendConfig) -> None:
        self.config = config
        truth = self.profile.truth
        # the encoders are mounted so that an index pulse lies exactly at the true home angle
        base = motor.EncoderSpec(int(config.counts_per_revolution),
                                 int(config.index_per_revolution))
        self.encoders = [motor.with_index_at(base, float(a)) for a in truth.home]
        self.switches = [motor.HomeSwitch(float(a), self.switch_sigma)
                         for a in self.profile.switch_angles]
        self._rng = np.random.default_rng(self.seed)
        self._homings = 0        # homings started since power-on (a creeping switch moves)
        self._phi_zero = np.array(self.profile.start, dtype=float)  # counter zero at power-on
        self._offset = np.zeros(2)
        self._velocity = np.zeros(2)
        self._homed = False
        self._homing = None
        self._switch_to_index = np.zeros(2)
        self._fault = ''
        # errors outside the model (the profile's unmodelled), when there are any
        self._errors: plant_errors.JointErrors | None = None
        if self.profile.unmodelled.plant_active:
            self._errors = plant_errors.JointErrors(self.profile.unmodelled, truth)
            self._errors.reset(self.true_angles())

    def activate(self) -> None:
        self._active = True
        self._fault = ''

    def deactivate(self) -> None:
        self._active = False
        self._velocity = np.zeros(2)
        self._homing = None

    @property
    def step(self) -> float:
        return motor.TWO_PI / self.config.counts_per_revolution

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
            # the switch edges where they are at this homing (switch_drift_per_homing)
            self.switches = [motor.HomeSwitch(float(a), self.switch_sigma)
                             for a in self.profile.switch_angles_at(self._homings)]
            self._homings += 1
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
        if self._errors is not None:
            self._errors.step(period, self.true_angles())
        return MotorState(
            counts=self.encoders[0].counts(self._offset), velocity=self._velocity.copy(),
            homing=self._homing is not None, homed=self._homed, homing_done=done,
            switch_to_index=self._switch_to_index.copy(), fault=self._fault)

    # -- the plant's truth (simulation only) -----------------------------------------------
    def true_angles(self) -> np.ndarray:
        """Physical joint angles, rad (the plant's truth)."""
        return self._phi_zero + self._offset

    def ground_truth(self, offsets: np.ndarray | None = None) -> np.ndarray:
        """True end point (..., 2), m: forward kinematics of the true angles, true robot.

        ``offsets`` (..., 2): setpoints (rad from the counter's zero) to evaluate instead of the
        present position, e.g. a whole planned move at once.
        """
        q = self.true_angles() if offsets is None else self._phi_zero + np.asarray(offsets)
        if self._errors is not None:   # encoder angles -> true joints -> true end point
            return self._errors.now() if offsets is None else self._errors.path(q)
        return kinematics.forward(q, self.profile.truth, classify=False).values

    @property
    def truth_epoch(self) -> int:
        """Changes when the truth moves at rest: thermal growth, every TRUTH_REFRESH s."""
        return 0 if self._errors is None else int(self._errors.time / TRUTH_REFRESH)


#: Simulated seconds between re-evaluations of a resting truth that drifts (thermal growth: a
#: few nm in that time with the profiles' time constants of minutes).
TRUTH_REFRESH = 0.1

#: ``publish(stamp, xy)``: send the true end point xy (m, base frame) stamped ``stamp``.
TruthCallback = Callable[[Any, np.ndarray], None]


class Plant(Protocol):
    """A simulated plant's truth, as ``SimulationSide`` reads it (``SimulatedMotorBackend``,
    ``sim_cia402``'s drives)."""

    def true_angles(self) -> np.ndarray: ...

    def ground_truth(self, offsets: np.ndarray | None = None) -> np.ndarray: ...


class SimulationSide:
    """The simulated plant's own output, off the hardware seam: its true end point.

    ``cycle`` is called once per control cycle with the plan whose sample the controller applied
    in it (None when it applied none): a planned move's truth is evaluated once, vectorised, as
    the node does with its believed poses; at rest the last value is reused until the plant
    moves. That keeps the 1 kHz loop free of per-cycle kinematics.
    """

    def __init__(self, backend: Plant):
        self._backend = backend
        self._publish: TruthCallback | None = None
        self._plan_version: int | None = None
        self._plan_truth = np.zeros((0, 2))
        self._rest_key: bytes | None = None
        self._rest_truth = np.zeros(2)

    def connect(self, publish: TruthCallback) -> None:
        """Where ``cycle`` sends the true end point (the node's sim/ground_truth publisher)."""
        self._publish = publish

    def end_point(self, plan: Plan | None = None) -> np.ndarray:
        """True end point (2,), m, now; ``plan`` as for ``cycle``."""
        if plan is not None and plan.index >= 0:
            if plan.version != self._plan_version:
                self._plan_truth = self._backend.ground_truth(plan.position)
                self._plan_version = plan.version
            return self._plan_truth[plan.index]
        # at rest the truth moves only with the angles (and slow drift: ``truth_epoch``)
        key = self._backend.true_angles().tobytes() + \
            int(getattr(self._backend, 'truth_epoch', 0)).to_bytes(8, 'little', signed=True)
        if key != self._rest_key:
            self._rest_truth = self._backend.ground_truth()
            self._rest_key = key
        return self._rest_truth

    def cycle(self, stamp: Any, plan: Plan | None) -> None:
        """Publish the true end point of this cycle, stamped like the cycle's joint states."""
        if self._publish is not None:
            self._publish(stamp, self.end_point(plan))
