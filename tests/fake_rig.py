"""An in-process rig for the procedure's tests: a ``RigPort`` without DDS.

The robot is the shared kinematics with a true geometry the procedure never sees; the driver
believes ``home`` and its model; the sensor measures the true end point (displacement from
where it was zeroed, or absolute) with seeded Gaussian noise. Every call checks the run's cancel
event as the ROS adapter does. Faults are injected with ``on(event, k, action)``: ``action(rig)``
runs at the k-th (0-based) call of ``event`` (home, zero, move, sample, set_geometry, progress
of a state), and may raise what the real adapter would raise or change the rig (break the beam,
write the driver's parameters as another client would, lag the sensor).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable

import numpy as np

from fivebar_calibration import rig_port as port
from fivebar_calibration import rig_rules as rules
from fivebar_calibration import sampling
from fivebar_interfaces_py import kinematics, measurement, names
from fivebar_interfaces_py.kinematics import FiveBarParams

PAPER_EXPERIMENT = FiveBarParams.from_lengths([0.734212, 2.420469],
                                              [0.024889896, 0.069854834, 0.099864719])
STEP = 2.0 * math.pi / 2 ** 22   # encoder resolution, rad


class FakeRig:
    """A five-bar and its interferometer in this process; see the module docstring."""

    def __init__(self, truth: FiveBarParams = PAPER_EXPERIMENT, mode: str = 'displacement',
                 sigma: float = 1e-5, seed: int = 1, nominal: FiveBarParams = kinematics.NOMINAL,
                 rotation: float = 0.0) -> None:
        self.truth, self.mode, self.sigma, self.nominal = truth, mode, sigma, nominal
        self.rotation = rotation
        self.rng = np.random.default_rng(seed)
        self.geometry = {names.P_HOME_POSITION: list(nominal.home),
                         names.P_LINK_LENGTHS: list(nominal.link_lengths),
                         names.P_LINK_LENGTHS_EXTENDED: []}
        self.dq = np.zeros(2)          # joint increments from the home index (encoder)
        self.homed = False
        self.zero_point: np.ndarray | None = None
        self.beam_ok = True
        self.epoch = 0
        self.run_epoch: int | None = None   # the zero the run made
        self.home_answer = ('homed: motor_1 switch-to-index 2.813 deg, motor_2 switch-to-index '
                            '1.406 deg')
        self.lag = False               # the sensor keeps showing the previous point
        self._last = np.zeros(2)
        self.clock_ns = 1_000_000_000   # the sensor's stamps: one sample a microsecond (rate)
        self.waits = port.Waits()
        self.expected: dict | None = None
        self.hooks: dict[tuple[str, int], Callable[[FakeRig], None]] = {}
        self.calls: dict[str, int] = defaultdict(int)
        self.log: list[str] = []       # what was done, in order
        self.opened = self.closed = 0

    # -- test side -----------------------------------------------------------------------------
    def on(self, event: str, k: int, action: Callable[[FakeRig], None]) -> FakeRig:
        self.hooks[(event, k)] = action
        return self

    def event(self, name: str) -> None:
        k = self.calls[name]
        self.calls[name] += 1
        action = self.hooks.get((name, k))
        if action is not None:
            action(self)

    def model(self) -> FiveBarParams:
        g = self.geometry
        return FiveBarParams.from_parameters(g[names.P_HOME_POSITION], g[names.P_LINK_LENGTHS],
                                             g[names.P_LINK_LENGTHS_EXTENDED])

    def true_point(self) -> np.ndarray:
        return kinematics.forward(self.truth.home + self.dq, self.truth).values

    def _check(self) -> None:
        if self.waits.cancel.is_set():
            raise port.CancelledError()

    # -- RigPort -------------------------------------------------------------------------------
    def open(self, waits: port.Waits) -> None:
        self.waits = waits
        self.opened += 1
        self.run_epoch = None

    def close(self) -> None:
        self.closed += 1

    def describe(self, waits: port.Waits) -> port.RigInfo:
        self._check()
        self.event('describe')
        g = self.geometry
        return port.RigInfo('/fake_driver', '/fake_interferometer',
                            np.array(g[names.P_HOME_POSITION]), np.array(g[names.P_LINK_LENGTHS]),
                            np.array(g[names.P_LINK_LENGTHS_EXTENDED]), self.nominal, self.model(),
                            self.mode, margin=0.1, lower=[-0.5, 1.1416], upper=[2.0, 3.6416],
                            step=STEP, time_scale=1e6, max_velocity=2.0, max_acceleration=20.0,
                            rate=1e6, noise_sigma=[self.sigma, self.sigma], publish_rate=1e6)

    def check_free(self) -> None:
        self.event('check_free')

    def home(self) -> str:
        self._check()
        self.log.append('home')
        self.event('home')
        self.dq = np.zeros(2)
        self.homed = True
        return self.home_answer

    def zero(self) -> str | None:
        self._check()
        self.log.append('zero')
        self.event('zero')
        self.zero_point = self.true_point()
        self.beam_ok = True
        self.epoch += 1
        self.run_epoch = self.epoch
        return str(self.epoch)

    def move(self, joints, pose, expected, tol, deadline, label) -> np.ndarray:
        self._check()
        self.check_faults(label)
        if not self.homed:
            raise port.RunError(f'driver refused the move to {label}: refused: not homed')
        self.event('move')
        model = self.model()
        if pose is not None:
            res = kinematics.inverse(np.asarray(pose, dtype=float), model, 0.0)
            if not res.ok:
                raise port.RunError(f'driver refused the move to {label}: refused: out of reach')
            joints = res.values
        self.dq = np.round((np.asarray(joints, dtype=float) - model.home) / STEP) * STEP
        self.log.append(f'move {label}')
        return model.home + self.dq

    def wait_at_rest(self, target, tol, timeout, label) -> np.ndarray:
        self._check()
        self._check_geometry(label)   # a broken beam is cleared by the zero that follows
        q = self.model().home + self.dq
        if target is not None and np.max(np.abs(q - target)) > tol:
            raise port.RunError(f'timed out after {timeout:g} s waiting for {label}')
        return q

    def resting(self, target, tol) -> bool:
        return bool(np.max(np.abs(self.model().home + self.dq - target)) <= tol)

    def sample(self, spec: port.SampleSpec, deadline: float, label: str) -> sampling.Reading:
        self._check()
        self.event('sample')
        self.check_faults(label)
        if not self.lag:
            p = self.true_point()
            if self.mode == measurement.DISPLACEMENT:
                self._last = measurement.to_measurement_frame(p, self.mode, self.zero_point,
                                                              self.rotation)
            else:
                self._last = measurement.to_measurement_frame(p, self.mode, None, self.rotation)
        window = sampling.SampleWindow(0.0, spec.count, mad_k=spec.mad_k,
                                       max_abs=spec.max_reading)
        while not window.done():
            self.clock_ns += 1000
            window.offer(self.clock_ns * 1e-9, self._last + self.rng.normal(0.0, self.sigma, 2),
                         self.clock_ns)
        try:
            return window.reading()
        except sampling.SamplingError as exc:
            raise port.RunError(f'no valid reading at {label}: {exc}') from None

    def pause(self, seconds: float) -> None:
        self._check()

    def check_faults(self, label: str) -> None:
        values = {names.DIAG_BEAM: names.BEAM_OK if self.beam_ok else names.BEAM_INTERRUPTED,
                  names.DIAG_ZERO_EPOCH: str(self.epoch)}
        run_epoch = None if self.run_epoch is None else str(self.run_epoch)
        fault = rules.sensor_fault(False, values, run_epoch, label)
        if fault is not None:
            raise fault
        self._check_geometry(label)

    def _check_geometry(self, label: str) -> None:
        fault = rules.geometry_fault(self.expected, self.geometry, '/fake_driver', label)
        if fault is not None:
            raise fault

    def confirm_no_break(self) -> None:
        self._check()
        self.check_faults('the end of the measurements')

    def expect_geometry(self, geometry) -> None:
        self.expected = None if geometry is None else rules.geometry(geometry)

    def set_geometry(self, values) -> str | None:
        self.event('set_geometry')
        if self.calls.get('refuse_geometry'):
            return 'home_position[0] is 0.9 rad from nominal (bound 0.2 rad)'
        self.geometry = {n: [float(v) for v in values.get(n, self.geometry[n])]
                         for n in self.geometry}
        self.log.append('set_geometry')
        return None

    def read_geometry(self, names_) -> dict:
        self._check()
        return {n: list(self.geometry[n]) for n in names_}

    def wait_geometry_shown(self, geometry) -> None:
        self._check()

    def stop(self) -> None:
        self.log.append('stop')

    def wake(self) -> None:
        pass

    # the calibration node's in-process API asks these of its rig
    corrected_pose_topic = '/corrected_pose'

    def wait_for_services(self, timeout: float) -> str | None:
        return None

    def rejected_messages(self) -> dict[str, int]:
        return {'joint_states': 0, 'measured_position': 0}

    def sensor_status(self) -> port.DiagStatus | None:
        values = {names.DIAG_MODE: self.mode,
                  names.DIAG_ZEROED: names.FLAG_TRUE if self.epoch else names.FLAG_FALSE,
                  names.DIAG_BEAM: names.BEAM_OK if self.beam_ok else names.BEAM_INTERRUPTED,
                  names.DIAG_ZERO_EPOCH: str(self.epoch),
                  names.DIAG_NOISE_SIGMA: f'{self.sigma!r},{self.sigma!r}'}
        return port.DiagStatus('/fake_interferometer', 0 if self.beam_ok else 2, 'measuring',
                               values)


def refuse(message: str, kind: type = port.RunError) -> Callable[[FakeRig], None]:
    """A hook that raises ``kind(message)``."""
    def action(_rig: FakeRig) -> None:
        raise kind(message)
    return action


__all__ = ['FakeRig', 'PAPER_EXPERIMENT', 'refuse']
