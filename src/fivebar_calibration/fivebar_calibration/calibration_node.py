"""ROS 2 node ``fivebar_calibration``: runs a calibration over the rig's topics and services.

Thin wiring around the pure modules (``sweep_plan``, ``sampling``, ``identification``,
``persist``, ``report``, ``plots``); see docs/CONTRACT.md for the rig's side. What it reads is what
a real rig gives: ``joint_states``, ``measured_position``, the interferometer's ``/diagnostics``,
the driver's ``~/status`` and parameters; never ``sim/``.

* ``~/start`` (std_srvs/Trigger) answers at once: started, or why not (already running; driver or
  interferometer not found; mode mismatch; a planned point unreachable or near a singularity,
  named; another node commanding the driver; output folder not writable). Everything after
  (homing refused, beam break, timeouts, identification, adoption) ends the run with its reason
  on ``~/result``, ``~/progress`` and the log.
* ``~/cancel`` (std_srvs/Trigger): the robot stops (driver ``~/stop``), nothing is adopted (a
  calibration already adopted during verification is rolled back), the node is ready again.
* ``~/progress`` (DiagnosticStatus, latched): state, point, total, eta_s, running, ...; during a
  run at least every ``PROGRESS_HEARTBEAT`` s, so a client can tell a long step (homing,
  identification) from a node that is gone (``calibrate --client`` gives up after
  ``NODE_SILENT`` s without one).
* ``~/result`` (std_msgs/String JSON, latched): the last run's outcome, SI units.

A run, in its own thread (the executor, spinning elsewhere, completes the futures it waits on):
plan and check every point with the nominal model; home the driver; zero the interferometer at
home; per point: command home_position + ΔQ_d (the driver's current home plus the nominal
increments, paper eq. 7) on ``joint_command``, wait for arrival on ``joint_states`` (within
tolerance, velocity 0), settle, average N valid samples stamped after settling, append the CSV
row at once; measure the held-out points through ``target_pose`` with the old parameters;
identify; set the values on the driver with set_parameters_atomically; measure the held-out
points again; persist; publish. Any failure after adoption rolls the driver back, so a run
either ends adopted, verified and persisted, or leaves the driver's parameters as they were.

Beam breaks (the fault matrix, case 1): the run fails with the reason; it never re-zeroes and
continues, because readings after a break cannot be related to those before. A break is seen by
the diagnostics (``beam`` not ok, level ERROR, or ``zero_epoch`` changed) or by samples stopping
for ``sample_timeout``; before identifying, the node waits for a diagnostics message newer than
the last sample, so no break can slip between the last check and the fit.

Other faults end a run the same way, with the reason: the driver's parameters changed by another
client during the run (the joint increments would mix two models), joint states or samples
stopping (a process gone: ``no joint_states from ...`` names the driver, ``no samples from ...``
the interferometer), samples that stay stamped before the point was reached (stale ground
truth). Messages that cannot be measurements (not finite, absurd: a rogue publisher) are dropped
and counted; the counts of the run are in ``~/result`` (``rejected_messages``,
``rejected_samples``) and a warning.
"""

from __future__ import annotations

import gc
import json
import math
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rcl_interfaces.srv import GetParameters, SetParametersAtomically
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from fivebar_calibration import persist, sampling, sweep_plan
from fivebar_calibration import report as report_mod
from fivebar_calibration import settings as cfg
from fivebar_interfaces_py import conversions, kinematics, names, qos
from fivebar_interfaces_py.kinematics import FiveBarParams
from fivebar_interfaces_py.parameters import START_VALUE_ERRORS, start_value_error

IDLE, PREPARING, HOMING, ZEROING, SWEEPING = 'idle', 'preparing', 'homing', 'zeroing', 'sweeping'
VERIFY_BEFORE, IDENTIFYING, ADOPTING, VERIFYING = ('verify_before', 'identifying', 'adopting',
                                                   'verifying')
PERSISTING, DONE, FAILED, CANCELLED = 'persisting', 'done', 'failed', 'cancelled'
FINAL = (IDLE, DONE, FAILED, CANCELLED)

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING,
          list: ParameterType.PARAMETER_DOUBLE_ARRAY}
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20,
                             reliability=ReliabilityPolicy.BEST_EFFORT)
#: Wall time (s) allowed for a diagnostics message newer than the last sample.
DIAGNOSTICS_TIMEOUT = 3.0
#: Largest reading (m) at home right after zeroing (displacement mode) that is still zero.
ZERO_CHECK = 1e-4
#: Shortest interval (s) between ~/progress messages within a state, and between graph checks
#: for another node commanding the driver (both cost the run's thread time at every point).
PROGRESS_PERIOD = 0.05
GRAPH_CHECK_PERIOD = 0.5
#: Period (s) at which a read-only service request (get_parameters) is sent again unanswered.
RESEND_PERIOD = 0.5
#: Longest interval (s) between ~/progress messages while a run goes on.
PROGRESS_HEARTBEAT = 1.0
#: Times a point is sampled again when its reading did not follow the robot.
FOLLOW_RETRIES = 2
#: Velocity (rad/s) below which the driver counts as at rest (its moves end at exactly 0).
REST_VELOCITY = 1e-12
#: Joint states beyond these (rad, rad/s) are not a five-bar's (a rogue publisher): dropped.
MAX_JOINT_ANGLE = 4.0 * math.pi
MAX_JOINT_VELOCITY = 1e3


GEOMETRY_NAMES = (names.P_HOME_POSITION, names.P_LINK_LENGTHS, names.P_LINK_LENGTHS_EXTENDED)


class CancelledError(Exception):
    """The run was cancelled (``~/cancel`` or shutdown)."""


class RunError(Exception):
    """The run cannot go on; the message is the one-line reason."""


class RefusedError(RunError):
    """The run was refused before anything moved (the ``~/start`` answer)."""


class BeamBreakError(RunError):
    """The interferometer lost its zero: readings on both sides cannot be mixed."""


@dataclass
class Rig:
    """What a run learned from the driver and the interferometer before moving."""

    driver: str
    interferometer: str
    home: np.ndarray
    lengths: np.ndarray
    extended: np.ndarray
    nominal: FiveBarParams
    model: FiveBarParams
    margin: float
    lower: list | None
    upper: list | None
    step: float
    time_scale: float
    max_velocity: float | None
    max_acceleration: float | None
    rate: float | None
    noise_sigma: list | None = None
    publish_rate: float | None = None   # the driver's joint_states rate, Hz


@dataclass
class Job:
    """One calibration run."""

    settings: cfg.Settings
    stamp: str
    started: str
    t0: float = field(default_factory=time.monotonic)
    cancel: threading.Event = field(default_factory=threading.Event)
    prepared: threading.Event = field(default_factory=threading.Event)
    prepared_future: Future | None = None
    answer: tuple[bool, str] = (False, 'not prepared')
    state: str = PREPARING
    point: int = 0
    total: int = 0
    eta: float = math.nan
    rig: Rig | None = None
    plan: sweep_plan.SweepPlan | None = None
    out_dir: Path | None = None
    run_dir: Path | None = None
    epoch: str | None = None
    adopted: bool = False
    warnings: list = field(default_factory=list)
    timing: dict = field(default_factory=dict)
    point_times: list = field(default_factory=list)
    rejected: dict = field(default_factory=lambda: {'nonfinite': 0, 'implausible': 0,
                                                    'outliers': 0})
    progress_sent: float = -math.inf
    progress_text: str = ''
    commanders_checked: float = -math.inf
    last_reading: tuple | None = None   # (increments rad, reading m) of the last point
    bad0: dict = field(default_factory=dict)   # rejected message counts when the run began
    geometry: tuple | None = None       # the driver's parameters the run expects (status)
    result: dict = field(default_factory=dict)


def _resolve(namespace: str, name: str) -> str:
    """Fully qualified name of ``name`` relative to ``namespace`` (absolute names as given)."""
    if name.startswith('/'):
        return '/' + name.strip('/')
    ns = namespace.rstrip('/')
    return f'{ns}/{name.strip("/")}'


def _private(fqn: str, name: str) -> str:
    """A node's private name (``~/x``) as seen from another node: ``<fqn>/x``."""
    return f'{fqn}/{name[2:]}' if name.startswith('~/') else _resolve(_parent(fqn), name)


def _parent(fqn: str) -> str:
    return fqn.rsplit('/', 1)[0] or '/'


def _topic(ns: str, name: str) -> str:
    return _resolve(ns, name)


def _floats(v: Any) -> list[float]:
    return [float(x) for x in v] if v is not None else []


def _status_geometry(values: dict[str, str]) -> tuple | None:
    """(home, lengths, extended) as the driver's ~/status shows them, or None if it does not."""
    try:
        return tuple([float(x) for x in values[n].split(',') if x.strip()]
                     for n in GEOMETRY_NAMES)
    except (KeyError, ValueError):
        return None


class CalibrationNode(Node):
    """The calibration node; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(names.CALIBRATION_NODE, **kwargs)
        self._group = ReentrantCallbackGroup()
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._internal = threading.local()
        self._declare()
        self.settings = cfg.Settings.from_params(self._param_values())
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        ns = self.get_namespace()
        self.driver = _resolve(ns, self.settings.driver_node)
        self.interferometer = _resolve(ns, self.settings.interferometer_node)
        dns, ins = _parent(self.driver), _parent(self.interferometer)
        self._joint_command_topic = _topic(dns, names.JOINT_COMMAND)
        self._target_pose_topic = _topic(dns, names.TARGET_POSE)

        # latest rig data, guarded by self._lock (notify self._cond on every change)
        self._js_q = self._js_v = None
        self._js_seq = 0
        self._js_time = -math.inf
        self._joint_waiters = 0
        self._bad = {'joint_states': 0, 'measured_position': 0}
        self._window: sampling.SampleWindow | None = None
        self._meas_time = -math.inf
        self._meas_count = 0
        self._diag: tuple[int, dict, float, int] | None = None   # level, values, time, seq
        self._diag_seq = 0
        self._status: tuple[int, str, dict] | None = None
        self._status_seq = 0
        self._status_geometry: tuple | None = None   # (home, lengths, extended) in ~/status
        self._meas_window_time = -math.inf   # last sample the open window took (wall)
        self._job: Job | None = None
        self._last_job: Job | None = None
        self._thread: threading.Thread | None = None
        self._pub_cmd = self._pub_pose = None

        g = self._group
        self.create_subscription(JointState, _topic(dns, names.JOINT_STATES), self._on_joints,
                                 qos.LATEST_STATE, callback_group=g)
        self.create_subscription(PointStamped, _topic(ins, names.MEASURED_POSITION),
                                 self._on_sample, qos.SENSOR, callback_group=g)
        self.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self._on_diagnostics,
                                 DIAGNOSTICS_QOS, callback_group=g)
        self.create_subscription(DiagnosticStatus, _private(self.driver, names.DRIVER_STATUS),
                                 self._on_status, qos.LATCHED, callback_group=g)
        self._cl_home = self.create_client(Trigger, _private(self.driver, names.HOME),
                                           callback_group=g)
        self._cl_stop = self.create_client(Trigger, _private(self.driver, names.STOP),
                                           callback_group=g)
        self._cl_zero = self.create_client(Trigger, _private(self.interferometer, names.ZERO),
                                           callback_group=g)
        self._cl_dget = self.create_client(GetParameters, f'{self.driver}/get_parameters',
                                           callback_group=g)
        self._cl_dset = self.create_client(SetParametersAtomically,
                                           f'{self.driver}/set_parameters_atomically',
                                           callback_group=g)
        self._cl_iget = self.create_client(GetParameters,
                                           f'{self.interferometer}/get_parameters',
                                           callback_group=g)
        self._pub_progress = self.create_publisher(DiagnosticStatus, names.CAL_PROGRESS,
                                                   qos.LATCHED)
        self._pub_result = self.create_publisher(String, names.CAL_RESULT, qos.LATCHED)
        self.create_service(Trigger, names.CAL_START, self._on_start, callback_group=g)
        self.create_service(Trigger, names.CAL_CANCEL, self._on_cancel, callback_group=g)
        self.create_timer(PROGRESS_HEARTBEAT, self._heartbeat, callback_group=g)
        # loaded now (a second or more), so that the first ~/start answers at once
        _identify_function()
        self._publish_progress(None, IDLE, 'ready')
        self.get_logger().info(
            f'ready: driver {self.driver}, interferometer {self.interferometer}; call '
            f'{self.get_fully_qualified_name()}/start')

    # -- parameters ----------------------------------------------------------------------------
    def _declare(self) -> None:
        """Declare every parameter; ValueError (one line) for a start value of the wrong type,
        out of range or refused by its check."""
        for name, spec in cfg.PARAMETERS.items():
            try:
                self._declare_one(name, spec)
            except START_VALUE_ERRORS as exc:
                raise ValueError(start_value_error(name, exc)) from None
            reason = cfg.check(name, self._value(name))
            if reason:
                raise ValueError(f'bad start value: {reason}')

    def _declare_one(self, name: str, spec: cfg.Spec) -> None:
        desc = ParameterDescriptor(description=cfg.description(spec),
                                   read_only=spec.read_only,
                                   type=_TYPES[type(spec.default)])
        if isinstance(spec.default, float) and spec.lo is not None:
            desc.floating_point_range = [FloatingPointRange(
                from_value=float(spec.lo), to_value=float(spec.hi), step=0.0)]
        elif isinstance(spec.default, int) and not isinstance(spec.default, bool) \
                and spec.lo is not None:
            desc.integer_range = [IntegerRange(from_value=int(spec.lo),
                                               to_value=int(spec.hi), step=1)]
        if isinstance(spec.default, list):
            # an empty list has no type of its own in rclpy: declare the type, then the value
            self.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY, desc)
            if self.get_parameter_or(name).type_ == Parameter.Type.NOT_SET:
                self._internal.ok = True
                try:
                    self.set_parameters([Parameter(name, Parameter.Type.DOUBLE_ARRAY,
                                                   [float(v) for v in spec.default])])
                finally:
                    self._internal.ok = False
        else:
            self.declare_parameter(name, spec.default, desc)

    def _value(self, name: str) -> Any:
        v = self.get_parameter(name).value
        return [float(x) for x in v] if isinstance(v, (list, tuple)) or hasattr(v, 'tolist') \
            else v

    def _param_values(self) -> dict[str, Any]:
        return {n: self._value(n) for n in cfg.PARAMETERS}

    def _check_parameters(self, parameters: Sequence[Parameter]) -> SetParametersResult:
        """On-set: validate only; unknown names pass through."""
        for p in parameters:
            spec = cfg.PARAMETERS.get(p.name)
            if spec is None:
                continue
            if spec.output and not getattr(self._internal, 'ok', False):
                return SetParametersResult(
                    successful=False,
                    reason=f'{p.name} is an output of the calibration and cannot be set')
            value = list(p.value) if isinstance(p.value, (list, tuple)) or \
                hasattr(p.value, 'tolist') else p.value
            reason = cfg.check(p.name, value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: Sequence[Parameter]) -> None:
        """Post-set: the next run uses the new settings (a running one keeps its snapshot)."""
        if any(p.name in cfg.PARAMETERS for p in parameters):
            self.settings = cfg.Settings.from_params(self._param_values())

    def _set_outputs(self, home: Sequence[float], lengths: Sequence[float],
                     extended: Sequence[float]) -> None:
        self._internal.ok = True
        try:
            self.set_parameters([
                Parameter(names.P_CAL_ID_HOME, Parameter.Type.DOUBLE_ARRAY, _floats(home)),
                Parameter(names.P_CAL_ID_LENGTHS, Parameter.Type.DOUBLE_ARRAY, _floats(lengths)),
                Parameter(names.P_CAL_ID_LENGTHS_EXT, Parameter.Type.DOUBLE_ARRAY,
                          _floats(extended)),
            ])
        finally:
            self._internal.ok = False

    # -- rig data ------------------------------------------------------------------------------
    def _on_joints(self, msg: JointState) -> None:
        try:
            q = conversions.joint_positions(msg)
            v = conversions.joint_velocities(msg)
            if np.max(np.abs(q)) > MAX_JOINT_ANGLE or np.max(np.abs(v)) > MAX_JOINT_VELOCITY:
                raise ValueError('implausible joint state')
        except ValueError:
            with self._cond:
                self._bad['joint_states'] += 1
            return
        with self._cond:
            self._js_q, self._js_v = q, v
            self._js_seq += 1
            self._js_time = time.monotonic()
            if self._joint_waiters:
                self._cond.notify_all()

    def _on_sample(self, msg: PointStamped) -> None:
        stamp = conversions.stamp_to_sec(msg.header.stamp)
        try:
            xy = conversions.point_xy(msg)
        except ValueError:
            xy = None
        with self._cond:
            self._meas_time = time.monotonic()
            self._meas_count += 1
            if xy is None:
                self._bad['measured_position'] += 1
            if self._window is not None:
                if self._window.offer(stamp, xy):
                    self._meas_window_time = self._meas_time
                self._cond.notify_all()

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == self.interferometer:
                level = status.level[0] if isinstance(status.level, (bytes, bytearray)) \
                    else int(status.level)
                with self._cond:
                    self._diag_seq += 1
                    self._diag = (level, conversions.diagnostic_values(status), time.monotonic(),
                                  self._diag_seq)
                    self._cond.notify_all()

    def _on_status(self, msg: DiagnosticStatus) -> None:
        level = msg.level[0] if isinstance(msg.level, (bytes, bytearray)) else int(msg.level)
        values = conversions.diagnostic_values(msg)
        geometry = _status_geometry(values)
        with self._cond:
            self._status_seq += 1
            self._status = (level, msg.message, values)
            self._status_geometry = geometry
            self._cond.notify_all()

    # -- services ------------------------------------------------------------------------------
    def _begin(self) -> tuple[Job | None, str]:
        """Start a run's thread unless one runs; (job, '') or (None, why not)."""
        with self._cond:
            job = self._job
            if job is not None:
                return None, f'already running: {job.state}, point {job.point} of {job.total}'
            job = Job(self.settings, persist.utc_stamp(), persist.iso_now(),
                      bad0=dict(self._bad))
            # completed by the worker once the checks before motion are done
            job.prepared_future = Future(executor=self.executor)
            job.prepared_future.add_done_callback(_no_op)  # wakes the executor when done
            self._job = job
        self._thread = threading.Thread(target=self._run, args=(job,), daemon=True,
                                        name='fivebar-calibration')
        self._thread.start()
        return job, ''

    async def _on_start(self, request: Trigger.Request,
                        response: Trigger.Response) -> Trigger.Response:
        """Answer once the checks before motion are done (milliseconds normally; bounded by
        the discovery and service timeouts): started, or why not. The worker thread makes the
        service calls; this callback only awaits its verdict, so the executor keeps running."""
        job, reason = self._begin()
        if job is None:
            self.get_logger().warning(f'start refused: {reason}')
            response.success, response.message = False, reason
            return response
        response.success, response.message = await job.prepared_future
        return response

    def _mark_prepared(self, job: Job) -> None:
        job.prepared.set()
        if job.prepared_future is not None and not job.prepared_future.done():
            job.prepared_future.set_result(job.answer)

    def _on_cancel(self, request: Trigger.Request,
                   response: Trigger.Response) -> Trigger.Response:
        with self._cond:
            job = self._job
            if job is None:
                response.success = False
                response.message = 'no calibration is running'
                return response
            job.cancel.set()
            self._cond.notify_all()
        response.success = True
        response.message = f'cancelling: {job.state}, point {job.point} of {job.total}'
        self.get_logger().info(response.message)
        return response

    # -- waiting -------------------------------------------------------------------------------
    def _wait(self, job: Job, predicate: Callable[[], Any], timeout: float,
              what: str | Callable[[], str], joints: bool = True) -> Any:
        """predicate()'s first truthy value (called under the lock); RunError on timeout.

        ``joints``: wake at every joint state (1 kHz); off while sampling, where waking the
        run's thread for nothing costs the executor's thread the GIL.
        """
        deadline = time.monotonic() + timeout
        with self._cond:
            self._joint_waiters += joints
            try:
                while True:
                    if job.cancel.is_set():
                        raise CancelledError()
                    value = predicate()
                    if value is not None and value is not False:
                        return value
                    left = deadline - time.monotonic()
                    if left <= 0:
                        text = what() if callable(what) else what
                        raise RunError(f'timed out after {timeout:g} s waiting for {text}')
                    self._cond.wait(min(left, 0.1))
            finally:
                self._joint_waiters -= joints

    def _call(self, job: Job, client, request, timeout: float, what: str,
              resend: float = 0.0):
        """Call a service from the worker thread; RunError when absent or silent.

        ``resend`` (s, idempotent requests only): send the request again while no answer came.
        A server restarted a moment ago (its process killed) can still count as available
        through the dead one, which DDS forgets only when its lease runs out: a request sent
        before the new server was matched reaches nobody who answers.
        """
        self._wait(job, client.service_is_ready, timeout, f'{what} ({client.srv_name})')

        def wake(_future) -> None:
            with self._cond:
                self._cond.notify_all()

        futures: list = []
        deadline = time.monotonic() + timeout
        try:
            while True:
                future = client.call_async(request)
                future.add_done_callback(wake)
                futures.append(future)
                left = deadline - time.monotonic()
                step = min(resend, left) if resend > 0 else left
                try:
                    done = self._wait(job, lambda: next((f for f in futures if f.done()), None),
                                      max(step, 0.0), f'an answer from {client.srv_name}')
                    break
                except RunError:
                    if time.monotonic() >= deadline:
                        raise RunError(f'timed out after {timeout:g} s waiting for an answer '
                                       f'from {client.srv_name}') from None
        finally:
            for f in futures:
                if not f.done():
                    f.cancel()
        result = done.result()
        if result is None:
            raise RunError(f'no answer from {client.srv_name}')
        return result

    def _get_params(self, job: Job, client, names_: Sequence[str], timeout: float,
                    what: str) -> dict[str, Any]:
        res = self._call(job, client, GetParameters.Request(names=list(names_)), timeout, what,
                         resend=RESEND_PERIOD)
        out = {}
        for n, v in zip(names_, res.values, strict=False):
            if v.type != ParameterType.PARAMETER_NOT_SET:
                value = parameter_value_to_python(v)
                out[n] = list(value) if isinstance(value, (list, tuple)) or \
                    hasattr(value, 'tolist') else value
        return out

    def _set_driver(self, job: Job, values: dict[str, list[float]], timeout: float) -> str | None:
        """set_parameters_atomically on the driver; the refusal reason, or None when adopted."""
        msgs = [Parameter(n, Parameter.Type.DOUBLE_ARRAY, _floats(v)).to_parameter_msg()
                for n, v in values.items()]
        res = self._call(job, self._cl_dset, SetParametersAtomically.Request(parameters=msgs),
                         timeout, f'the parameter service of {self.driver}')
        return None if res.result.successful else (res.result.reason or 'refused, no reason')

    # -- progress ------------------------------------------------------------------------------
    def _publish_progress(self, job: Job | None, state: str, message: str = '',
                          throttle: bool = False, heartbeat: bool = False) -> None:
        """Publish ~/progress; ``throttle``: at most every PROGRESS_PERIOD within a state;
        ``heartbeat``: the same again from the heartbeat timer, which never sets the state (the
        run's thread may be changing it)."""
        now = time.monotonic()
        if throttle and job is not None and job.state == state and \
                now - job.progress_sent < PROGRESS_PERIOD:
            return
        if job is not None:
            job.progress_sent = now
            job.progress_text = message
        values: dict[str, Any] = {names.CAL_KEY_STATE: state,
                                  names.CAL_KEY_RUNNING: 'false' if state in FINAL else 'true'}
        if job is not None:
            if not heartbeat:
                job.state = state
            values.update({names.CAL_KEY_POINT: job.point, names.CAL_KEY_TOTAL: job.total,
                           names.CAL_KEY_ETA: round(job.eta, 3) if math.isfinite(job.eta)
                           else 'nan',
                           'started': job.started, 'run': job.stamp,
                           'rejected_samples': sum(job.rejected.values()),
                           'output': str(job.run_dir or '')})
        else:
            values.update({names.CAL_KEY_POINT: 0, names.CAL_KEY_TOTAL: 0,
                           names.CAL_KEY_ETA: 0.0})
        level = DiagnosticStatus.ERROR if state == FAILED else DiagnosticStatus.WARN \
            if state == CANCELLED else DiagnosticStatus.OK
        self._pub_progress.publish(conversions.diagnostic_status(
            self.get_fully_qualified_name(), level, message or state, values, 'fivebar'))

    def _heartbeat(self) -> None:
        """~/progress again while a run is quiet (homing, identifying): the node is alive."""
        with self._cond:
            job = self._job
            if job is None or job.state in FINAL or \
                    time.monotonic() - job.progress_sent < PROGRESS_HEARTBEAT:
                return
            self._publish_progress(job, job.state, job.progress_text, heartbeat=True)

    def _eta(self, job: Job) -> None:
        done = len(job.point_times)
        left = job.total - job.point
        if done:
            job.eta = left * float(np.mean(job.point_times[-20:]))
        elif job.timing.get('budget_per_point'):
            job.eta = left * job.timing['budget_per_point']

    # -- the run -------------------------------------------------------------------------------
    def _run(self, job: Job) -> None:
        log = self.get_logger()
        try:
            try:
                self._publish_progress(job, PREPARING, 'checking the rig and the plan')
                self._prepare(job)
            except RefusedError as exc:
                job.answer = (False, str(exc))
                raise
            except CancelledError:
                job.answer = (False, 'cancelled before the run started')
                raise
            except RunError as exc:
                job.answer = (False, str(exc))
                raise RefusedError(str(exc)) from None
            n_verify = job.plan.verify_points.shape[0] if job.settings.adopt else 0
            job.answer = (True, f'started run {job.stamp}: {job.plan.size} points '
                                f'({job.plan.description}), {n_verify} held-out points; '
                                f'output {job.run_dir}')
            self._mark_prepared(job)
            log.info(job.answer[1])
            self._execute(job)
            self._finish(job, DONE, job.result.get('message', 'calibrated'))
        except CancelledError:
            self._abort(job, CANCELLED, f'cancelled by request during {job.state}, after '
                                        f'{job.point} of {job.total} points; nothing adopted')
        except RefusedError as exc:
            self._abort(job, FAILED, f'refused: {exc}', moved=False)
        except RunError as exc:
            self._abort(job, FAILED, str(exc))
        except Exception as exc:  # a bug must not leave the node stuck in 'running'
            log.debug(traceback.format_exc())
            self._abort(job, FAILED, f'internal error: {type(exc).__name__}: {exc}')

    def _prepare(self, job: Job) -> None:
        s = job.settings
        t = s.service_timeout
        for client, what in ((self._cl_home, f'the driver {self.driver}'),
                             (self._cl_dget, f'the driver {self.driver}'),
                             (self._cl_zero, f'the interferometer {self.interferometer}'),
                             (self._cl_iget, f'the interferometer {self.interferometer}')):
            try:
                self._wait(job, client.service_is_ready, s.discovery_timeout, what)
            except RunError:
                raise RefusedError(f'{what} not found (no {client.srv_name} service within '
                                   f'{s.discovery_timeout:g} s)') from None
        # first of all: the driver must be free (and again below, after the slow part)
        self._check_free()
        dn = [names.P_HOME_POSITION, names.P_LINK_LENGTHS, names.P_LINK_LENGTHS_EXTENDED,
              names.P_NOMINAL_HOME, names.P_NOMINAL_LENGTHS, names.P_JOINT_LOWER,
              names.P_JOINT_UPPER, names.P_SINGULARITY_MARGIN, names.P_COUNTS_PER_REV,
              names.P_TIME_SCALE, names.P_MAX_VELOCITY, names.P_MAX_ACCELERATION,
              names.P_PUBLISH_RATE]
        d = self._get_params(job, self._cl_dget, dn, t, f'the driver {self.driver}')
        if names.P_HOME_POSITION not in d or names.P_LINK_LENGTHS not in d:
            raise RefusedError(f'the driver {self.driver} has no {names.P_HOME_POSITION} / '
                               f'{names.P_LINK_LENGTHS} parameters')
        i = self._get_params(job, self._cl_iget, [names.P_MODE, names.P_RATE], t,
                             f'the interferometer {self.interferometer}')
        mode = i.get(names.P_MODE)
        if mode != s.mode:
            raise RefusedError(f'mode is {s.mode} but the interferometer {self.interferometer} '
                               f'measures in {mode} mode; set {names.P_CAL_MODE} to match')
        nominal = FiveBarParams.from_lengths(
            d.get(names.P_NOMINAL_HOME, kinematics.NOMINAL.home),
            d.get(names.P_NOMINAL_LENGTHS, kinematics.NOMINAL.link_lengths))
        home = np.array(d[names.P_HOME_POSITION], dtype=float)
        lengths = np.array(d[names.P_LINK_LENGTHS], dtype=float)
        ext = np.array(d.get(names.P_LINK_LENGTHS_EXTENDED, []), dtype=float)
        if ext.size == 5:
            model = FiveBarParams(home[0], home[1], *ext)
        else:
            model = FiveBarParams.from_lengths(home, lengths)
        cpr = d.get(names.P_COUNTS_PER_REV)
        with self._cond:
            diag = self._diag
        rig = Rig(self.driver, self.interferometer, home, lengths, ext, nominal, model,
                  max(s.singularity_margin, float(d.get(names.P_SINGULARITY_MARGIN, 0.0))),
                  d.get(names.P_JOINT_LOWER), d.get(names.P_JOINT_UPPER),
                  2.0 * math.pi / cpr if cpr else 0.0, float(d.get(names.P_TIME_SCALE, 1.0)),
                  d.get(names.P_MAX_VELOCITY), d.get(names.P_MAX_ACCELERATION),
                  i.get(names.P_RATE), publish_rate=d.get(names.P_PUBLISH_RATE))
        if diag is not None and 'noise_sigma' in diag[1]:
            try:
                rig.noise_sigma = [float(x) for x in diag[1]['noise_sigma'].split(',')]
            except ValueError:
                pass
        job.rig = rig
        job.geometry = (_floats(home), _floats(lengths), _floats(ext))
        try:
            plan = sweep_plan.make_plan(s.plan_spec(), nominal, rig.margin, home, rig.lower,
                                        rig.upper, _optimal_selector(s.mode, s.param_set))
        except sweep_plan.PlanError as exc:
            raise RefusedError(str(exc)) from None
        job.plan = plan
        job.total = plan.size + (2 * plan.verify_points.shape[0] if s.adopt else 0)
        self._check_free()
        try:
            job.out_dir = persist.output_dir(s.output_dir, self.get_namespace())
            job.run_dir = persist.run_dir(job.out_dir, job.stamp)
        except OSError as exc:
            raise RefusedError(f'cannot write to the output folder {job.out_dir}: '
                               f'{exc.strerror or exc}') from None
        if rig.max_velocity and rig.max_acceleration:
            path = np.vstack([home, plan.joint_targets(home)])
            dwell = s.samples_per_point / rig.rate if rig.rate else 0.0
            budget = sweep_plan.physical_budget(path, rig.max_velocity, rig.max_acceleration,
                                                s.settle_time, 0.0)
            job.timing['budget_per_point'] = (budget['total'] / rig.time_scale + dwell) \
                / max(plan.size, 1)
        self._eta(job)
        # created here and destroyed at the end of the run, from this thread while the
        # executor spins: without event handlers (see qos.NO_EVENTS_PUB)
        self._pub_cmd = self.create_publisher(JointState, self._joint_command_topic,
                                              qos.COMMAND, event_callbacks=qos.NO_EVENTS_PUB)
        self._pub_pose = self.create_publisher(PoseStamped, self._target_pose_topic,
                                               qos.COMMAND, event_callbacks=qos.NO_EVENTS_PUB)

    def _check_free(self) -> None:
        """RefusedError unless the driver is free: not moving or homing, nobody else
        commanding it."""
        with self._cond:
            status = self._status
        if status is not None and status[2].get('state') in ('moving', 'homing'):
            raise RefusedError(f'the driver {self.driver} is busy ({status[2]["state"]}): another '
                               'client is using it')
        others = self._other_commanders()
        if others:
            raise RefusedError(f'another node ({", ".join(others)}) is commanding '
                               f'{self._joint_command_topic}; calibrations of one driver never '
                               'interleave')

    def _other_commanders(self) -> list[str]:
        me = self.get_fully_qualified_name()
        out = []
        for info in self.get_publishers_info_by_topic(self._joint_command_topic):
            fqn = _resolve(info.node_namespace or '/', info.node_name)
            if fqn != me:
                out.append(fqn)
        return out

    def _execute(self, job: Job) -> None:
        s, rig, plan = job.settings, job.rig, job.plan
        t_start = time.monotonic()
        # home
        self._publish_progress(job, HOMING, f'homing {self.driver}')
        res = self._call(job, self._cl_home, Trigger.Request(), s.home_timeout,
                         f'homing of {self.driver}')
        if not res.success:
            raise RunError(f'driver refused homing: {res.message}')
        job.result['homing'] = res.message
        if 'WARNING' in res.message or 'risk' in res.message:
            job.warnings.append(f'homing: {res.message}')
        tol = self._tolerance(s, rig)

        def at_home():
            self._check_geometry(job, 'homing')   # else a changed home never looks like home
            return self._at_rest(rig.home, tol)

        self._wait(job, at_home, s.point_timeout, 'the driver at rest at home after homing')
        job.timing['homing_s'] = time.monotonic() - t_start
        # zero the interferometer at home (also clears an earlier beam interruption), once it
        # has settled and the measurement chain has caught up with the robot at rest
        self._publish_progress(job, ZEROING, f'zeroing {self.interferometer} at home')
        self._pause(job, self._settle_wall(s, rig))
        with self._cond:
            seq0 = self._diag_seq
        res = self._call(job, self._cl_zero, Trigger.Request(), s.service_timeout,
                         f'zeroing of {self.interferometer}')
        if not res.success:
            raise RunError(f'interferometer refused zeroing: {res.message}')
        diag = self._wait(job, lambda: self._diag if self._diag and self._diag[3] > seq0 and
                          self._diag[1].get('beam') == 'ok' else None, DIAGNOSTICS_TIMEOUT,
                          f'diagnostics of {self.interferometer} after zeroing')
        job.epoch = diag[1].get('zero_epoch')
        job.result['zeroing'] = res.message
        if s.mode == 'displacement':
            # at home right after zeroing the reading must be 0: else the zero is elsewhere
            check = self._sample(job, 'home after zeroing', s.sensor_latency,
                                 max(3, s.samples_per_point // 5),
                                 time.monotonic() + s.point_timeout)
            off = float(np.hypot(*check.mean))
            if off > ZERO_CHECK:
                raise RunError(f'the interferometer reads {off * 1e3:.3f} mm at home right after '
                               'zeroing: it was zeroed away from home (sensor lagging behind '
                               'the robot? raise sensor_latency)')
            # the first step is checked against home
            job.last_reading = (np.zeros(2), check.mean.copy())

        # the sweep: every row on disk as soon as it is measured
        from fivebar_calibration.sweep_csv import SweepWriter, make_meta
        csv_path = job.run_dir / persist.SWEEP_FILE
        # zero_dq 0, 0: the beams were zeroed at the home index
        meta = make_meta(s.mode, rig.nominal, (0.0, 0.0), rig.noise_sigma or None,
                         created=job.started, rig=f'{rig.driver} {rig.interferometer}',
                         plan=job.plan.description)
        job.result['files'] = {'sweep_csv': str(csv_path)}
        writer = SweepWriter(csv_path, meta)
        # rows are appended (flushed, fsynced) by a thread of their own as soon as measured
        rows_out = persist.BackgroundAppender(writer.append)
        t_sweep = time.monotonic()
        targets = plan.joint_targets(rig.home)
        rows = []
        try:
            for k in range(plan.size):
                self._publish_progress(job, SWEEPING, f'point {k + 1} of {plan.size}',
                                       throttle=True)
                q_cmd = targets[k]
                q, reading = self._measure(
                    job, f'point {k}', lambda q_cmd=q_cmd: self._pub_cmd.publish(
                        conversions.joint_state(self.get_clock().now().to_msg(), q_cmd)),
                    q_cmd, rig, rig.model)
                dq = q - rig.home
                try:
                    rows_out.put(k, plan.points[k], dq, reading.mean, reading.std, reading.n)
                except (OSError, ValueError) as exc:
                    raise RunError(f'cannot write the sweep file {csv_path}: {exc}') from None
                rows.append((q, reading))
                self._count_point(job)
        finally:
            try:
                rows_out.close()   # every row measured is on disk before anything goes on
            except (OSError, ValueError) as exc:
                raise RunError(f'cannot write the sweep file {csv_path}: {exc}') from None
            finally:
                writer.close()
        job.timing['sweep_s'] = time.monotonic() - t_sweep
        job.timing['rows'] = len(rows)
        std = np.array([r[1].std for r in rows]).reshape(-1, 2)
        job.result['_rows_std'] = np.sqrt(np.mean(std ** 2, axis=0)).tolist() if len(rows) \
            else None
        verify = plan.verify_points if s.adopt else np.zeros((0, 2))

        # held-out points with the driver's current (old) parameters, same zero
        before = []
        if verify.shape[0]:
            self._publish_progress(job, VERIFY_BEFORE, 'held-out points, old parameters')
        t_vb = time.monotonic()
        for k, p in enumerate(verify):
            before.append(self._measure_pose(job, k, p, rig.model, rig))
            self._count_point(job)
        job.timing['verify_before_s'] = time.monotonic() - t_vb
        self._check_no_break(job)

        # identify from the file, as the offline tool would
        self._publish_progress(job, IDENTIFYING, f'identifying ({s.method}, {s.param_set})')
        t_id = time.monotonic()
        rep, sweep = self._identify(job, csv_path)
        job.timing['identify_s'] = time.monotonic() - t_id
        params = rep.params
        home_id = _floats(rep.home_position)
        lengths_id = _floats(rep.link_lengths)
        ext_id = _floats(rep.link_lengths_extended) if rep.link_lengths_extended is not None \
            else []
        self._set_outputs(home_id, lengths_id, ext_id)
        job.result.update(self._identification_result(job, rep, sweep))

        # adopt, atomically
        values = {names.P_HOME_POSITION: home_id, names.P_LINK_LENGTHS: lengths_id,
                  names.P_LINK_LENGTHS_EXTENDED: ext_id}
        if s.adopt:
            self._publish_progress(job, ADOPTING, f'setting the calibration on {self.driver}')
            self._wait(job, lambda: self._at_rest(None, tol), s.point_timeout,
                       'the driver at rest before adoption')
            with self._cond:
                self._check_faults(job, 'adoption')
            job.geometry = None   # the status changes with the write
            reason = self._set_driver(job, values, s.service_timeout)
            if reason:
                raise RunError(f'driver refused the calibration: {reason}')
            job.adopted = True
            got = self._get_params(job, self._cl_dget, list(values), s.service_timeout,
                                   f'the driver {self.driver}')
            for n, v in values.items():
                if not np.allclose(got.get(n, []), v, rtol=0.0, atol=1e-15) or \
                        len(got.get(n, [])) != len(v):
                    raise RunError(f'the driver reports {n} = {got.get(n)} after adopting {v}')
            # from now on the driver's status must show the adopted values
            job.geometry = (_floats(got[names.P_HOME_POSITION]),
                            _floats(got[names.P_LINK_LENGTHS]),
                            _floats(got.get(names.P_LINK_LENGTHS_EXTENDED, [])))
            self._wait(job, lambda: self._status_geometry is None or
                       self._status_geometry == job.geometry, s.service_timeout,
                       f'the status of {self.driver} to show the adopted parameters')
            self.get_logger().info(f'adopted by {self.driver}: ' + ', '.join(
                f'{n} = {v}' for n, v in values.items() if v))

        # verification with the adopted parameters
        ver: dict[str, Any] = {}
        if verify.shape[0]:
            self._publish_progress(job, VERIFYING, 'held-out points, new parameters')
            t_va = time.monotonic()
            after = []
            for k, p in enumerate(verify):
                after.append(self._measure_pose(job, k, p, params, rig))
                self._count_point(job)
            job.timing['verify_after_s'] = time.monotonic() - t_va
            self._check_no_break(job)
            ver = self._verification(job, verify, before, after, rig.model, params, rep)
        elif plan.verify_points.shape[0]:
            ver = {'skipped': 'adopt is false: the driver still has its old parameters'}
        elif s.verify:
            ver = {'skipped': 'no held-out points (plan "list" without verify_list)'}
        job.result['verification'] = ver

        after_mean = (job.result.get('sweep_errors') or {}).get('after', {}).get('mean')
        job.result['message'] = (
            f'calibrated: home {home_id[0]:.6f}, {home_id[1]:.6f} rad; sweep mean error '
            f'{(after_mean or math.nan) * 1e3:.4f} mm'
            + (f'; held-out mean {ver["after"]["mean"] * 1e3:.4f} mm' if ver.get('after')
               else '') + ('; adopted' if job.adopted else '; not adopted (adopt false)'))

        # persist (only now: a run that fails never writes calibration.yaml)
        self._publish_progress(job, PERSISTING, f'writing {job.out_dir}')
        self._note_rejections(job)
        t_p = time.monotonic()
        try:
            self._persist(job, values, sweep, rep)
        except OSError as exc:
            raise RunError(f'cannot write the calibration files to {job.out_dir}: '
                           f'{exc.strerror or exc}') from None
        job.timing['persist_s'] = time.monotonic() - t_p
        job.timing['total_s'] = time.monotonic() - job.t0

    def _pause(self, job: Job, seconds: float) -> None:
        """A physical wait (settling), cancellable; not a synchronisation."""
        end = time.monotonic() + seconds
        self._wait(job, lambda: time.monotonic() >= end, seconds + 1.0, 'settling')

    def _tolerance(self, s: cfg.Settings, rig: Rig) -> float:
        return max(s.arrival_tolerance, 1.5 * rig.step)

    def _at_rest(self, target: np.ndarray | None, tol: float) -> np.ndarray | None:
        """The joint position when the robot rests (at ``target`` within tol), else None."""
        if self._js_q is None or np.max(np.abs(self._js_v)) > REST_VELOCITY:
            return None
        if target is not None and np.max(np.abs(self._js_q - target)) > tol:
            return None
        return self._js_q.copy()

    def _count_point(self, job: Job) -> None:
        job.point += 1
        self._eta(job)

    def _check_faults(self, job: Job, label: str) -> None:
        """Raise when the interferometer lost its zero or the driver's parameters changed."""
        self._check_geometry(job, label)
        diag = self._diag
        if diag is not None:
            level, values = diag[0], diag[1]
            if values.get('beam', 'ok') != 'ok' or level == DiagnosticStatus.ERROR:
                raise BeamBreakError(f'interferometer beam interrupted at {label} '
                                     f'({values.get("beam", "error")}): readings after a break '
                                     'cannot be related to those before; calibration stopped')
            if job.epoch is not None and values.get('zero_epoch') != job.epoch:
                raise BeamBreakError(f'interferometer re-zeroed during the sweep at {label} '
                                     f'(zero_epoch {job.epoch} -> {values.get("zero_epoch")}): '
                                     'readings would mix two zeros; calibration stopped')

    def _check_geometry(self, job: Job, label: str) -> None:
        """RunError when the driver's status shows other parameters than the run expects."""
        got = self._status_geometry
        if job.geometry is not None and got is not None and got != job.geometry:
            changed = ', '.join(f'{n} = {b}' for n, a, b in zip(GEOMETRY_NAMES, job.geometry,
                                                                 got, strict=True) if a != b)
            raise RunError(f'the parameters of {self.driver} changed during the run at {label} '
                           f'({changed}; another client wrote them): the joint increments would '
                           'mix two models; calibration stopped')

    def _check_no_break(self, job: Job) -> None:
        """Wait for diagnostics newer than the last sample and check the zero survived."""
        with self._cond:
            last = self._meas_time
        self._wait(job, lambda: self._diag if self._diag and self._diag[2] > last else None,
                   DIAGNOSTICS_TIMEOUT, f'fresh diagnostics from {self.interferometer}')
        with self._cond:
            self._check_faults(job, 'the end of the measurements')

    def _check_commanders(self, job: Job, label: str) -> None:
        now = time.monotonic()
        if now - job.commanders_checked < GRAPH_CHECK_PERIOD:
            return
        job.commanders_checked = now
        others = self._other_commanders()
        # two runs that started unseen by each other: the one with the larger name yields
        if others and self.get_fully_qualified_name() > min(others):
            raise RunError(f'another node ({", ".join(others)}) started commanding '
                           f'{self._joint_command_topic} at {label}; stopped so that the two '
                           'never interleave')

    def _measure(self, job: Job, label: str, command: Callable[[], None],
                 expected_q: np.ndarray, rig: Rig,
                 model: FiveBarParams) -> tuple[np.ndarray, sampling.Reading]:
        """Command, wait for arrival, settle, average samples; (arrival q, reading).

        The reading must move from the previous point's about as the end point did by the
        driver's ``model`` (any model is close enough for steps), else the sensor did not
        follow (it lags): sampled again up to FOLLOW_RETRIES times, then the run fails."""
        s = job.settings
        tol = self._tolerance(s, rig)
        t0 = time.monotonic()
        deadline = t0 + s.point_timeout
        self._check_commanders(job, label)
        with self._cond:
            self._check_faults(job, label)
            seq0 = self._js_seq
            st = self._status
            refused0 = int(st[2].get('commands_refused', 0)) if st else 0
        command()

        def arrived():
            self._check_faults(job, label)
            st = self._status
            if st is not None and int(st[2].get('commands_refused', 0)) > refused0 and \
                    str(st[2].get('last_command', '')).startswith('refused'):
                raise RunError(f'driver refused the move to {label}: {st[2]["last_command"]}')
            silent = time.monotonic() - max(self._js_time, t0)
            if silent > self._silence(s, rig):
                raise RunError(f'no joint_states from {self.driver} for {silent:.1f} s while '
                               f'moving to {label} (is the driver running?)')
            if self._js_seq == seq0:
                return None
            return self._at_rest(expected_q, tol)

        def late_arrival() -> str:
            age = time.monotonic() - self._js_time
            if age > 1.0:
                return (f'arrival at {label}: no joint_states from {self.driver} for '
                        f'{age:.1f} s (is the driver running?)')
            return (f'arrival at {label}: joint_states at {self._js_q} rad, '
                    f'target {expected_q} rad')

        q = self._wait(job, arrived, max(deadline - time.monotonic(), 0.0), late_arrival)
        t_arrived = time.monotonic()
        reading = self._sample(job, label, self._settle_wall(s, rig), s.samples_per_point,
                               deadline)
        for attempt in range(FOLLOW_RETRIES + 1):
            why = self._not_following(job, model, q, reading)
            if why is None:
                break
            if attempt == FOLLOW_RETRIES:
                raise RunError(f'the interferometer did not follow the robot at {label}: {why} '
                               f'({FOLLOW_RETRIES + 1} tries; the sensor lags behind the robot? '
                               'raise sensor_latency)')
            job.warnings.append(f'{label}: sampled again, {why}')
            reading = self._sample(job, label, max(self._settle_wall(s, rig), 0.02),
                                   s.samples_per_point, deadline)
        job.last_reading = (q - model.home, reading.mean.copy())
        with self._cond:
            self._check_faults(job, label)
            still = self._at_rest(q, tol)
        if still is None:
            raise RunError(f'the robot moved while measuring {label}')
        job.rejected['nonfinite'] += reading.nonfinite
        job.rejected['implausible'] += reading.implausible
        job.rejected['outliers'] += reading.outliers
        t_end = time.monotonic()
        job.point_times.append(t_end - t0)
        job.timing.setdefault('points', []).append(
            [round(t_arrived - t0, 6), round(t_end - t_arrived, 6)])
        return q, reading

    def _not_following(self, job: Job, model: FiveBarParams, q: np.ndarray,
                       reading: sampling.Reading) -> str | None:
        if job.last_reading is None:
            return None
        # joint increments from the home index: the believed angles change with an adoption
        prev_dq, prev_mean = job.last_reading
        step = kinematics.forward(model.home + np.vstack([prev_dq, q - model.home]),
                                  model).values
        sigma = float(np.max(reading.std)) / math.sqrt(max(reading.n, 1)) + 1e-9
        return sampling.follows(step[1] - step[0], reading.mean - prev_mean, sigma)

    def _silence(self, s: cfg.Settings, rig: Rig) -> float:
        """Wall time (s) without joint_states after which the driver counts as gone."""
        rate = rig.publish_rate or 0.0
        return max(1.0, s.sample_timeout, 5.0 / rate if rate > 0 else 0.0)

    def _settle_wall(self, s: cfg.Settings, rig: Rig) -> float:
        """Wall time from arrival to the first sample that counts: the settle time in robot
        time (scaled by the driver's time_scale) plus the measurement chain's latency."""
        return s.settle_time / max(rig.time_scale, 1e-9) + s.sensor_latency

    def _sample(self, job: Job, label: str, delay: float, count: int,
                deadline: float) -> sampling.Reading:
        """Average ``count`` valid samples stamped ``delay`` s from now or later."""
        s = job.settings
        start = self.get_clock().now().nanoseconds * 1e-9 + delay
        window = sampling.SampleWindow(start, count, mad_k=s.outlier_mad_k, max_abs=s.max_reading)
        with self._cond:
            self._window = window
            opened = time.monotonic() + delay

        def sampled():
            self._check_faults(job, label)
            if window.done():
                return True
            now = time.monotonic()
            silent = now - max(self._js_time, opened)
            if silent > self._silence(s, job.rig):
                raise RunError(f'no joint_states from {self.driver} for {silent:.1f} s at '
                               f'{label} (is the driver running?)')
            quiet = now - max(self._meas_window_time, opened)
            if quiet > s.sample_timeout:
                if now - self._meas_time < s.sample_timeout:
                    raise RunError(
                        f'samples from {self.interferometer} at {label} stay stamped before '
                        f'the point was reached ({window.early} stale, none new for '
                        f'{quiet:.2f} s): its ground truth is old (is the driver running?)')
                raise RunError(f'no samples from {self.interferometer} for {quiet:.2f} s at '
                               f'{label} (is it running? beam: '
                               f'{(self._diag or (0, {}))[1].get("beam", "unknown")})')
            return None

        try:
            self._wait(job, sampled, max(deadline - time.monotonic(), 0.0),
                       lambda: f'{count} valid samples at {label} ({len(window.raw)} so far)',
                       joints=False)
        finally:
            with self._cond:
                self._window = None
        try:
            return window.reading()
        except sampling.SamplingError as exc:
            raise RunError(f'no valid reading at {label}: {exc}') from None

    def _measure_pose(self, job: Job, k: int, p: np.ndarray, model: FiveBarParams,
                      rig: Rig) -> tuple[np.ndarray, sampling.Reading]:
        res = kinematics.inverse(p, model, 0.0)
        if not res.ok:
            raise RunError(f'held-out point {k} ({p[0]:.6f}, {p[1]:.6f}) m is '
                           f"{kinematics.STATUS_TEXT[int(res.status)]} for the driver's model")
        return self._measure(
            job, f'held-out point {k}', lambda: self._pub_pose.publish(
                conversions.pose_stamped(self.get_clock().now().to_msg(), p)),
            res.values, rig, model)

    def _identify(self, job: Job, csv_path: Path):
        s = job.settings
        try:
            from fivebar_calibration.sweep_csv import read_sweep
            identify = _identify_function()
            sweep = read_sweep(csv_path)
            rep = identify(sweep, method=s.method, param_set=s.param_set, mode=s.mode,
                           nominal=job.rig.nominal, robust=s.robust, weighted=s.weighted)
        except Exception as exc:  # the library's refusals are ValueErrors; all end the run
            self.get_logger().debug(traceback.format_exc())
            raise RunError(f'identification failed: {exc}') from None
        if not rep.success:
            raise RunError(f'identification failed: {rep.message}')
        return rep, sweep

    def _identification_result(self, job: Job, rep, sweep) -> dict[str, Any]:
        s = job.settings
        ci = {k: [float(v[0]), float(v[1])] for k, v in (rep.ci95 or {}).items()}
        values = {'theta10': float(rep.home_position[0]), 'theta20': float(rep.home_position[1])}
        if s.param_set == 'extended' and rep.link_lengths_extended is not None:
            values.update(zip(('e', 'l11', 'l12', 'l21', 'l22'),
                              _floats(rep.link_lengths_extended), strict=True))
        elif s.param_set != 'home':
            values.update(zip(('e', 'l1', 'l2'), _floats(rep.link_lengths), strict=True))
        rotation = getattr(rep, 'frame_rotation', None)
        if rotation is not None and s.param_set == 'extended':
            values['rotation'] = float(rotation)
        out = {
            'identified': {
                'home_position': _floats(rep.home_position),
                'link_lengths': _floats(rep.link_lengths),
                'link_lengths_extended': _floats(rep.link_lengths_extended)
                if rep.link_lengths_extended is not None else None,
                'frame_rotation': float(rotation) if rotation is not None else None,
                'values': values, 'ci95': ci, 'message': rep.message,
            },
            'sweep_errors': {'before': dict(rep.before), 'after': dict(rep.after)},
        }
        try:
            out['identification'] = rep.to_dict()
        except Exception:  # the summary above is what matters; the full dict is a bonus
            pass
        return out

    def _verification(self, job: Job, points: np.ndarray, before: list, after: list,
                      old: FiveBarParams, new: FiveBarParams, rep) -> dict[str, Any]:
        """Held-out accuracy before and after: |believed position - measured position|.

        The believed position is the driver's forward kinematics of its joint angles with the
        parameters it had (old, then new): what corrected_pose shows. The measured position is
        the reading in the base frame under the same model: in displacement mode relative to
        the zero point (home), whose own absolute offset no displacement can show, so both
        sides are taken from the zero point, as the sweep's Table III figures are; the new
        model also brings its identified frame rotation (the old one has none).
        """
        mode = job.settings.mode

        def errors(rows, model, rotation):
            q = np.array([r[0] for r in rows])
            m = np.array([r[1].mean for r in rows])
            believed = kinematics.forward(q, model).values
            zero = kinematics.forward(model.home, model).values
            measured = report_mod.measured_positions(m, mode, zero, rotation)
            return np.linalg.norm(believed - measured, axis=1)

        eb = errors(before, old, 0.0)
        ea = errors(after, new, float(getattr(rep, 'frame_rotation', 0.0) or 0.0))
        std = np.array([r[1].std for r in after])
        n = np.array([r[1].n for r in after])
        floor = sampling.noise_floor(std, n)
        stats_a = report_mod.error_stats(ea)
        return {
            'points': int(points.shape[0]),
            'targets': points.tolist(),
            'before': report_mod.error_stats(eb), 'after': stats_a,
            'errors_before': eb.tolist(), 'errors_after': ea.tolist(),
            'noise_floor': floor,
            'ratio_to_floor': stats_a['mean'] / floor if floor and floor > 0 else None,
            'floor_method': 'mean over the held-out points of sqrt(pi/2) * s / sqrt(n), s = '
                            'RMS over x, y of the sample std, n = samples averaged (the mean '
                            'norm of a 2-D Gaussian error of one averaged reading)',
        }

    def _persist(self, job: Job, values: dict, sweep, rep) -> None:
        s, rig = job.settings, job.rig
        files = job.result.setdefault('files', {})
        prov = self._provenance(job)
        job.result['provenance'] = prov
        if job.adopted:
            text = persist.calibration_yaml(
                rig.driver, values[names.P_HOME_POSITION], values[names.P_LINK_LENGTHS],
                values[names.P_LINK_LENGTHS_EXTENDED],
                comment={'date': prov['date'], 'git_commit': prov['git_commit'],
                         'config_hash': prov['config_hash'], 'method': s.method,
                         'param_set': s.param_set, 'points': job.plan.size,
                         'run': str(job.run_dir)})
            main, copy = persist.write_calibration(job.out_dir, text, job.stamp)
            persist.atomic_write(job.run_dir / persist.CALIBRATION_FILE, text)
            files['calibration_yaml'] = str(main)
            files['history_copy'] = str(copy)
        plots: dict[str, str] = {}
        if s.plots:
            try:
                plots = self._plots(job, sweep, rep)
            except Exception as exc:  # a plot never fails a calibration
                self.get_logger().warning(f'plots not written: {type(exc).__name__}: {exc}')
                job.warnings.append(f'plots not written: {exc}')
        for path in plots.values():
            files[f'plot_{Path(path).stem}'] = str(job.run_dir / path)
        files['report_md'] = str(job.run_dir / persist.REPORT_MD)
        files['report_json'] = str(job.run_dir / persist.REPORT_JSON)
        job.timing['persist_s'] = 0.0
        result = self._result_dict(job, True, '')
        persist.atomic_write(job.run_dir / persist.REPORT_MD, report_mod.markdown(result, plots))
        persist.write_json(job.run_dir / persist.REPORT_JSON, result)
        persist.mark_latest(job.out_dir, job.run_dir)

    def _plots(self, job: Job, sweep, rep) -> dict[str, str]:
        from fivebar_calibration import plots
        s = job.settings
        dq = np.asarray(sweep.dq, dtype=float)
        meas = np.asarray(sweep.meas, dtype=float)
        targets = np.asarray(sweep.targets, dtype=float)
        zero_dq = sweep.zero_dq
        rotation = float(getattr(rep, 'frame_rotation', 0.0) or 0.0)
        before = report_mod.reading_errors(dq, meas, job.rig.nominal, s.mode, zero_dq, 0.0)
        after = report_mod.reading_errors(dq, meas, rep.params, s.mode, zero_dq, rotation)
        out = {}
        plots.error_maps(job.run_dir / 'error_map.png', targets, np.linalg.norm(before, axis=1),
                         np.linalg.norm(after, axis=1),
                         f'position error at the sweep points ({s.mode} model)')
        out['Error maps before and after'] = 'error_map.png'
        plots.residual_vectors(job.run_dir / 'residuals.png', targets, before, after)
        out['Residual vectors'] = 'residuals.png'
        history = None
        methods = getattr(rep, 'methods', None) or {}
        it = methods.get('iterative') if isinstance(methods, dict) else None
        if isinstance(it, dict):
            history = it.get('eg_history') or it.get('history') or it.get('EG_history')
        elif it is not None:
            history = getattr(it, 'eg_history', None) or getattr(it, 'history', None)
        if history is not None and len(history):
            plots.convergence(job.run_dir / 'convergence.png', history)
            out['Iterative method convergence'] = 'convergence.png'
        return out

    def _provenance(self, job: Job) -> dict[str, Any]:
        rig = job.rig
        settings = job.settings.as_dict()
        settings.update({'driver_nominal_home': _floats(rig.nominal.home),
                         'driver_nominal_lengths': _floats(rig.nominal.link_lengths),
                         'interferometer_rate': rig.rate})
        sigma = None
        if job.result.get('_rows_std') is not None:
            sigma = job.result['_rows_std']
        return {'date': job.started, 'finished': persist.iso_now(),
                'git_commit': persist.git_commit(), 'config_hash': persist.config_hash(settings),
                'settings': settings, 'method': job.settings.method,
                'param_set': job.settings.param_set, 'points': job.plan.size if job.plan else 0,
                'noise_sigma_reported': rig.noise_sigma, 'noise_sigma_estimate': sigma,
                'node': self.get_fully_qualified_name()}

    def _result_dict(self, job: Job, success: bool, message: str) -> dict[str, Any]:
        s = job.settings
        out = {
            'success': success, 'state': job.state, 'message': message or
            job.result.get('message', ''),
            'run': job.stamp, 'run_dir': str(job.run_dir or ''),
            'node': self.get_fully_qualified_name(), 'driver': self.driver,
            'interferometer': self.interferometer, 'started': job.started,
            'plan': job.plan.description if job.plan else None,
            'points': job.plan.size if job.plan else 0,
            'verify_points': int(job.plan.verify_points.shape[0]) if job.plan else 0,
            'rows': job.timing.get('rows', 0),
            'mode': s.mode, 'method': s.method, 'param_set': s.param_set,
            'adopted': job.adopted, 'warnings': list(job.warnings),
            'rejected_samples': dict(job.rejected),
            'rejected_messages': {k: v - job.bad0.get(k, 0) for k, v in self._bad.items()},
            'timing': dict(job.timing),
        }
        if job.rig is not None:
            out['nominal'] = {'home_position': _floats(job.rig.nominal.home),
                              'link_lengths': _floats(job.rig.nominal.link_lengths)}
            out['previous'] = {'home_position': _floats(job.rig.home),
                               'link_lengths': _floats(job.rig.lengths),
                               'link_lengths_extended': _floats(job.rig.extended)}
        out.update({k: v for k, v in job.result.items() if not k.startswith('_') and
                    k not in ('message',)})
        return persist.to_jsonable(out)

    # -- ending a run --------------------------------------------------------------------------
    def _note_rejections(self, job: Job) -> None:
        """A warning (result and log) when messages or samples were dropped during the run."""
        bad = {k: v - job.bad0.get(k, 0) for k, v in self._bad.items()}
        parts = [f'{n} {k} message(s)' for k, n in bad.items() if n]
        samples = {k: n for k, n in job.rejected.items() if n}
        # a few MAD outliers are the noise's own tails: worth a warning only next to the rest
        if parts or set(samples) - {'outliers'}:
            if samples:
                parts.append('samples at the points: ' + ', '.join(f'{n} {k}'
                                                                   for k, n in samples.items()))
            text = ('rejected (not finite, implausible or outliers; never used): '
                    + '; '.join(parts))
            job.warnings.append(text)
            self.get_logger().warning(text)

    def _finish(self, job: Job, state: str, message: str) -> None:
        job.state = state
        result = self._result_dict(job, True, message)
        self.get_logger().info(message)
        self._end(job, state, message, result)

    def _abort(self, job: Job, state: str, message: str, moved: bool = True) -> None:
        log = self.get_logger()
        if moved and job.rig is not None:
            try:
                self._stop_driver(job)
            except Exception as exc:
                message += f'; the driver could not be stopped: {exc}'
        if job.adopted:
            message += self._roll_back(job)
        self._note_rejections(job)
        job.state = state
        (log.warning if state == CANCELLED else log.error)(message)
        result = self._result_dict(job, False, message)
        if job.run_dir is not None:
            try:
                persist.write_json(job.run_dir / persist.REPORT_JSON, result)
            except OSError:
                pass
        self._end(job, state, message, result)

    def _stop_driver(self, job: Job) -> None:
        if not self._cl_stop.service_is_ready():
            return
        future = self._cl_stop.call_async(Trigger.Request())
        done = threading.Event()
        future.add_done_callback(lambda f: done.set())
        done.wait(job.settings.service_timeout)

    def _roll_back(self, job: Job) -> str:
        """Give the driver back its previous parameters; text to append to the reason."""
        rig = job.rig
        values = {names.P_HOME_POSITION: _floats(rig.home),
                  names.P_LINK_LENGTHS: _floats(rig.lengths),
                  names.P_LINK_LENGTHS_EXTENDED: _floats(rig.extended)}
        plain = Job(job.settings, job.stamp, job.started)  # not cancelled: the call must run
        deadline = time.monotonic() + job.settings.point_timeout
        try:
            self._wait(plain, lambda: self._at_rest(None, 0.0) is not None or
                       time.monotonic() > deadline, job.settings.point_timeout + 1.0,
                       'the driver at rest')
            reason = self._set_driver(plain, values, job.settings.service_timeout)
        except RunError as exc:
            reason = str(exc)
        if reason:
            return f'; ROLLBACK FAILED ({reason}): the driver may keep the new parameters'
        job.adopted = False
        return "; the driver's previous parameters were restored"

    def _publish_result(self, result: dict) -> None:
        self._pub_result.publish(String(data=json.dumps(result)))

    def _end(self, job: Job, state: str, message: str, result: dict) -> None:
        """Ready for the next run first, then tell: a client reacting to the result (or to a
        refused start) may start again at once."""
        for pub in (self._pub_cmd, self._pub_pose):
            if pub is not None:
                self.destroy_publisher(pub)
        self._pub_cmd = self._pub_pose = None
        # a run leaves reference cycles behind (matplotlib figures above all, closed but not
        # freed): collect them now rather than whenever the collector's thresholds say, so
        # that back-to-back runs hold steady memory (bench/bench_soak.py: +17 % over 20 runs
        # without this)
        gc.collect()
        with self._cond:
            self._publish_progress(job, state, message)
            self._last_job = job
            self._job = None
            self._cond.notify_all()
        self._publish_result(result)
        self._mark_prepared(job)

    # -- API for calibrate --once and tests ------------------------------------------------------
    def start(self) -> tuple[bool, str]:
        """Start a calibration as ``~/start`` would (from a thread other than the executor's);
        (accepted, message)."""
        job, reason = self._begin()
        if job is None:
            return False, reason
        job.prepared.wait()
        return job.answer

    def cancel(self) -> tuple[bool, str]:
        res = self._on_cancel(Trigger.Request(), Trigger.Response())
        return res.success, res.message

    @property
    def running(self) -> bool:
        return self._job is not None

    @property
    def corrected_pose_topic(self) -> str:
        return _topic(_parent(self.driver), names.CORRECTED_POSE)

    def wait_for_rig(self, timeout: float) -> str | None:
        """Wait until the driver's and interferometer's services are up; what is missing."""
        deadline = time.monotonic() + timeout
        wanted = ((self._cl_home, f'the driver {self.driver}'),
                  (self._cl_dget, f'the driver {self.driver}'),
                  (self._cl_zero, f'the interferometer {self.interferometer}'),
                  (self._cl_iget, f'the interferometer {self.interferometer}'))
        with self._cond:
            while True:
                missing = [what for client, what in wanted if not client.service_is_ready()]
                if not missing:
                    return None
                left = deadline - time.monotonic()
                if left <= 0:
                    return missing[0]
                self._cond.wait(min(left, 0.1))

    def wait_progress(self, timeout: float) -> None:
        """Block until something changed (a message, a point) or timeout s passed."""
        with self._cond:
            self._cond.wait(timeout)

    def wait_idle(self, timeout: float) -> bool:
        """Wait until no run is going on; False on timeout."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._job is not None:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(min(left, 0.1))
        return True

    def progress(self) -> tuple[str, int, int, float]:
        job = self._job or self._last_job
        if job is None:
            return IDLE, 0, 0, 0.0
        return job.state, job.point, job.total, job.eta

    def last_result(self) -> dict | None:
        job = self._last_job
        return None if job is None else self._result_dict(job, job.state == DONE, '')

    def destroy_node(self) -> None:
        job = self._job
        if job is not None:
            job.cancel.set()
            with self._cond:
                self._cond.notify_all()
            if self._thread is not None:
                self._thread.join(10.0)
        super().destroy_node()


def _no_op(_future) -> None:
    return None


def _identify_function():
    """The identification library's facade ``identify``."""
    try:
        from fivebar_calibration.identification import identify
    except ImportError:  # the package may not re-export it (yet)
        from fivebar_calibration.identification.facade import identify
    return identify


def _optimal_selector(mode: str, param_set: str):
    """The identification library's pose selection (D-optimal k of the candidates), if any."""
    try:
        from fivebar_calibration.identification import select_poses
    except ImportError:
        return None

    def select(points: np.ndarray, k: int, nominal: FiveBarParams) -> np.ndarray:
        chosen = select_poses(points, k, mode=mode, nominal=nominal, param_set=param_set)
        return np.asarray(chosen.indices, dtype=int)
    return select

