"""Errors of the simulated rig outside the calibration model (pure numpy, no rclpy).

The paper's robot kept 0.056 mm mean error after calibration, which it blames on "control issue
or some other geometric errors". These are such errors, each with a physical meaning and SI
units, all off by default. A profile holds them under one key, ``unmodelled`` (``parse``)::

    unmodelled:
      backlash: [b1, b2]                 # rad, total play of each joint's drive
      encoder_eccentricity: [e1, e2]     # rad, amplitude of each encoder's once-per-rev error
      encoder_eccentricity_phase: [p1, p2]   # rad, phase of that error
      pin_clearance: c                   # m, radial play of the distal pin at the end point
      thermal_expansion: alpha           # 1/K, of the links (one material)
      temperature_rise: dT               # K, final rise of the links during a run
      thermal_time_constant: tau         # s, first-order approach to that rise
      sensor_drift: [vx, vy]             # m/s per beam, reading drift since the last zero
      beam_cosine_angle: [ax, ay]        # rad, each beam's angle to its axis of travel

Plant side (``JointErrors`` holds the state; ``sim_motors`` applies it to the truth):

* **backlash** b: the play operator. The joint (link) angle stays within +-b/2 of the motor
  angle and moves only when the motor pushes it: after a move the link lags the motor by b/2 on
  the side it came from. A reversal therefore shows a joint error of b, an end-point error of
  b |dC/dq_i| (kinematics.jacobian).
* **encoder eccentricity** e, phi: a disc mounted off-centre reads the motor angle plus
  e sin(angle + phi). The servo holds the *reading* on the setpoint, so the motor really stands
  at the angle whose reading is the setpoint. The error is counted from the home index (the
  index is on the same disc, so its own share is part of the home angle calibration finds): the
  motor angle minus the believed one is -e (sin(angle + phi) - sin(home + phi)), a
  once-per-revolution sinusoid of amplitude e.
* **pin clearance** c (rule chosen here): the distal pin at the end point sits in its hole with
  radial play c; friction and the drag of the platform load it against the motion, so the end
  point trails the kinematic point by c along its last direction of travel (of the joint
  output: C moves along J dq) and stays there at rest. A point approached from two opposite
  directions differs by 2c.
* **thermal growth**: all links (and the base, e) of one material grow by
  alpha dT(t), dT(t) = temperature_rise (1 - exp(-t / tau)), t the simulated time since the
  drives were configured. Scaling every length of the five-bar by (1 + s) scales the end point
  about the base origin by (1 + s) (the angles are unchanged), which is how it is applied.

Sensor side (``SensorErrors``; ``interferometer_model`` applies them to a reading):

* **sensor drift** v: each beam's reading drifts by v (t - t_zero), t_zero when it was last
  zeroed (air refractive index and mount temperature changing during a run).
* **beam cosine error** a: a beam at angle a to its axis of travel reads the displacement along
  its axis times cos a. Distinct from the interferometer's ``beam_misalignment`` parameter and
  the profile's ``frame_rotation``: those turn both beams together (a frame rotation, a
  parameter the ``extended`` set can fit), this shortens each beam's reading.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from fivebar_interfaces_py.model import kinematics
from fivebar_interfaces_py.model.kinematics import FiveBarParams

#: The profile key holding the errors.
KEY = 'unmodelled'
#: Sensible bounds (a unit mistake, mm or arc-min for m or rad, is refused with its name).
PAIRS = ('backlash', 'encoder_eccentricity', 'encoder_eccentricity_phase', 'sensor_drift',
         'beam_cosine_angle')
UNITS = {'backlash': 'rad', 'encoder_eccentricity': 'rad', 'encoder_eccentricity_phase': 'rad',
         'pin_clearance': 'm', 'thermal_expansion': '1/K', 'temperature_rise': 'K',
         'thermal_time_constant': 's', 'sensor_drift': 'm/s', 'beam_cosine_angle': 'rad'}
BOUNDS = {'backlash': (0.0, 0.05), 'encoder_eccentricity': (0.0, 0.01),
          'encoder_eccentricity_phase': (-2 * math.pi, 2 * math.pi),
          'pin_clearance': (0.0, 1e-3), 'thermal_expansion': (0.0, 1e-4),
          'temperature_rise': (-50.0, 50.0), 'thermal_time_constant': (1e-3, 1e6),
          'sensor_drift': (-1e-6, 1e-6), 'beam_cosine_angle': (-0.1, 0.1)}


class PlantErrorsError(ValueError):
    """An ``unmodelled`` mapping that cannot be read; the message is one line."""


@dataclass(frozen=True)
class Unmodelled:
    """The errors of one profile, SI units (module docstring); all zero = an ideal rig."""

    backlash: tuple[float, float] = (0.0, 0.0)
    encoder_eccentricity: tuple[float, float] = (0.0, 0.0)
    encoder_eccentricity_phase: tuple[float, float] = (0.0, 0.0)
    pin_clearance: float = 0.0
    thermal_expansion: float = 0.0
    temperature_rise: float = 0.0
    thermal_time_constant: float = 600.0
    sensor_drift: tuple[float, float] = (0.0, 0.0)
    beam_cosine_angle: tuple[float, float] = (0.0, 0.0)

    @property
    def plant_active(self) -> bool:
        """Whether any error acts on the robot (the motors' side)."""
        return bool(any(self.backlash) or any(self.encoder_eccentricity)
                    or self.pin_clearance or (self.thermal_expansion and self.temperature_rise))

    @property
    def sensor(self) -> SensorErrors:
        return SensorErrors(self.sensor_drift, self.beam_cosine_angle)

    def only(self, name: str) -> Unmodelled:
        """These errors with all but ``name`` (and the phase/thermal companions it needs) off."""
        keep = {name, 'encoder_eccentricity_phase', 'thermal_time_constant'}
        if name == 'thermal_expansion':
            keep.add('temperature_rise')
        return Unmodelled(**{f.name: getattr(self, f.name) for f in fields(self)
                             if f.name in keep})

    def as_dict(self) -> dict[str, Any]:
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in fields(self)}


#: The errors an experiment can switch on one at a time (``Unmodelled.only``).
SINGLE_ERRORS = ('backlash', 'encoder_eccentricity', 'pin_clearance', 'thermal_expansion',
                 'sensor_drift', 'beam_cosine_angle')


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value):
        raise PlantErrorsError(f'{KEY}.{name} must be finite numbers ({UNITS[name]})')
    lo, hi = BOUNDS[name]
    if not lo <= value <= hi:
        raise PlantErrorsError(f'{KEY}.{name} = {value!r} {UNITS[name]} outside [{lo:g}, '
                               f'{hi:g}]: check the unit')
    return float(value)


def parse(data: Any) -> Unmodelled:
    """The ``unmodelled`` mapping of a profile (None: all off); PlantErrorsError if wrong."""
    if data is None:
        return Unmodelled()
    if not isinstance(data, Mapping):
        raise PlantErrorsError(f'{KEY} must be a mapping of error parameters')
    unknown = sorted(set(map(str, data)) - set(UNITS))
    if unknown:
        raise PlantErrorsError(f'unknown {KEY} keys {", ".join(unknown)} '
                               f'(known: {", ".join(UNITS)})')
    values: dict[str, Any] = {}
    for name, value in data.items():
        if name in PAIRS:
            if not isinstance(value, (list, tuple)) or len(value) != 2:
                raise PlantErrorsError(f'{KEY}.{name} must be a list of 2 numbers '
                                       f'({UNITS[name]}, one per joint or beam)')
            values[name] = (_number(name, value[0]), _number(name, value[1]))
        else:
            values[name] = _number(name, value)
    return Unmodelled(**values)


# -- joint side -------------------------------------------------------------------------------
def eccentricity(angle: np.ndarray, home: np.ndarray, amplitude: np.ndarray,
                 phase: np.ndarray) -> np.ndarray:
    """Reading minus true angle (..., 2), rad, of eccentric encoders counted from the home
    index: amplitude (sin(angle + phase) - sin(home + phase))."""
    a = np.asarray(angle, dtype=float)
    return np.asarray(amplitude) * (np.sin(a + phase) - np.sin(np.asarray(home) + phase))


def motor_angle(reading: np.ndarray, home: np.ndarray, amplitude: np.ndarray,
                phase: np.ndarray) -> np.ndarray:
    """True motor angles (..., 2) whose eccentric reading is ``reading`` (the servo's target).

    Fixed point of angle = reading - eccentricity(angle): a contraction by the factor
    amplitude (<= 0.01 rad), so four steps leave less than amplitude^5.
    """
    r = np.asarray(reading, dtype=float)
    angle = r
    for _ in range(4):
        angle = r - eccentricity(angle, home, amplitude, phase)
    return angle


def play(output: np.ndarray, motor: np.ndarray, backlash: np.ndarray) -> np.ndarray:
    """The play operator, one step: the output moves only as far as the motor pushes it."""
    half = 0.5 * np.asarray(backlash)
    return np.clip(output, motor - half, motor + half)


def play_path(output: np.ndarray, motor: np.ndarray, backlash: np.ndarray) -> np.ndarray:
    """Outputs (K, 2) of the play operator from ``output`` (2,) along motor angles (K, 2).

    Exact and vectorised: within a run where a joint moves one way the output is the one-step
    clip of the run's start against each sample (the running extreme is the sample itself); the
    loop is over reversals (none in a move), not over samples.
    """
    motor = np.asarray(motor, dtype=float)
    out = np.empty_like(motor)
    half = 0.5 * np.asarray(backlash, dtype=float)
    for j in range(motor.shape[1]):
        # the first sample is one step from the present state, then runs from it
        start, o = 0, float(np.clip(output[j], motor[0, j] - half[j], motor[0, j] + half[j]))
        step = np.sign(np.diff(motor[:, j]))
        moving = np.flatnonzero(step)
        turns = moving[1:][step[moving[1:]] != step[moving[:-1]]] + 1 if moving.size else []
        for end in [*map(int, turns), len(motor)]:
            seg = motor[start:end, j]
            out[start:end, j] = np.clip(o, seg - half[j], seg + half[j])
            o, start = float(out[end - 1, j]), end
    return out


def thermal_strain(t: float | np.ndarray, errors: Unmodelled) -> np.ndarray:
    """Strain alpha dT(t) of the links at simulated time t (s) since the drives were set up."""
    rise = errors.temperature_rise * -np.expm1(-np.asarray(t, dtype=float)
                                               / errors.thermal_time_constant)
    return errors.thermal_expansion * rise


def grown(params: FiveBarParams, strain: float) -> FiveBarParams:
    """The robot with every length (e and the four links) grown by ``strain``."""
    k = 1.0 + float(strain)
    return FiveBarParams(params.theta10, params.theta20, params.e * k, params.l11 * k,
                         params.l12 * k, params.l21 * k, params.l22 * k)


def trailing_offset(joints: np.ndarray, direction: np.ndarray, truth: FiveBarParams,
                    clearance: float, points: np.ndarray | None = None) -> np.ndarray:
    """Pin-clearance displacement (..., 2), m: -clearance along dC = J dq (direction dq of the
    last joint motion, (..., 2)); zero where the joints have not moved yet."""
    if not clearance:
        return np.zeros(np.shape(joints))
    dc = np.einsum('...ij,...j->...i', kinematics.jacobian(joints, truth, points),
                   np.asarray(direction, dtype=float))
    norm = np.linalg.norm(dc, axis=-1, keepdims=True)
    unit = np.divide(dc, norm, out=np.zeros_like(dc), where=norm > 0)
    return -clearance * unit


def last_direction(start: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """Per sample of a joint path (K, 2), the last nonzero change of the joints up to it,
    ``start`` (2,) before the first change."""
    steps = np.diff(joints, axis=0, prepend=np.asarray(joints[:1]))
    moved = np.any(steps != 0, axis=1)
    last = np.maximum.accumulate(np.where(moved, np.arange(len(joints)), -1))
    return np.where((last >= 0)[:, None], steps[np.maximum(last, 0)], start)


class JointErrors:
    """The plant-side errors of one simulated robot, with their state (play, direction, time).

    ``step`` once per control cycle with the encoders' angles (what the servo holds, rad,
    physical: the counter's zero plus its offset); ``end_point`` and ``path`` give the true end
    point. Cheap per cycle (a clip of two angles); kinematics only when the truth is read.
    """

    def __init__(self, errors: Unmodelled, truth: FiveBarParams):
        self.errors, self.truth = errors, truth
        self._b = np.asarray(errors.backlash, dtype=float)
        self._ecc = (truth.home, np.asarray(errors.encoder_eccentricity, dtype=float),
                     np.asarray(errors.encoder_eccentricity_phase, dtype=float))
        self.time = 0.0
        self.joints: np.ndarray | None = None
        self.direction = np.zeros(2)

    def reset(self, encoder_angles: np.ndarray) -> None:
        """Power-on: the links centred in their play, time 0, no motion yet."""
        self.time = 0.0
        self.joints = motor_angle(encoder_angles, *self._ecc)
        self.direction = np.zeros(2)

    def step(self, period: float, encoder_angles: np.ndarray) -> None:
        if self.joints is None:
            self.reset(encoder_angles)
        assert self.joints is not None
        self.time += float(period)
        new = play(self.joints, motor_angle(encoder_angles, *self._ecc), self._b)
        change = new - self.joints
        if np.any(change != 0):
            self.direction = change
        self.joints = new

    def geometry(self) -> FiveBarParams:
        """The true robot now (thermal growth included)."""
        return grown(self.truth, float(thermal_strain(self.time, self.errors)))

    def end_point(self, joints: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """True end points (..., 2), m, of true joint angles and last motion directions."""
        p = kinematics.forward(joints, self.truth, classify=False).values
        k = 1.0 + float(thermal_strain(self.time, self.errors))
        return k * p + trailing_offset(joints, direction, self.truth,
                                       self.errors.pin_clearance, p)

    def now(self) -> np.ndarray:
        """True end point (2,), m, in the present state."""
        assert self.joints is not None   # stepped or reset first
        return self.end_point(self.joints, self.direction)

    def path(self, encoder_angles: np.ndarray) -> np.ndarray:
        """True end points (K, 2) along encoder angles (K, 2) from the present state, without
        changing it (a planned move, evaluated at once; the strain of the present time)."""
        assert self.joints is not None
        joints = play_path(self.joints, motor_angle(encoder_angles, *self._ecc), self._b)
        return self.end_point(joints, last_direction(self.direction, joints))


# -- sensor side ------------------------------------------------------------------------------
@dataclass(frozen=True)
class SensorErrors:
    """Drift (m/s per beam, since the last zero) and cosine angle (rad per beam)."""

    drift: tuple[float, float] = (0.0, 0.0)
    cosine_angle: tuple[float, float] = (0.0, 0.0)

    @property
    def active(self) -> bool:
        return bool(any(self.drift) or any(self.cosine_angle))

    def apply(self, readings: np.ndarray, since_zero: float) -> np.ndarray:
        """Readings (..., 2) of a beam at the cosine angle, drifted for ``since_zero`` s."""
        return (np.asarray(readings, dtype=float) * np.cos(self.cosine_angle)
                + np.asarray(self.drift) * float(since_zero))
