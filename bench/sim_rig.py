"""An in-process rig that drives the real simulation pieces, for benches that run many
calibrations: the driver's ``controller.Controller`` over ``sim_motors.SimulatedMotorBackend``
(the true robot of a sim profile, its unmodelled errors included) and the interferometer's
``InterferometerModel`` (noise, and the profile's sensor errors), stepped in simulated time.

The port's bookkeeping (geometry parameters, the calibration record and lease, sensor faults,
cancel) is ``tests/fake_rig.FakeRig``'s; this class replaces what is physical in it: homing
through the drives' homing sequences, moves through the controller's trajectories at the
control period, samples of the plant's true end point at the sensor's rate, and pauses (the
procedure's settle time) that let simulated time pass, so drift and thermal growth act over a
run as long as a real one. The procedure sees ``time_scale`` 1: robot seconds are simulated
seconds, none of which is waited for in wall time.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'tests'))

from fake_rig import FakeRig  # noqa: E402

from fivebar_calibration import states  # noqa: E402
from fivebar_calibration.rig import ports as port  # noqa: E402
from fivebar_calibration.rig import rules  # noqa: E402
from fivebar_calibration.sweep import sampling  # noqa: E402
from fivebar_driver.control.controller import HOMING, MOVING, Controller, Limits  # noqa: E402
from fivebar_driver.hardware.backend import BackendConfig  # noqa: E402
from fivebar_driver.sim.interferometer import InterferometerConfig, InterferometerModel  # noqa: E402
from fivebar_driver.sim.motors import SimulatedMotorBackend  # noqa: E402
from fivebar_driver.sim.profiles import SimProfile  # noqa: E402
from fivebar_interfaces_py.model import kinematics  # noqa: E402

#: Longest simulated time (s) one move or one homing may take before the rig gives up.
MOVE_LIMIT = 60.0


class SimRig(FakeRig):
    """The procedure's ``RigPort`` over the real controller, simulated drives and sensor."""

    def __init__(self, profile: SimProfile, sigma: float = 1e-5, seed: int = 1,
                 mode: str = 'displacement', rate: float = 1000.0, period: float = 1e-3,
                 nominal: kinematics.FiveBarParams = kinematics.NOMINAL):
        super().__init__(truth=profile.truth, mode=mode, sigma=sigma, seed=seed,
                         nominal=nominal, rotation=profile.frame_rotation)
        self.profile, self.rate, self.period = profile, float(rate), float(period)
        self.time = 0.0   # simulated s since power-on
        config = BackendConfig()
        self.backend = SimulatedMotorBackend(profile, seed=seed)
        self.backend.configure(config)
        self.backend.activate()
        self.controller = Controller(self.backend, self.model(), Limits(),
                                     2.0 * math.pi / config.index_per_revolution)
        self.interferometer = InterferometerModel(
            InterferometerConfig(mode=mode, noise_sigma=(sigma, sigma),
                                 rotation=profile.frame_rotation), seed, profile.unmodelled.sensor)

    # -- simulated time ------------------------------------------------------------------------
    def advance(self, seconds: float) -> list:
        """Let ``seconds`` pass at rest in one control cycle; the controller's events."""
        self.time += seconds
        return self.controller.update(seconds)

    def _run_until(self, busy, label: str) -> list:
        events: list = []
        steps = int(MOVE_LIMIT / self.period)
        for _ in range(steps):
            if not busy():
                return events
            events += self.advance(self.period)
        raise states.RunError(f'timed out after {MOVE_LIMIT:g} s (simulated) waiting for {label}')

    def true_point(self) -> np.ndarray:
        return self.backend.ground_truth()

    def believed(self) -> np.ndarray:
        self.controller.model = self.model()   # the driver runs on its parameters
        return self.controller.believed()

    # -- the ports' side (what is physical) ----------------------------------------------------
    def describe_robot(self, waits: port.Waits) -> port.RobotInfo:
        return dataclasses.replace(super().describe_robot(waits), time_scale=1.0,
                                   publish_rate=1.0 / self.period)

    def describe_sensor(self, waits: port.Waits) -> port.SensorInfo:
        return dataclasses.replace(super().describe_sensor(waits), rate=self.rate)

    def home(self) -> str:
        self._check()
        self.log.append('home')
        self.event('home')
        self.controller.model = self.model()
        reason = self.controller.start_homing()
        if reason:
            raise states.RunError(f'driver refused homing: {reason}')
        events = self._run_until(lambda: self.controller.state == HOMING, 'homing')
        result = next((r for kind, r in events if kind == 'homed'), None)
        if result is None or not result.success:
            raise states.RunError(result.message if result else 'homing did not finish')
        self.homed = True
        return result.message

    def switch_to_index(self) -> np.ndarray:
        self._check()
        return self.controller.switch_to_index.copy()

    def switch_to_home_index(self) -> np.ndarray:
        self._check()
        c = self.controller
        return c.switch_to_index - c.slip.periods * c.index_spacing

    def zero(self) -> str | None:
        epoch = super().zero()   # zero point, epoch, beam state as the fake rig keeps them
        assert self.zero_point is not None
        self.interferometer.zero(self.zero_point, self.time)
        return epoch

    def move(self, joints, pose, expected, tol, deadline, label) -> np.ndarray:
        self._check()
        self.check_faults(label)
        self.event('move')
        self.controller.model = self.model()
        if pose is not None:
            reason = self.controller.move_pose(np.asarray(pose, dtype=float))
        else:
            reason = self.controller.move_joints(np.asarray(joints, dtype=float))
        if reason:
            raise states.RunError(f'driver refused the move to {label}: refused: {reason}')
        self._run_until(lambda: self.controller.state == MOVING, label)
        self.log.append(f'move {label}')
        return self.believed()

    def wait_at_rest(self, target, tol, timeout, label, period=0.0, settle=0.0) -> np.ndarray:
        self._check()
        self._check_geometry(label)
        q = self.believed()
        if target is not None and rules.rest_offset(q, target, period) > tol:
            raise states.RunError(f'{label}: at {q} rad, not within {tol:g} rad of {target}')
        self.pause(settle)
        return q

    def sample(self, spec: port.SampleSpec, deadline: float, label: str) -> sampling.Reading:
        """After ``spec.delay`` s of settling, readings of the true end point at the sensor's
        rate, the plant stepped between them (drift and growth go on while it averages)."""
        self._check()
        self.event('sample')
        self.check_faults(label)
        self.advance(max(spec.delay, 0.0))
        window = sampling.SampleWindow(self.time, spec.count, mad_k=spec.mad_k,
                                       max_abs=spec.max_reading)
        while not window.done():
            self.advance(1.0 / self.rate)
            stamp_ns = int(round(self.time * 1e9))
            truth = self.backend.ground_truth()
            window.offer(self.time, self.interferometer.read(truth, self.time), stamp_ns)
        reading, reason = _averaged(window)
        if reading is None:
            raise states.RunError(f'no valid reading at {label}: {reason}')
        return reading

    def pause(self, seconds: float) -> None:
        self._check()
        if seconds > 0:
            self.advance(seconds)


def _averaged(window: sampling.SampleWindow) -> tuple[sampling.Reading | None, str]:
    """The window's average, or None and why it has none."""
    try:
        return window.reading(), ''
    except sampling.SamplingError as exc:
        return None, str(exc)


__all__ = ['SimRig']


def run_procedure(rig: SimRig, settings, node: str) -> tuple:
    """One calibration run of the real procedure on ``rig`` with ``settings``
    (fivebar_calibration.settings.Settings), quiet: (run, its final result)."""
    from fivebar_calibration.output import persist
    from fivebar_calibration.run.procedure import Procedure
    from fivebar_calibration.run.progress import Run
    run = Run(settings, persist.utc_stamp(), persist.iso_now())
    Procedure(rig, run, node=node, progress=lambda *a: None,
              log=lambda level, text: None).run_all()
    return run, run.outcome
