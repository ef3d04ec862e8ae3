"""The hardware seam of the driver: two motors with incremental encoders and home switches.

``MotorBackend`` is shaped like a ros2_control ``SystemInterface`` (configure, activate,
deactivate, read, write): the controller and the node use nothing else, so a real drive (a CiA
402 CANopen backend, say) replaces the simulation (``sim_motors.SimulatedMotorBackend``)
without touching either. ``fivebar_driver.nodes.backends`` builds a backend from the ``backend``
parameter.

The controller writes encoder-relative position setpoints (rad from the counter's zero, with a
feed-forward velocity) or asks for homing; ``read`` returns encoder counts, velocities and the
homing outcome. Homing runs in the drive, as on drives with a homing mode (CiA 402 methods 3-6):
drive to the switch, on to the next index, zero the counter there.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass
class MotorCommand:
    """Setpoint (rad from the counter's zero) with feed-forward velocity, or a homing request,
    or a fault reset (``reset_fault``: clear a latched ``MotorState.fault`` where the drive
    allows it)."""

    position: np.ndarray | None = None
    velocity: np.ndarray | None = None
    home: bool = False
    abort_homing: bool = False
    reset_fault: bool = False


@dataclass
class MotorState:
    counts: np.ndarray                     # int64 (2,), since the counter was zeroed
    velocity: np.ndarray                   # rad/s (2,)
    homing: bool = False
    homed: bool = False                    # the counter was zeroed on an index by homing
    homing_done: bool = False              # a homing sequence finished in this read
    switch_to_index: np.ndarray = field(default_factory=lambda: np.zeros(2))  # rad, measured
    fault: str = ''                        # one line; latched: no motion until reset_fault


@dataclass(frozen=True)
class BackendConfig:
    """What the driver tells any backend at configure: encoders and homing speed."""

    counts_per_revolution: int = 2 ** 22
    index_per_revolution: int = 64
    homing_velocity: float = 0.5           # rad/s
    homing_acceleration: float = 20.0      # rad/s^2


class BackendError(ValueError):
    """A backend that cannot be built or started; the message is one line."""


@runtime_checkable
class MotorBackend(Protocol):
    """Two motors behind the controller (ros2_control ``SystemInterface`` lifecycle)."""

    def configure(self, config: BackendConfig) -> None:
        """Apply encoder and homing settings; the motors stay inactive."""

    def activate(self) -> None:
        """Enable the drives: from now on ``write`` moves the motors."""

    def deactivate(self) -> None:
        """Stop the motors and hold (abort homing); ``write`` is refused until activated."""

    def read(self, period: float) -> MotorState:
        """The encoders after ``period`` s of the control cycle (a simulation advances by it)."""

    def write(self, command: MotorCommand) -> None:
        """Send a setpoint or a homing request; a real drive applies it in its next cycle."""

    @property
    def step(self) -> float:
        """Angle of one encoder count, rad."""
