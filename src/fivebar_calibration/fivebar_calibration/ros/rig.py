"""``RigPort`` over ROS 2: the driver's and the interferometer's topics, services and parameters.

What it reads is what a real rig gives (docs/CONTRACT.md): ``joint_states``,
``measured_position``, the interferometer's ``/diagnostics``, the driver's ``~/status``, services
and parameters; never ``sim/``. ``ros_link.RosLink`` keeps the newest data and makes the waits
and calls; this class gives them the meaning the procedure needs.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.srv import SetParametersAtomically
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from fivebar_calibration.rig import rules
from fivebar_calibration.rig.ports import (
    DiagStatus,
    RefusedError,
    RigInfo,
    RunError,
    SampleSpec,
    Waits,
)
from fivebar_calibration.ros.link import (
    DIAGNOSTICS_TIMEOUT,
    GRAPH_CHECK_PERIOD,
    REST_VELOCITY,
    RosLink,
    status_level,
)
from fivebar_calibration.sweep import sampling
from fivebar_interfaces_py.contract import conversions, names, qos
from fivebar_interfaces_py.contract.naming import resolve

#: Wall time (s) the stop request of a failed run waits for the answer of a driver whose
#: joint_states have gone silent (killed: no answer will come).
STOP_WAIT_SILENT = 1.0


class RosRig(RosLink):
    """The procedure's port on the ROS link; see the module docstring."""

    # -- RigPort -------------------------------------------------------------------------------
    def open(self, waits: Waits) -> None:
        self.waits = waits
        if self._pub_cmd is None:
            with self.d.cond:
                self._bad0 = dict(self.d.bad)
            self._expected, self._epoch = None, None

    def _take_command_channels(self) -> None:
        """The run's joint_command and target_pose publishers, created once the checks before
        motion passed (a run refused there never shows up as a commander of the driver, and
        another node's run does not yield to it); homing leaves DDS time to match them before
        the first command. Created from this thread while the executor spins: without event
        handlers (see qos.NO_EVENTS_PUB)."""
        if self._pub_cmd is None:
            self._pub_cmd = self.node.create_publisher(
                JointState, self.joint_command_topic, qos.COMMAND,
                event_callbacks=qos.NO_EVENTS_PUB)
            self._pub_pose = self.node.create_publisher(
                PoseStamped, self.target_pose_topic, qos.COMMAND,
                event_callbacks=qos.NO_EVENTS_PUB)

    def close(self) -> None:
        for pub in (self._pub_cmd, self._pub_pose):
            if pub is not None:
                self.node.destroy_publisher(pub)
        self._pub_cmd = self._pub_pose = None

    def describe(self, waits: Waits) -> RigInfo:
        for c, what in self._wanted:
            try:
                self.wait(c.service_is_ready, waits.discovery, what)
            except RunError:
                raise RefusedError(f'{what} not found (no {c.srv_name} service within '
                                   f'{waits.discovery:g} s)') from None
        self.check_free()   # first of all; again after the slow part
        d = self.get_params(self._dget, (*rules.DRIVER_PARAMS, *rules.RECORD_PARAMS),
                            f'the driver {self.driver}')
        if names.P_HOME_POSITION not in d or names.P_LINK_LENGTHS not in d:
            raise RefusedError(f'the driver {self.driver} has no {names.P_HOME_POSITION} / '
                               f'{names.P_LINK_LENGTHS} parameters')
        i = self.get_params(self._iget, rules.SENSOR_PARAMS,
                            f'the interferometer {self.interferometer}')
        self._rate = float(d.get(names.P_PUBLISH_RATE) or 0.0)
        with self.d.cond:
            diag = self.d.diag
        return rules.rig_info(self.driver, self.interferometer, d, i,
                              rules.noise_sigma(diag[1] if diag else None))

    def check_free(self) -> None:
        d = self.d
        # the driver is judged from its present life. Silent (killed; restarted, but not yet
        # heard): its joint states first, up to the discovery timeout. Then a status from
        # before they came back after a gap is the last word of its predecessor (the new
        # driver's latched status may still be on its way): it says nothing about it now.
        try:
            self.wait(lambda: time.monotonic() - d.js_time <= self._silence(),
                      self.waits.discovery, f'joint_states from {self.driver}')
        except RunError:
            raise RefusedError(f'no joint_states from {self.driver} within '
                               f'{self.waits.discovery:g} s (is the driver running?)') from None
        with d.cond:
            status = d.status if d.status_time >= d.js_resumed else None
        state = status[2].get(names.DRIVER_KEY_STATE) if status is not None else None
        if state in (names.STATE_MOVING, names.STATE_HOMING):
            raise RefusedError(f'the driver {self.driver} is busy ({state}): another client is '
                               'using it')
        others = self._other_commanders()
        if others:
            raise RefusedError(f'another node ({", ".join(others)}) is commanding '
                               f'{self.joint_command_topic}; calibrations of one driver never '
                               'interleave')

    def _other_commanders(self) -> list[str]:
        me = self.node.get_fully_qualified_name()
        out = []
        for info in self.node.get_publishers_info_by_topic(self.joint_command_topic):
            fqn = resolve(info.node_namespace or '/', info.node_name)
            if fqn != me:
                out.append(fqn)
        return out

    def home(self) -> str:
        self._take_command_channels()
        with self.d.cond:
            self._home_seq = self.d.status_seq
        res = self.call(self._home, Trigger.Request(), self.waits.home,
                        f'homing of {self.driver}')
        if not res.success:
            raise RunError(f'driver refused homing: {res.message}')
        self._home_answer = res.message
        return res.message

    def switch_to_index(self) -> np.ndarray:
        return rules.status_switch_to_index(self._homed_status())

    def switch_to_home_index(self) -> np.ndarray:
        return rules.status_record_d0(self._homed_status())

    def _homed_status(self) -> dict[str, str]:
        """The first ~/status sent after the homing began that shows the robot homed (and,
        when the homing answer states them, the same switch-to-index distances: topic and
        service answer are not ordered)."""
        said = rules.answer_switch_to_index(self._home_answer)
        d = self.d

        def shown():
            st = d.status
            if st is None or d.status_seq <= self._home_seq or \
                    st[2].get(names.DRIVER_KEY_HOMED) != names.FLAG_TRUE or \
                    st[2].get(names.DRIVER_KEY_STATE) == names.STATE_HOMING:
                return None
            got = rules.status_switch_to_index(st[2])
            agree = said is None or np.allclose(got, said, rtol=0.0,
                                                atol=rules.ANSWER_RESOLUTION)
            return dict(st[2]) if agree else None
        return self.wait(shown, self.waits.service,
                         f'the status of {self.driver} after homing (switch_to_index)')

    def confirm_calibration(self) -> str | None:
        # not cancellable: a confirmation once sent must be answered, so that the outcome is
        # known (a cancel arriving now is acted on by the rollback that follows)
        res = self.call(self._confirm, Trigger.Request(), self.waits.service,
                        f'the confirmation service of {self.driver}', cancellable=False)
        return None if res.success else (res.message or 'refused, no reason')

    def zero(self) -> str | None:
        d = self.d
        with d.cond:
            seq0 = d.diag_seq
            epoch0 = d.diag[1].get(names.DIAG_ZERO_EPOCH) if d.diag else None
        res = self.call(self._zero, Trigger.Request(), self.waits.service,
                        f'zeroing of {self.interferometer}')
        if not res.success:
            raise RunError(f'interferometer refused zeroing: {res.message}')
        with d.cond:
            seq1 = d.diag_seq
        # diagnostics sent before the zero can arrive after its answer (topic and service are
        # not ordered): an answer that names the zero's epoch is waited for exactly
        said = rules.answer_zero_epoch(res.message)

        def zeroed():
            if d.diag is None or d.diag[3] <= seq0 or \
                    d.diag[1].get(names.DIAG_BEAM) != names.BEAM_OK:
                return None
            epoch = d.diag[1].get(names.DIAG_ZERO_EPOCH)
            if said is not None:
                return d.diag if epoch == said else None
            # else the zero counts the epoch up (a restarted sensor counts from 0 again), and
            # diagnostics received after the answer are the best evidence left
            return d.diag if epoch0 is None or epoch != epoch0 or d.diag[3] > seq1 else None
        diag = self.wait(zeroed, DIAGNOSTICS_TIMEOUT,
                         f'diagnostics of {self.interferometer} after zeroing')
        self._epoch = diag[1].get(names.DIAG_ZERO_EPOCH)
        return self._epoch

    def _at_rest(self, target: np.ndarray | None, tol: float,
                 period: float = 0.0) -> np.ndarray | None:
        """The joint position when the robot rests (at ``target`` within tol, modulo whole
        ``period``s when > 0), else None."""
        d = self.d
        if d.js_q is None or d.js_v is None or np.max(np.abs(d.js_v)) > REST_VELOCITY:
            return None
        if target is not None and rules.rest_offset(d.js_q, target, period) > tol:
            return None
        return d.js_q.copy()

    def move(self, joints: np.ndarray | None, pose: np.ndarray | None, expected: np.ndarray,
             tol: float, deadline: float, label: str) -> np.ndarray:
        d = self.d
        t0 = time.monotonic()
        self._check_commanders(label)
        with d.cond:
            self._faults(label)
            seq0 = d.js_seq
            refused0 = _count(d.status, names.DRIVER_KEY_REFUSED)
            handled0 = _handled(d.status)
            # the driver tells what became of a command in the status after the next cycle's
            # joint states: a robot that rests at the target already shows no move, only the
            # status can tell that the command was taken (else a refusal would pass unseen)
            there = self._at_rest(expected, tol) is not None
        stamp = self.node.get_clock().now().to_msg()
        if self._pub_cmd is None or self._pub_pose is None:
            raise RunError(f'cannot command {label}: not homed in this run (RosRig.home)')
        if joints is not None:
            self._pub_cmd.publish(conversions.joint_state(stamp, joints))
        elif pose is not None:
            self._pub_pose.publish(conversions.pose_stamped(stamp, pose))

        def arrived():
            self._faults(label)
            st = d.status
            if st is not None and _count(st, names.DRIVER_KEY_REFUSED) > refused0 and \
                    str(st[2].get(names.DRIVER_KEY_LAST_COMMAND, '')).startswith('refused'):
                raise RunError(f'driver refused the move to {label}: '
                               f'{st[2][names.DRIVER_KEY_LAST_COMMAND]}')
            silent = time.monotonic() - max(d.js_time, t0)
            if silent > self._silence():
                raise RunError(f'no joint_states from {self.driver} for {silent:.1f} s while '
                               f'moving to {label} (is the driver running?)')
            if d.js_seq == seq0 or (there and _handled(d.status) <= handled0):
                return None
            return self._at_rest(expected, tol)

        def late() -> str:
            age = time.monotonic() - d.js_time
            if age > 1.0:
                return (f'arrival at {label}: no joint_states from {self.driver} for '
                        f'{age:.1f} s (is the driver running?)')
            return f'arrival at {label}: joint_states at {d.js_q} rad, target {expected} rad'

        q = self.wait(arrived, max(deadline - time.monotonic(), 0.0), late)
        # the settling of the next reading counts from the instant the robot was at rest there
        self._arrived_at = d.js_stamp
        return q

    def wait_at_rest(self, target: np.ndarray | None, tol: float, timeout: float,
                     label: str, period: float = 0.0) -> np.ndarray:
        def rest():
            self._geometry_check(label)   # else a changed home never looks like home
            return self._at_rest(target, tol, period)
        return self.wait(rest, timeout, label)

    def resting(self, target: np.ndarray, tol: float) -> bool:
        with self.d.cond:
            return self._at_rest(target, tol) is not None

    def sample(self, spec: SampleSpec, deadline: float, label: str) -> sampling.Reading:
        d = self.d
        now = self.node.get_clock().now().nanoseconds * 1e-9
        # after a move: from the stamp of the joint state that showed the robot at rest (the
        # samples carry the instant they measured); else (a repeat, home) from now
        since = self._arrived_at if self._arrived_at is not None else now
        self._arrived_at = None
        start = min(since, now) + spec.delay
        window = sampling.SampleWindow(start, spec.count, mad_k=spec.mad_k,
                                       max_abs=spec.max_reading)
        with d.cond:
            d.window = window
            opened = time.monotonic() + spec.delay
        timeout = spec.sample_timeout

        def sampled():
            self._faults(label)
            if window.done():
                # closed here, under the lock: a sample arriving after this one would change
                # the outlier test of what was judged enough
                d.window = None
                return True
            now = time.monotonic()
            silent = now - max(d.js_time, opened)
            if silent > self._silence():
                raise RunError(f'no joint_states from {self.driver} for {silent:.1f} s at '
                               f'{label} (is the driver running?)')
            quiet = now - max(d.window_time, opened)
            if quiet > timeout:
                if now - d.meas_time < timeout:
                    raise RunError(
                        f'samples from {self.interferometer} at {label} stay stamped before '
                        f'the point was reached ({window.early} stale, none new for '
                        f'{quiet:.2f} s): its ground truth is old (is the driver running?)')
                beam = (d.diag or (0, {}))[1].get(names.DIAG_BEAM, 'unknown')
                raise RunError(f'no samples from {self.interferometer} for {quiet:.2f} s at '
                               f'{label} (is it running? beam: {beam})')
            return None

        try:
            self.wait(sampled, max(deadline - time.monotonic(), 0.0),
                      lambda: f'{spec.count} valid samples at {label} ({len(window.raw)} so far)',
                      joints=False)
        finally:
            with d.cond:
                d.window = None
        try:
            return window.reading()
        except sampling.SamplingError as exc:
            raise RunError(f'no valid reading at {label}: {exc}') from None

    def pause(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        self.wait(lambda: time.monotonic() >= end, seconds + 1.0, 'settling')

    def _faults(self, label: str) -> None:
        """check_faults under the lock."""
        self._geometry_check(label)
        diag = self.d.diag
        fault = None if diag is None else \
            rules.sensor_fault(diag[0] == DiagnosticStatus.ERROR, diag[1], self._epoch, label)
        if fault is not None:
            raise fault

    def check_faults(self, label: str) -> None:
        with self.d.cond:
            self._faults(label)

    def _geometry_check(self, label: str) -> None:
        fault = rules.geometry_fault(self._expected, self.d.status_geometry, self.driver, label)
        if fault is not None:
            raise fault

    def _check_commanders(self, label: str) -> None:
        now = time.monotonic()
        if now - self._commanders_checked < GRAPH_CHECK_PERIOD:
            return
        self._commanders_checked = now
        others = self._other_commanders()
        # two runs that started unseen by each other: the one with the larger name yields
        if others and self.node.get_fully_qualified_name() > min(others):
            raise RunError(f'another node ({", ".join(others)}) started commanding '
                           f'{self.joint_command_topic} at {label}; stopped so that the two '
                           'never interleave')

    def confirm_no_break(self) -> None:
        d = self.d
        with d.cond:
            last = d.meas_time
        self.wait(lambda: d.diag if d.diag and d.diag[2] > last else None, DIAGNOSTICS_TIMEOUT,
                  f'fresh diagnostics from {self.interferometer}')
        self.check_faults('the end of the measurements')

    def expect_geometry(self, geometry: dict[str, list[float]] | None) -> None:
        with self.d.cond:
            self._expected = None if geometry is None else rules.geometry(geometry)

    def set_geometry(self, values: dict[str, Any]) -> str | None:
        msgs = [_parameter(n, v).to_parameter_msg() for n, v in values.items()]
        # not cancellable: a write once sent must be answered, so that the outcome is known
        res = self.call(self._dset, SetParametersAtomically.Request(parameters=msgs),
                        self.waits.service, f'the parameter service of {self.driver}',
                        cancellable=False)
        return None if res.result.successful else (res.result.reason or 'refused, no reason')

    def read_geometry(self, names_: list[str]) -> dict[str, list[float]]:
        got = self.get_params(self._dget, names_, f'the driver {self.driver}')
        return {n: [float(x) for x in got.get(n, [])] for n in names_}

    def wait_geometry_shown(self, geometry: dict[str, list[float]]) -> None:
        want = rules.geometry(geometry)
        self.wait(lambda: self.d.status_geometry is None or self.d.status_geometry == want,
                  self.waits.service, f'the status of {self.driver} to show the adopted '
                  'parameters')

    def stop(self) -> None:
        """Ask the driver to stop; wait for its answer the service timeout, or only
        STOP_WAIT_SILENT s when its joint_states have gone silent (a killed driver's service
        stays discovered for its DDS lease, and would only hold the failure up)."""
        if not self._stop.service_is_ready():
            return
        future = self._stop.call_async(Trigger.Request())
        done = threading.Event()
        future.add_done_callback(lambda f: done.set())
        with self.d.cond:
            silent = time.monotonic() - self.d.js_time > self._silence()
        done.wait(min(self.waits.service, STOP_WAIT_SILENT) if silent else self.waits.service)

    def rejected_messages(self) -> dict[str, int]:
        with self.d.cond:
            return {k: v - self._bad0.get(k, 0) for k, v in self.d.bad.items()}

    def sensor_status(self) -> DiagStatus | None:
        with self.d.cond:
            msg = self.d.diag_msg
        if msg is None:
            return None
        return DiagStatus(msg.name, status_level(msg), msg.message,
                            conversions.diagnostic_values(msg), msg.hardware_id)


def _count(status: tuple | None, key: str) -> int:
    """A counter of the driver's ``~/status`` as last received (0 before any)."""
    return int(status[2].get(key, 0)) if status else 0


def _handled(status: tuple | None) -> int:
    """The commands the driver's ``~/status`` has counted, accepted or refused."""
    return _count(status, names.DRIVER_KEY_ACCEPTED) + _count(status, names.DRIVER_KEY_REFUSED)


def _parameter(name: str, value: Any) -> Parameter:
    """A driver parameter of the adoption set, typed as the driver declares it."""
    if isinstance(value, str):
        return Parameter(name, Parameter.Type.STRING, value)
    if isinstance(value, (int, float)):
        return Parameter(name, Parameter.Type.DOUBLE, float(value))
    return Parameter(name, Parameter.Type.DOUBLE_ARRAY, [float(x) for x in value])

