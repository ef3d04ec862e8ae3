"""Which hardware the nodes run on: the ``backend`` parameter picks a factory (no rclpy).

Adding a backend (a CiA 402 CANopen drive, a real interferometer) is one entry in
``MOTOR_BACKENDS`` or ``SENSOR_BACKENDS``: its factory, the parameters it needs (declared only
when it is chosen, listed by ``-h`` always) and a line of summary. A factory reads the node's
parameter values through ``read(name)`` and returns the hardware: the backend behind the seam
and, for a simulation only, its simulation side (the node wires ``sim/`` topics to that side and
to nothing else). A reason it cannot start is a ``BackendError`` with one line: the node stops
with it (FATAL, exit code 1).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Generic, TypeVar

from fivebar_driver import params
from fivebar_driver.backend import MotorBackend
from fivebar_driver.interferometer_model import SimulatedInterferometer
from fivebar_driver.profiles import ProfileError, load_profile
from fivebar_driver.sensor import ParameterReader, SensorBackend
from fivebar_driver.sim_motors import SimulatedMotorBackend, SimulationSide
from fivebar_interfaces_py import names
from fivebar_interfaces_py.param_spec import ParamSpec


class BackendError(ValueError):
    """A backend that cannot be built from the parameters; the message is one line."""


@dataclass
class MotorHardware:
    """What the driver runs on."""

    motors: MotorBackend
    simulation: SimulationSide | None = None       # the plant's truth: simulated motors only
    status: dict[str, str] = field(default_factory=dict)  # extra ~/status values
    label: str = ''                                # for the ready line


@dataclass
class SensorHardware:
    """What the interferometer node runs on."""

    sensor: SensorBackend
    simulation: SimulatedInterferometer | None = None  # takes sim/ground_truth, beam faults
    label: str = ''


H = TypeVar('H', MotorHardware, SensorHardware)


@dataclass(frozen=True)
class BackendKind(Generic[H]):
    """One choice of the ``backend`` parameter."""

    create: Callable[[ParameterReader], H]
    params: tuple[ParamSpec, ...] = ()
    summary: str = ''


def _seed(value: int) -> int | None:
    return None if value < 0 else value


def _profile(name: str):
    try:
        return load_profile(name)
    except ProfileError as exc:
        raise BackendError(str(exc)) from None


def _sim_motors(read: ParameterReader) -> MotorHardware:
    profile = _profile(read(names.P_SIM_PROFILE))
    motors = SimulatedMotorBackend(profile, read(names.P_SWITCH_SIGMA),
                                   _seed(read(names.P_SIM_SEED)))
    return MotorHardware(motors, motors.simulation,
                         {names.DRIVER_KEY_SIM_PROFILE: profile.name}, f'profile {profile.name}')


def _sim_sensor(read: ParameterReader) -> SensorHardware:
    name = read(names.P_SIM_PROFILE)
    rotation = _profile(name).frame_rotation if name else 0.0
    sensor = SimulatedInterferometer(rotation, _seed(read(names.P_SEED)))
    return SensorHardware(sensor, sensor, f'simulated, profile rotation {rotation:g} rad')


MOTOR_BACKENDS: dict[str, BackendKind[MotorHardware]] = {
    names.BACKEND_SIM: BackendKind(_sim_motors, params.SIM_MOTOR_PARAMS,
                                   'simulated motors driving the true robot of sim_profile'),
}
SENSOR_BACKENDS: dict[str, BackendKind[SensorHardware]] = {
    names.BACKEND_SIM: BackendKind(_sim_sensor, params.SIM_SENSOR_PARAMS,
                                   'simulated interferometer measuring sim/ground_truth'),
}


def backend_param(registry: Mapping[str, BackendKind]) -> ParamSpec:
    """The ``backend`` parameter of a node whose choices are ``registry``."""
    kinds = '; '.join(f'{k}: {v.summary}' for k, v in registry.items())
    return ParamSpec(names.P_BACKEND, names.BACKEND_SIM, f'hardware behind the node ({kinds})',
                     read_only=True, choices=tuple(registry))


def backend_kind(registry: Mapping[str, BackendKind[H]], choice: str) -> BackendKind[H]:
    if choice not in registry:
        raise BackendError(f'unknown backend {choice!r} (known: {", ".join(registry)})')
    return registry[choice]


def all_params(registry: Mapping[str, BackendKind], common: Sequence[ParamSpec]
               ) -> tuple[ParamSpec, ...]:
    """``backend``, the node's own parameters and every backend's, for ``-h``."""
    specs = {s.name: s for s in (backend_param(registry), *common)}
    for kind in registry.values():
        for s in kind.params:
            specs.setdefault(s.name, s)
    return tuple(specs.values())
