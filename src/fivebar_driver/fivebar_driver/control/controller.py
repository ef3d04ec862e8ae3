"""The driver's controller: states, command checks, trajectories, over a motor backend (no rclpy).

States: ``unhomed`` -> (home) -> ``homing`` -> ``idle`` <-> ``moving``. The controller believes
joint angle = ``home_position`` + counts * 2 pi / cpr, and checks every command with its believed
model (the adopted parameters) before anything moves: homed, idle, finite, inside the joint
limits, reachable and clear of both kinds of singularity along the whole joint-space path. A
refusal is a one-line reason; nothing moves.

Move targets are rounded to whole encoder counts first, so a move ends with the counter exactly
on the commanded count and the velocity exactly 0.

A move is sampled once, vectorised, at the control period (a ``Plan``); each cycle then only
applies the next sample. The node evaluates the kinematics of a whole plan in one call too,
which is what lets the loop run at 1 kHz in Python.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fivebar_driver.control import index_slip, motor
from fivebar_driver.control.trajectory import Deceleration, Trapezoid
from fivebar_driver.hardware.backend import MotorBackend, MotorCommand, MotorState
from fivebar_interfaces_py.contract import names
from fivebar_interfaces_py.contract.names import JOINT_NAMES
from fivebar_interfaces_py.model import kinematics

# the states as ~/status spells them
UNHOMED, HOMING, IDLE, MOVING = (names.STATE_UNHOMED, names.STATE_HOMING, names.STATE_IDLE,
                                 names.STATE_MOVING)
#: Points checked along a joint-space path for reach and singularities.
PATH_SAMPLES = 33
_PATH_FRACTIONS = np.linspace(0.0, 1.0, PATH_SAMPLES)[:, None]


@dataclass
class Limits:
    lower: np.ndarray = field(default_factory=lambda: np.array([-0.5, np.pi - 2.0]))
    upper: np.ndarray = field(default_factory=lambda: np.array([2.0, np.pi + 0.5]))
    max_velocity: float = 2.0          # rad/s
    max_acceleration: float = 20.0     # rad/s^2
    singularity_margin: float = kinematics.DEFAULT_SINGULARITY_MARGIN
    index_margin: float = 0.01         # rad
    refuse_index_risk: bool = True


@dataclass
class Plan:
    """A move sampled at the control period: setpoints (rad from the counter's zero)."""

    times: np.ndarray       # (K,) s since the start of the trajectory
    position: np.ndarray    # (K, 2) rad
    velocity: np.ndarray    # (K, 2) rad/s
    period: float
    version: int
    index: int = -1         # last applied sample

    def __len__(self) -> int:
        return len(self.times)


@dataclass
class HomingResult:
    success: bool
    message: str


def _deg(x: float) -> str:
    return f'{np.degrees(x):.3f} deg'


class Controller:
    """Joint-space motion control of the five-bar through a backend."""

    def __init__(self, backend: MotorBackend, model: kinematics.FiveBarParams,
                 limits: Limits, index_spacing: float, homing_direction: float = 1.0):
        """``homing_direction``: +1 where homing ends on the index after the switch edge in
        the positive joint direction, -1 where it ends below it (CiA 402 methods 3, 6)."""
        self.backend = backend
        self.model = model
        self.limits = limits
        self.index_spacing = index_spacing
        self.homing_direction = float(homing_direction)
        self.state = UNHOMED
        self.index_risk = False
        self.switch_to_index = np.zeros(2)
        #: index_slip_policy, the record d0 (rad, None = none) and the last homing's slip
        self.slip_policy = names.SLIP_CORRECT
        self.switch_record: np.ndarray | None = None
        self.slip = index_slip.no_slip()
        #: rad added to home_position while the last homing's slip is corrected
        self.home_shift = np.zeros(2)
        self.slip_refused = False     # the last homing was refused for an index slip
        self._traj: Trapezoid | Deceleration | None = None
        self._t = 0.0
        self.plan: Plan | None = None
        #: the plan whose next sample the last ``update`` applied, None if it applied none
        self.cycle_plan: Plan | None = None
        self._plan_version = 0
        self._target_counts = np.zeros(2, dtype=np.int64)
        self._hold = np.zeros(2)
        self.reading = backend.read(0.0)

    # -- belief ----------------------------------------------------------------------------
    @property
    def step(self) -> float:
        return self.backend.step

    @property
    def home(self) -> np.ndarray:
        """Believed joint angles at the zero index: home_position + the slip correction."""
        return self.model.home + self.home_shift

    def believed(self, reading: MotorState | None = None) -> np.ndarray:
        """Believed joint angles, rad: home + counts * 2 pi / cpr."""
        r = reading or self.reading
        return self.home + r.counts.astype(float) * self.step

    @property
    def velocity(self) -> np.ndarray:
        return self.reading.velocity

    # -- checks ----------------------------------------------------------------------------
    def busy_reason(self) -> str | None:
        """Why a command cannot start now (a drive fault, the state), or None."""
        if self.reading.fault:
            return f'drive fault: {self.reading.fault}; call ~/reset_fault'
        if self.state == UNHOMED:
            return 'not homed: call ~/home first'
        if self.state == HOMING:
            return 'homing in progress'
        if self.state == MOVING:
            return 'moving: wait until idle or call ~/stop'
        return None

    def check_joint_target(self, q: np.ndarray) -> str | None:
        q = np.asarray(q, dtype=float)
        if q.shape != (2,) or not np.all(np.isfinite(q)):
            return 'target joint angles must be 2 finite numbers (rad)'
        lo, hi = self.limits.lower, self.limits.upper
        for i, name in enumerate(JOINT_NAMES):
            if not lo[i] <= q[i] <= hi[i]:
                return (f'{name} target {q[i]:.4f} rad outside joint limits '
                        f'[{lo[i]:.4f}, {hi[i]:.4f}] rad')
        # the target itself, then the straight joint path to it: one kinematics call
        s = _PATH_FRACTIONS
        start = self.believed()
        status = kinematics.forward(np.vstack([q, start + (q - start) * s]), self.model,
                                    self.limits.singularity_margin).status
        if status[0] != kinematics.OK:
            return f'target {kinematics.STATUS_TEXT[int(status[0])]}'
        bad = np.flatnonzero(status[1:] != kinematics.OK)
        if bad.size:
            return (f'path to target passes {kinematics.STATUS_TEXT[int(status[1 + bad[0]])]}'
                    f' at {100.0 * float(s[bad[0], 0]):.0f} % of the move')
        return None

    def joint_target_of_pose(self, xy: np.ndarray) -> tuple[np.ndarray | None, str | None]:
        """Believed joint angles reaching end point xy (m) with the adopted IK, or a reason."""
        xy = np.asarray(xy, dtype=float)
        if xy.shape != (2,) or not np.all(np.isfinite(xy)):
            return None, 'target pose must be 2 finite numbers (m)'
        res = kinematics.inverse(xy, self.model, self.limits.singularity_margin)
        if not res.ok:
            return None, (f'target ({xy[0]:.6f}, {xy[1]:.6f}) m '
                          f'{kinematics.STATUS_TEXT[int(res.status)]}')
        return res.values, None

    # -- commands --------------------------------------------------------------------------
    def move_joints(self, q: np.ndarray) -> str | None:
        """Start a move to believed joint angles q (rad); returns a refusal reason or None."""
        reason = self.busy_reason() or self.check_joint_target(q)
        if reason:
            return reason
        counts = np.round((np.asarray(q, dtype=float) - self.home) / self.step)
        self._target_counts = counts.astype(np.int64)
        start = self.reading.counts.astype(float) * self.step
        self._traj = Trapezoid(start, counts * self.step, self.limits.max_velocity,
                               self.limits.max_acceleration)
        self._t = 0.0
        self.plan = None
        self.state = MOVING
        return None

    def move_pose(self, xy: np.ndarray) -> str | None:
        reason = self.busy_reason()
        if reason:
            return reason
        q, reason = self.joint_target_of_pose(xy)
        if q is None:
            return reason
        return self.move_joints(q)

    def start_homing(self) -> str | None:
        if self.reading.fault:
            return self.busy_reason()
        if self.state == HOMING:
            return 'homing in progress'
        if self.state == MOVING:
            return 'moving: wait until idle or call ~/stop'
        self.backend.write(MotorCommand(home=True))
        self.state, self.slip_refused = HOMING, False
        return None

    def reset_fault(self) -> tuple[bool, str]:
        """Clear a latched drive fault where the drives allow it: (success, what happened)."""
        before = self.reading.fault
        if not before:
            return True, 'no fault to reset'
        self.backend.write(MotorCommand(reset_fault=True))
        self.reading = self.backend.read(0.0)
        if self.reading.fault:
            return False, f'fault not reset: {self.reading.fault}'
        note = ''
        if self.state == IDLE and not self.reading.homed:
            self.state, note = UNHOMED, '; not homed: call ~/home'  # a drive lost its zero
        return True, f'fault reset ({before}){note}'

    def stop(self) -> str:
        """Stop: brake along the path while moving, abort homing; returns what was done."""
        if self.state == MOVING and isinstance(self._traj, Trapezoid):
            self._traj = self._traj.stopping(self._t)
            self._t = 0.0
            self.plan = None
            return 'braking to a stop'
        if self.state == HOMING:
            self.backend.write(MotorCommand(abort_homing=True))
            self.state = UNHOMED
            return 'homing aborted: not homed'
        return 'already stopped' if self.state != MOVING else 'braking to a stop'

    def halt(self) -> str:
        """Stop at once, where the motors are (shutdown): hold the present count, no braking
        ramp (the loop that would run it is ending); abort homing. Returns what was done."""
        was = self.state
        if was == HOMING:
            self.backend.write(MotorCommand(abort_homing=True))
            self.state = UNHOMED
        elif was == MOVING:
            self.backend.write(MotorCommand(position=self.reading.counts * self.step,
                                            velocity=np.zeros(2)))
            self._traj = None
            self.plan = None
            self.state = IDLE
        return {HOMING: 'homing aborted', MOVING: 'move stopped'}.get(was, 'at rest')

    # -- cycle -----------------------------------------------------------------------------
    def _sample_plan(self, period: float) -> Plan:
        """Sample the rest of the trajectory at ``period``; the last sample is the exact end."""
        traj = self._traj
        assert traj is not None   # only while moving
        n = max(1, int(np.ceil((traj.duration - self._t) / period - 1e-9)))
        times = self._t + period * np.arange(1, n + 1)
        pos, vel = traj.sample(times)
        # on the commanded count exactly (a stop ends on the nearest count)
        pos[-1] = np.round(traj.end / self.step) * self.step
        vel[-1] = 0.0
        self._plan_version += 1
        return Plan(times, pos, vel, period, self._plan_version)

    def plan_believed(self) -> np.ndarray:
        """Believed joint angles (K, 2) of the plan's samples, as the encoder reads them."""
        assert self.plan is not None   # called for a cycle that applied a plan
        return self.home + np.round(self.plan.position / self.step) * self.step

    def update(self, period: float) -> list:
        """One control cycle of ``period`` simulated seconds; returns events.

        Events: ``('homed', HomingResult)``, ``('move_done', None)``, ``('fault', text)`` when
        the drives' fault appears, changes or clears ('').
        """
        events: list[tuple[str, HomingResult | str | None]] = []
        self.cycle_plan = None
        if self.state == MOVING and self._traj is not None:
            if self.plan is None or self.plan.period != period:
                # a new move, a stop, or a changed time_scale / publish_rate
                self.plan = self._sample_plan(period)
            plan = self.plan
            plan.index += 1
            self._t = float(plan.times[plan.index])
            self.backend.write(MotorCommand(position=plan.position[plan.index],
                                            velocity=plan.velocity[plan.index]))
            self.cycle_plan = plan
        reading = self.backend.read(period)
        fault = reading.fault
        if fault != self.reading.fault:
            events.append(('fault', fault))
        self.reading = reading
        if fault:
            # the drives stopped: a move ends where it is, homing fails
            self._traj, self.plan = None, None
            if self.state == HOMING:
                events.append(('homed', HomingResult(False, f'homing failed: {fault}')))
            self.state = IDLE if self.state in (IDLE, MOVING) else UNHOMED
            return events
        if self.state == MOVING and self.plan is not None and \
                self.plan.index == len(self.plan) - 1:
            self._traj = None
            self.state = IDLE
            events.append(('move_done', None))
        if reading.homing_done and self.state == HOMING:
            events.append(('homed', self._finish_homing(reading)))
        return events

    def _finish_homing(self, reading: MotorState) -> HomingResult:
        d = reading.switch_to_index
        self.switch_to_index = d.copy()
        risky = motor.index_risk(d, self.index_spacing, self.limits.index_margin)
        self.index_risk = bool(np.any(risky))
        text = ', '.join(f'{n} switch-to-index {_deg(x)}'
                         for n, x in zip(JOINT_NAMES, d, strict=True)) \
            if np.all(np.isfinite(d)) else 'switch-to-index not measured by the drives'
        warning = ''
        if self.index_risk:
            which = ', '.join(n for n, r in zip(JOINT_NAMES, risky, strict=True) if r)
            risk = (f'index-slip risk on {which}: the switch triggers within index_margin '
                    f'{_deg(self.limits.index_margin)} of an index pulse, homing may land one '
                    f'index ({_deg(self.index_spacing)}) off; move the switch')
            if self.limits.refuse_index_risk:
                self.slip, self.home_shift = index_slip.no_slip(), np.zeros(2)
                self.state = UNHOMED
                return HomingResult(False, f'{risk} ({text})')
            warning = f'; WARNING {risk}'
        refusal = self._compare_with_record()
        self.slip_refused = refusal is not None
        if refusal:
            self.state = UNHOMED
            return HomingResult(False, f'{refusal} ({text})')
        self.state = IDLE
        return HomingResult(True, f'homed: {text}{self.slip_text()}{warning}')

    def _compare_with_record(self) -> str | None:
        """Slip of the last homing against the record, applied by the policy; a refusal or
        None. 'correct' shifts the believed home so that the joint angles stay true."""
        self.slip = index_slip.index_slip(self.switch_record, self.switch_to_index,
                                          self.index_spacing)
        self.home_shift = np.zeros(2)
        if not self.slip.any:
            return None
        what = index_slip.describe(self.slip, JOINT_NAMES, self.index_spacing)
        if self.slip_policy == names.SLIP_REFUSE:
            return (f'index slip: {what}; homing refused (index_slip_policy refuse): home '
                    'again, or recalibrate')
        self.home_shift = self.slip.shift(self.index_spacing, self.homing_direction)
        return None

    def slip_text(self) -> str:
        """Clause of the homing answer on the record check ('' without a record)."""
        if self.switch_record is None:
            return ''
        if not np.all(self.slip.checked):
            return '; no index-slip check: the drives do not report the switch-to-index distance'
        drift = ', '.join(f'{n} {_deg(x)}' for n, x in zip(JOINT_NAMES, self.slip.drift,
                                                           strict=True))
        if not self.slip.any:
            return f'; no index slip (switch drift {drift})'
        shift = ', '.join(f'{n} {np.degrees(x):+.3f} deg'
                          for n, x in zip(JOINT_NAMES, self.home_shift, strict=True))
        return (f'; index slip corrected: '
                f'{index_slip.describe(self.slip, JOINT_NAMES, self.index_spacing)}, believed '
                f'home shifted by {shift} (switch drift {drift})')

    @property
    def standing_slip(self) -> index_slip.Slip | None:
        """The present homing's slip against the record in force (corrected or refused), None
        without a present homing checked against one: what a record written alone may not
        make the driver forget (``index_slip.record_write``)."""
        homed = self.state in (IDLE, MOVING) or (self.slip_refused and self.reading.homed)
        return self.slip if homed and self.switch_record is not None else None

    def set_switch_record(self, d0: np.ndarray | None) -> str | None:
        """A new calibration record (or none): compare the present homing with it again.

        Returns what changed for the log, or None. Under 'refuse' a slip against the new
        record makes the robot unhomed (motion refused until a homing without slip).
        """
        self.switch_record = None if d0 is None or np.size(d0) == 0 else \
            np.asarray(d0, dtype=float).copy()
        if not (self.state == IDLE or (self.slip_refused and self.reading.homed)):
            self.slip, self.home_shift = index_slip.no_slip(), np.zeros(2)
            return None
        before = self.home_shift.copy()
        refusal = self._compare_with_record()
        if refusal:
            self.state = UNHOMED
            return f'{refusal}: against the new calibration record'
        if self.slip_refused:
            # refused for a slip the new record does not have: the zero index is good
            self.slip_refused, self.state = False, IDLE
            return f'homed: no index slip against the new calibration record{self.slip_text()}'
        if not np.array_equal(before, self.home_shift):
            return f'believed home shift now {self.home_shift.tolist()} rad{self.slip_text()}'
        return None
