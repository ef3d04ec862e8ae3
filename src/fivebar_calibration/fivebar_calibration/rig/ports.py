"""The one interface between the calibration procedure and a robot with its sensor.

Pure Python (no rclpy). ``procedure.Procedure`` talks to the robot only through ``RigPort``:
``ros_rig.RosRig`` implements it over the driver's and interferometer's topics, services and
parameters (docs/CONTRACT.md), ``tests/fake_rig.py`` in-process for tests. Every call blocks
the run's thread; a wait raises ``CancelledError`` as soon as the run's cancel event is set and
``RunError`` (one line) when the rig does not do what was asked in time.

What crosses the seam is plain data: numpy arrays in SI units (rad, m), ``RigInfo`` (what the
rig reports about itself before anything moves), ``sampling.Reading`` (an averaged sensor
reading with the raw samples and stamps it was made of) and ``DiagStatus`` (a
sensor's diagnostics as last seen). The procedure never learns how a rig is reached.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from fivebar_calibration.sweep.sampling import Reading
from fivebar_interfaces_py.contract import names
from fivebar_interfaces_py.model.kinematics import FiveBarParams

# progress states of a run, in order; the last three are final
IDLE, PREPARING, HOMING, ZEROING, SWEEPING = 'idle', 'preparing', 'homing', 'zeroing', 'sweeping'
VERIFY_BEFORE, IDENTIFYING, ADOPTING, VERIFYING = ('verify_before', 'identifying', 'adopting',
                                                   'verifying')
PERSISTING, DONE, FAILED, CANCELLED = 'persisting', 'done', 'failed', 'cancelled'
STATES = (PREPARING, HOMING, ZEROING, SWEEPING, VERIFY_BEFORE, IDENTIFYING, ADOPTING, VERIFYING,
          PERSISTING, DONE)
FINAL = (IDLE, DONE, FAILED, CANCELLED)


class CancelledError(Exception):
    """The run was cancelled (``~/cancel``, Ctrl-C or shutdown)."""


class RunError(Exception):
    """The run cannot go on; the message is the one-line reason."""


class RefusedError(RunError):
    """The run was refused before anything moved (the ``~/start`` answer)."""


def answer_start(run: Any, prepare: Callable[[], None], started: Callable[[], str],
                 log: Callable[[str, str], None], on_prepared: Callable[[Any], None],
                 refused: str = '') -> None:
    """Prepare a run and set its start answer (``run.answer``): refused with the reason (raised
    as RefusedError, prefixed ``refused``), cancelled, or ``started()`` (logged, then
    ``on_prepared(run)``: the node answers the start request)."""
    try:
        prepare()
    except CancelledError:
        run.answer = (False, 'cancelled before the run started')
        raise
    except RunError as exc:
        run.answer = (False, str(exc))
        raise RefusedError(f'{refused}{exc}') from None
    run.answer = (True, started())
    log('info', run.answer[1])
    on_prepared(run)


class BeamBreakError(RunError):
    """The sensor lost its zero: readings on both sides of the break cannot be mixed."""


@dataclass
class RigInfo:
    """What the rig reported before anything moved (SI)."""

    driver: str                          # names for messages and files
    sensor: str
    home: np.ndarray                     # the driver's home_position now (rad)
    lengths: np.ndarray                  # link_lengths (m)
    extended: np.ndarray                 # link_lengths_extended (m), empty when unset
    nominal: FiveBarParams               # the design the sweep is planned with
    model: FiveBarParams                 # the driver's current model (home + lengths)
    mode: str                            # the sensor's measurement mode
    margin: float = 0.1                  # singularity margin (|sin|)
    lower: list | None = None            # joint limits (rad)
    upper: list | None = None
    step: float = 0.0                    # encoder resolution (rad)
    time_scale: float = 1.0              # robot seconds per wall second
    max_velocity: float | None = None    # rad/s
    max_acceleration: float | None = None
    rate: float | None = None            # sensor samples per second
    noise_sigma: list | None = None      # the sensor's stated noise per axis (m)
    publish_rate: float | None = None    # the driver's joint_states rate (Hz)
    robot_id: str = ''                   # the driver's robot_id ('' unknown)
    index_per_revolution: int = 64       # index pulses per revolution of the encoders
    index_margin: float = 0.0            # the driver's index_margin (rad)
    # the driver's calibration record before the run (only the parameters it has:
    # rig_rules.RECORD_PARAMS); its calibration_lease there means it can lease an adoption
    record: dict = field(default_factory=dict)

    @property
    def index_period(self) -> float:
        """Angle between two index pulses (rad)."""
        return 2.0 * math.pi / max(int(self.index_per_revolution), 1)

    @property
    def leases(self) -> bool:
        """Whether the driver takes a lease on adoption (has calibration_lease)."""
        return names.P_CALIBRATION_LEASE in self.record

    def geometry(self) -> dict[str, list[float]]:
        """The driver's geometry parameters as they were (the rollback values)."""
        return {names.P_HOME_POSITION: [float(v) for v in self.home],
                names.P_LINK_LENGTHS: [float(v) for v in self.lengths],
                names.P_LINK_LENGTHS_EXTENDED: [float(v) for v in self.extended]}

    def previous(self) -> dict[str, Any]:
        """What a rollback writes: the geometry and the calibration record as they were, and
        no lease (a rollback carrying the old lease would start one: its expiry would put the
        rejected calibration back)."""
        out: dict[str, Any] = {**self.geometry(), **self.record}
        if self.leases:
            out[names.P_CALIBRATION_LEASE] = 0.0
        return out


@dataclass(frozen=True)
class DiagStatus:
    """A diagnostic_msgs/DiagnosticStatus as plain data: level 0 OK, 1 WARN, 2 ERROR, 3 STALE;
    ``values`` its key-value pairs (the sensor's keys: docs/CONTRACT.md)."""

    name: str
    level: int
    message: str
    values: dict[str, str]
    hardware_id: str = ''


@dataclass(frozen=True)
class SampleSpec:
    """How to take one averaged reading: ``count`` valid samples stamped ``delay`` s or more
    after the call, MAD outlier test ``mad_k``, readings beyond ``max_reading`` (m) dropped,
    ``sample_timeout`` s without a valid sample means the sensor is lost."""

    count: int
    delay: float
    mad_k: float = 5.0
    max_reading: float = math.inf
    sample_timeout: float = 1.0


@dataclass
class Waits:
    """Timeouts of one run (wall seconds) and its cancel event."""

    cancel: threading.Event = field(default_factory=threading.Event)
    discovery: float = 3.0
    service: float = 5.0
    home: float = 120.0
    point: float = 30.0
    sample: float = 1.0


class RigPort(Protocol):
    """The robot and its sensor, as the procedure uses them."""

    def describe(self, waits: Waits) -> RigInfo:
        """Find the rig and read what it reports; RefusedError (one line) when it is not there,
        not free, or not usable."""

    def check_free(self) -> None:
        """RefusedError unless the robot is free: not moving or homing, nobody else commanding
        it."""

    def open(self, waits: Waits) -> None:
        """The run begins: bind the cancel event and timeouts (nothing is commanded yet)."""

    def close(self) -> None:
        """The run ended (whatever happened): give the command channels back."""

    def home(self) -> str:
        """Home the robot; the driver's answer (switch-to-index distances); RunError if
        refused. The first thing a run moves: a port takes its command channels here."""

    def zero(self) -> str | None:
        """Zero the sensor at the current position; the new zero epoch; RunError if refused."""

    def move(self, joints: np.ndarray | None, pose: np.ndarray | None, expected: np.ndarray,
             tol: float, deadline: float, label: str) -> np.ndarray:
        """Command believed joint angles (rad) or a base-frame pose (m, through the driver's
        own model) and wait until the robot rests within ``tol`` of ``expected`` (rad); the
        joint angles it rests at. RunError when refused, silent or late (``deadline``,
        ``time.monotonic()``)."""

    def wait_at_rest(self, target: np.ndarray | None, tol: float, timeout: float,
                     label: str, period: float = 0.0) -> np.ndarray:
        """Wait until the robot rests (at ``target`` within ``tol`` when given; ``period`` >
        0: or at ``target`` shifted by whole multiples of it, rad: the home a driver that
        corrects an index slip believes after homing, ``rig_rules.rest_offset``)."""

    def resting(self, target: np.ndarray, tol: float) -> bool:
        """Whether the robot rests at ``target`` within ``tol`` right now."""

    def sample(self, spec: SampleSpec, deadline: float, label: str) -> Reading:
        """An averaged sensor reading (m) per ``spec``; RunError when the sensor is lost or the
        readings stay stale, BeamBreakError when it lost its zero."""

    def pause(self, seconds: float) -> None:
        """A physical wait (settling), cancellable; never a synchronisation."""

    def check_faults(self, label: str) -> None:
        """BeamBreakError when the sensor lost its zero or was re-zeroed by someone else,
        RunError when the driver's geometry is not what ``expect_geometry`` said, or another
        node started commanding the robot."""

    def confirm_no_break(self) -> None:
        """Wait for sensor diagnostics newer than the last sample, then ``check_faults``: no
        break can slip between the last check and the fit."""

    def expect_geometry(self, geometry: dict[str, list[float]] | None) -> None:
        """From now on the driver must show these geometry values (None: do not check)."""

    def set_geometry(self, values: dict[str, Any]) -> str | None:
        """Set the driver's geometry parameters atomically, with the calibration record and
        lease when given (str, float or list of floats each); the refusal reason, or None."""

    def confirm_calibration(self) -> str | None:
        """Confirm the leased adoption (the driver's ~/confirm_calibration); the refusal
        reason, or None. RunError when the driver does not answer."""

    def switch_to_index(self) -> np.ndarray:
        """The switch-to-index distances (rad, per motor) the driver measured at the last
        homing (its ~/status); NaN where it does not measure them."""

    def switch_to_home_index(self) -> np.ndarray:
        """The same distances to the index ``home_position`` refers to (rad, per motor): the
        driver's ``switch_to_home_index`` (d1 - index_slip * P), ``switch_to_index`` from a
        driver without it. What a calibration made now records (d0)."""

    def read_geometry(self, names_: list[str]) -> dict[str, list[float]]:
        """The driver's values of these geometry parameters now."""

    def wait_geometry_shown(self, geometry: dict[str, list[float]]) -> None:
        """Wait until the driver's status shows ``geometry`` (its own view of what it runs on)."""

    def stop(self) -> None:
        """Stop the robot (brake and hold); never raises, bounded by the service timeout."""

    def wake(self) -> None:
        """Wake any wait now (from another thread: a cancel was requested)."""

    def rejected_messages(self) -> dict[str, int]:
        """Messages dropped so far because they could not be measurements (per source)."""

    def sensor_status(self) -> DiagStatus | None:
        """The sensor's diagnostics as last seen, None before any (for the run's record)."""
