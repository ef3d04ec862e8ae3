"""The calibration node's link to the rig over ROS 2: subscriptions, service clients, waits.

What it reads is what a real rig gives (docs/CONTRACT.md): ``joint_states``,
``measured_position``, the interferometer's ``/diagnostics``, the driver's ``~/status``, services
and parameters; never ``sim/``. The subscriptions' callbacks run on the feed's executor
(``fivebar_interfaces_py.runtime.feed``: the node ``<calibration node>_feed``), the service
clients' on the node's, and keep the newest data under one condition variable; the
procedure's thread waits on it (never the executor's thread, so a service answer always has a
thread to complete it).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, SetParametersAtomically
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.publisher import Publisher
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from fivebar_calibration.rig import rules
from fivebar_calibration.rig.ports import Waits
from fivebar_calibration.states import CancelledError, RefusedError, RunError
from fivebar_calibration.sweep import sampling
from fivebar_interfaces_py.contract import conversions, names, qos
from fivebar_interfaces_py.contract.naming import parent, private, resolve
from fivebar_interfaces_py.runtime.feed import Feed

DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20,
                             reliability=ReliabilityPolicy.BEST_EFFORT)
#: Wall time (s) allowed for a diagnostics message newer than the last sample.
DIAGNOSTICS_TIMEOUT = 3.0
#: Shortest interval (s) between graph checks for another node commanding the driver.
GRAPH_CHECK_PERIOD = 0.5
#: Period (s) at which a read-only service request (get_parameters) is sent again unanswered.
RESEND_PERIOD = 0.5
#: Velocity (rad/s) below which the driver counts as at rest (its moves end at exactly 0).
REST_VELOCITY = 1e-12
#: Joint states beyond these (rad, rad/s) are not a five-bar's (a rogue publisher): dropped.
MAX_JOINT_ANGLE = 4.0 * math.pi
MAX_JOINT_VELOCITY = 1e3


def _plain(value: Any) -> Any:
    return [float(x) if isinstance(x, float) else x for x in value] \
        if isinstance(value, (list, tuple)) or hasattr(value, 'tolist') else value


def status_level(msg: DiagnosticStatus) -> int:
    return msg.level[0] if isinstance(msg.level, (bytes, bytearray)) else int(msg.level)


class _Data:
    """The newest rig data; guarded by ``cond`` (notified on every change)."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.js_q: np.ndarray | None = None
        self.js_v: np.ndarray | None = None
        self.js_seq = 0
        self.js_time = -math.inf
        self.js_stamp = -math.inf   # header stamp (s) of the newest joint state
        self.joint_waiters = 0
        self.bad = {'joint_states': 0, 'measured_position': 0}
        self.window: sampling.SampleWindow | None = None
        self.window_time = -math.inf   # last sample the open window took (wall)
        self.meas_time = -math.inf
        self.diag: tuple[int, dict, float, int] | None = None   # level, values, time, seq
        self.diag_seq = 0
        self.diag_msg: DiagnosticStatus | None = None   # the status itself (the run's record)
        self.status: tuple[int, str, dict] | None = None
        self.status_seq = 0
        self.status_time = -math.inf   # when the newest status arrived (wall)
        # when joint_states came back after a gap longer than RosLink.silence (wall): the
        # driver was restarted (or frozen), and a status that arrived before is its predecessor's
        self.js_resumed = -math.inf
        self.status_geometry: dict[str, list[float]] | None = None


class RosLink:
    """The rig's topics, services and parameters, and waits on them; ``robot.RosRobot`` and
    ``sensor.RosSensor`` build a run's ports on it (``ports``)."""

    def __init__(self, node: Node, driver: str, interferometer: str) -> None:
        self.node, self.driver, self.interferometer = node, driver, interferometer
        self.d = _Data()
        self.waits = Waits()
        # what the robot and sensor ports of one run share (``robot.RosRobot``,
        # ``sensor.RosSensor``): a fault of either stops every wait of the other too, since a
        # reading taken while the geometry changed, or a move made after a beam break, is lost
        self.expected: dict[str, list[float]] | None = None   # geometry the driver must show
        self.epoch: str | None = None            # the sensor's zero epoch of this run
        self.bad0: dict[str, int] = {}           # rejected messages before the run
        self.commanders_checked = -math.inf
        self.rate = 0.0   # the driver's joint_states rate (Hz), from describe
        self.arrived_at: float | None = None   # stamp (s) of the last move's arrival
        self.pub_cmd: Publisher | None = None   # the run's command channels (RosRobot.home)
        self.pub_pose: Publisher | None = None
        dns, ins = parent(driver), parent(interferometer)
        self.joint_command_topic = resolve(dns, names.JOINT_COMMAND)
        self.target_pose_topic = resolve(dns, names.TARGET_POSE)
        self.corrected_pose_topic = resolve(dns, names.CORRECTED_POSE)
        g = ReentrantCallbackGroup()
        # every subscription on the feed's EventsExecutor: a third of the CPU the node's own
        # executor spends a message (fivebar_interfaces_py.runtime.feed). joint_states and
        # samples come twice a control cycle; the driver's status comes twice a point (the
        # command taken, the move done), in the middle of the wait for arrival: on the node's
        # executor each one held the GIL for a wait-set rebuild of its ~25 entities while
        # joint_states queued
        self.feed = Feed(node)
        self.feed.subscribe(JointState, resolve(dns, names.JOINT_STATES), self._on_joints,
                            qos.LATEST_STATE)
        self.feed.subscribe(PointStamped, resolve(ins, names.MEASURED_POSITION),
                            self._on_sample, qos.SENSOR)
        self.feed.subscribe(DiagnosticArray, names.DIAGNOSTICS, self._on_diagnostics,
                            DIAGNOSTICS_QOS)
        self.feed.subscribe(DiagnosticStatus, private(driver, names.DRIVER_STATUS),
                            self._on_status, qos.LATCHED)
        self.feed.start()

        def client(srv_type, name: str):
            return node.create_client(srv_type, name, callback_group=g)
        self.home_client = client(Trigger, private(driver, names.HOME))
        self.stop_client = client(Trigger, private(driver, names.STOP))
        self.confirm_client = client(Trigger, private(driver, names.CONFIRM_CALIBRATION))
        self.zero_client = client(Trigger, private(interferometer, names.ZERO))
        self.dget = client(GetParameters, f'{driver}/get_parameters')
        self.dset = client(SetParametersAtomically, f'{driver}/set_parameters_atomically')
        self.iget = client(GetParameters, f'{interferometer}/get_parameters')
        self.driver_clients = ((self.home_client, f'the driver {driver}'),
                               (self.dget, f'the driver {driver}'))
        self.sensor_clients = ((self.zero_client, f'the interferometer {interferometer}'),
                               (self.iget, f'the interferometer {interferometer}'))

    # -- callbacks (executor threads) ----------------------------------------------------------
    def _on_joints(self, msg: JointState) -> None:
        d = self.d
        try:
            q = conversions.joint_positions(msg)
            v = conversions.joint_velocities(msg)
            if np.max(np.abs(q)) > MAX_JOINT_ANGLE or np.max(np.abs(v)) > MAX_JOINT_VELOCITY:
                raise ValueError('implausible joint state')
        except ValueError:
            with d.cond:
                d.bad['joint_states'] += 1
            return
        with d.cond:
            now = time.monotonic()
            if now - d.js_time > self.silence() and math.isfinite(d.js_time):
                d.js_resumed = now
            d.js_q, d.js_v = q, v
            d.js_seq += 1
            d.js_time = now
            d.js_stamp = conversions.stamp_to_sec(msg.header.stamp)
            if d.joint_waiters:
                d.cond.notify_all()

    def _on_sample(self, msg: PointStamped) -> None:
        d = self.d
        stamp = conversions.stamp_to_sec(msg.header.stamp)
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        try:
            xy = conversions.point_xy(msg)
        except ValueError:
            xy = None
        with d.cond:
            d.meas_time = time.monotonic()
            if xy is None:
                d.bad['measured_position'] += 1
            w = d.window
            if w is not None and w.offer(stamp, xy, stamp_ns):
                d.window_time = d.meas_time
                # the run's thread judges the window only once it can be complete: a sample
                # stamped before the window, or one of the first count - 1, wakes nobody (its
                # faults and timeouts wake it on their own: diagnostics, RosLink.wait's period)
                if len(w.raw) >= w.count:
                    d.cond.notify_all()

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == self.interferometer:
                with self.d.cond:
                    self.d.diag_seq += 1
                    self.d.diag = (status_level(status),
                                   conversions.diagnostic_values(status), time.monotonic(),
                                   self.d.diag_seq)
                    self.d.diag_msg = status
                    self.d.cond.notify_all()

    def _on_status(self, msg: DiagnosticStatus) -> None:
        values = conversions.diagnostic_values(msg)
        with self.d.cond:
            self.d.status = (status_level(msg), msg.message, values)
            self.d.status_time = time.monotonic()
            self.d.status_geometry = rules.status_geometry(values)
            self.d.status_seq += 1
            self.d.cond.notify_all()

    def silence(self) -> float:
        """Wall time (s) without joint_states after which the driver counts as gone."""
        return max(1.0, self.waits.sample, 5.0 / self.rate if self.rate > 0 else 0.0)

    # -- the run's state, checked under the lock -------------------------------------------------
    def at_rest(self, target: np.ndarray | None, tol: float,
                period: float = 0.0) -> np.ndarray | None:
        """The joint position when the robot rests (at ``target`` within tol, modulo whole
        ``period``s when > 0), else None."""
        d = self.d
        if d.js_q is None or d.js_v is None or np.max(np.abs(d.js_v)) > REST_VELOCITY:
            return None
        if target is not None and rules.rest_offset(d.js_q, target, period) > tol:
            return None
        return d.js_q.copy()

    def geometry_check(self, label: str) -> None:
        """RunError when the driver's status shows other geometry than expected."""
        fault = rules.geometry_fault(self.expected, self.d.status_geometry, self.driver, label)
        if fault is not None:
            raise fault

    def sensor_check(self, label: str) -> None:
        """BeamBreakError when the sensor lost its zero or was zeroed again by someone else."""
        diag = self.d.diag
        fault = None if diag is None else \
            rules.sensor_fault(diag[0] == DiagnosticStatus.ERROR, diag[1], self.epoch, label)
        if fault is not None:
            raise fault

    def faults(self, label: str) -> None:
        """Both ports' faults: what every wait of a run checks."""
        self.geometry_check(label)
        self.sensor_check(label)

    # -- waiting and calling (the run's thread) ------------------------------------------------
    def wait(self, predicate: Callable[[], Any], timeout: float, what: str | Callable[[], str],
             joints: bool = True, cancellable: bool = True) -> Any:
        """predicate()'s first truthy value (called under the lock); RunError on timeout.

        ``joints``: wake at every joint state (1 kHz); off while sampling, where waking the
        run's thread for nothing costs the executor's thread the GIL.
        """
        d, cancel = self.d, self.waits.cancel
        deadline = time.monotonic() + timeout
        with d.cond:
            d.joint_waiters += joints
            try:
                while True:
                    if cancellable and cancel.is_set():
                        raise CancelledError()
                    value = predicate()
                    if value is not None and value is not False:
                        return value
                    left = deadline - time.monotonic()
                    if left <= 0:
                        text = what() if callable(what) else what
                        raise RunError(f'timed out after {timeout:g} s waiting for {text}')
                    d.cond.wait(min(left, 0.1))
            finally:
                d.joint_waiters -= joints

    def call(self, client, request, timeout: float, what: str, resend: float = 0.0,
             cancellable: bool = True):
        """Call a service; RunError when absent or silent.

        ``resend`` (s, idempotent requests only): send the request again while no answer came.
        A server restarted a moment ago can still count as available through the dead one,
        which DDS forgets only when its lease runs out: a request sent before the new server
        was matched reaches nobody who answers.
        """
        self.wait(client.service_is_ready, timeout, f'{what} ({client.srv_name})',
                  cancellable=cancellable)

        def wake(_future) -> None:
            with self.d.cond:
                self.d.cond.notify_all()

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
                    done = self.wait(lambda: next((f for f in futures if f.done()), None),
                                     max(step, 0.0), f'an answer from {client.srv_name}',
                                     cancellable=cancellable)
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

    def get_params(self, client, names_: Sequence[str], what: str) -> dict[str, Any]:
        res = self.call(client, GetParameters.Request(names=list(names_)), self.waits.service,
                        what, resend=RESEND_PERIOD)
        return {n: _plain(parameter_value_to_python(v))
                for n, v in zip(names_, res.values, strict=False)
                if v.type != ParameterType.PARAMETER_NOT_SET}

    def wait_for_clients(self, clients, waits: Waits) -> None:
        """RefusedError unless each (client, what) of ``clients`` finds its service in time."""
        for c, what in clients:
            try:
                self.wait(c.service_is_ready, waits.discovery, what)
            except RunError:
                raise RefusedError(f'{what} not found (no {c.srv_name} service within '
                                   f'{waits.discovery:g} s)') from None

    def wait_for_services(self, timeout: float) -> str | None:
        """Wait until the driver's and interferometer's services are up; what is missing."""
        deadline = time.monotonic() + timeout
        with self.d.cond:
            while True:
                missing = [what for c, what in (*self.driver_clients, *self.sensor_clients)
                           if not c.service_is_ready()]
                if not missing:
                    return None
                left = deadline - time.monotonic()
                if left <= 0:
                    return missing[0]
                self.d.cond.wait(min(left, 0.1))

    def wake(self) -> None:
        with self.d.cond:
            self.d.cond.notify_all()

    def shutdown(self) -> None:
        """Before the node is destroyed: the feed's thread and node go first."""
        self.feed.close()

