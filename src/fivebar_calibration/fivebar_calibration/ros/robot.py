"""``RobotPort`` over ROS 2: the driver's topics, services and parameters.

What it reads is what a real driver gives (docs/CONTRACT.md): ``joint_states``, the driver's
``~/status``, services and parameters; never ``sim/``. ``link.RosLink`` keeps the newest data
and makes the waits and calls; this class gives them the meaning a run needs.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.srv import SetParametersAtomically
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from fivebar_calibration.rig import rules
from fivebar_calibration.rig.ports import Homing, RobotInfo, Waits
from fivebar_calibration.ros.link import GRAPH_CHECK_PERIOD, RosLink
from fivebar_calibration.states import RefusedError, RunError
from fivebar_interfaces_py.contract import conversions, names, qos
from fivebar_interfaces_py.contract.naming import resolve
from fivebar_interfaces_py.runtime.parameters import typed_parameter

#: Wall time (s) the stop request of a failed run waits for the answer of a driver whose
#: joint_states have gone silent (killed: no answer will come).
STOP_WAIT_SILENT = 1.0


class RosRobot:
    """A run's robot port on the ROS link; see the module docstring."""

    def __init__(self, link: RosLink) -> None:
        self.link = link
        self._depth = 0   # sessions open (a rollback opens one inside the run's)

    @contextlib.contextmanager
    def session(self, waits: Waits) -> Iterator[None]:
        link = self.link
        outer = link.waits
        link.waits = waits
        if self._depth == 0 and link.pub_cmd is None:
            with link.d.cond:
                link.bad0 = dict(link.d.bad)
            link.expected, link.epoch = None, None
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
            if self._depth:
                link.waits = outer
            else:
                self._close()

    def _take_command_channels(self) -> None:
        """The run's joint_command and target_pose publishers, created once the checks before
        motion passed (a run refused there never shows up as a commander of the driver, and
        another node's run does not yield to it); homing leaves DDS time to match them before
        the first command. Created from this thread while the executor spins: without event
        handlers (see qos.NO_EVENTS_PUB)."""
        link = self.link
        if link.pub_cmd is None:
            link.pub_cmd = link.node.create_publisher(
                JointState, link.joint_command_topic, qos.COMMAND,
                event_callbacks=qos.NO_EVENTS_PUB)
            link.pub_pose = link.node.create_publisher(
                PoseStamped, link.target_pose_topic, qos.COMMAND,
                event_callbacks=qos.NO_EVENTS_PUB)

    def _close(self) -> None:
        link = self.link
        for pub in (link.pub_cmd, link.pub_pose):
            if pub is not None:
                link.node.destroy_publisher(pub)
        link.pub_cmd = link.pub_pose = None

    def describe(self, waits: Waits) -> RobotInfo:
        link = self.link
        link.wait_for_clients(link.driver_clients, waits)
        self._check_free()   # first of all; again after the slow part
        d = link.get_params(link.dget, (*rules.DRIVER_PARAMS, *rules.RECORD_AND_LEASE),
                            f'the driver {link.driver}')
        if names.P_HOME_POSITION not in d or names.P_LINK_LENGTHS not in d:
            raise RefusedError(f'the driver {link.driver} has no {names.P_HOME_POSITION} / '
                               f'{names.P_LINK_LENGTHS} parameters')
        link.rate = float(d.get(names.P_PUBLISH_RATE) or 0.0)
        self._check_free()
        return rules.robot_info(link.driver, d)

    def _check_free(self) -> None:
        link = self.link
        d = link.d
        # the driver is judged from its present life. Silent (killed; restarted, but not yet
        # heard): its joint states first, up to the discovery timeout. Then a status from
        # before they came back after a gap is the last word of its predecessor (the new
        # driver's latched status may still be on its way): it says nothing about it now.
        try:
            link.wait(lambda: time.monotonic() - d.js_time <= link.silence(),
                      link.waits.discovery, f'joint_states from {link.driver}')
        except RunError:
            raise RefusedError(f'no joint_states from {link.driver} within '
                               f'{link.waits.discovery:g} s (is the driver running?)') from None
        with d.cond:
            status = d.status if d.status_time >= d.js_resumed else None
        state = status[2].get(names.DRIVER_KEY_STATE) if status is not None else None
        if state in (names.STATE_MOVING, names.STATE_HOMING):
            raise RefusedError(f'the driver {link.driver} is busy ({state}): another client is '
                               'using it')
        others = self._other_commanders()
        if others:
            raise RefusedError(f'another node ({", ".join(others)}) is commanding '
                               f'{link.joint_command_topic}; calibrations of one driver never '
                               'interleave')

    def _other_commanders(self) -> list[str]:
        node = self.link.node
        me = node.get_fully_qualified_name()
        out = []
        for info in node.get_publishers_info_by_topic(self.link.joint_command_topic):
            fqn = resolve(info.node_namespace or '/', info.node_name)
            if fqn != me:
                out.append(fqn)
        return out

    def home(self) -> Homing:
        link = self.link
        self._take_command_channels()
        with link.d.cond:
            seq = link.d.status_seq
        res = link.call(link.home_client, Trigger.Request(), link.waits.home,
                        f'homing of {link.driver}')
        if not res.success:
            raise RunError(f'driver refused homing: {res.message}')
        status = self._homed_status(seq, res.message)
        return Homing(res.message, rules.status_switch_to_index(status),
                      rules.status_record_d0(status))

    def _homed_status(self, seq: int, answer: str) -> dict[str, str]:
        """The first ~/status sent after the homing began that shows the robot homed (and,
        when the homing answer states them, the same switch-to-index distances: topic and
        service answer are not ordered)."""
        said = rules.answer_switch_to_index(answer)
        d = self.link.d

        def shown():
            st = d.status
            if st is None or d.status_seq <= seq or \
                    st[2].get(names.DRIVER_KEY_HOMED) != names.FLAG_TRUE or \
                    st[2].get(names.DRIVER_KEY_STATE) == names.STATE_HOMING:
                return None
            got = rules.status_switch_to_index(st[2])
            agree = said is None or np.allclose(got, said, rtol=0.0,
                                                atol=rules.ANSWER_RESOLUTION)
            return dict(st[2]) if agree else None
        return self.link.wait(shown, self.link.waits.service,
                              f'the status of {self.link.driver} after homing '
                              '(switch_to_index)')

    def confirm_calibration(self) -> str | None:
        link = self.link
        # not cancellable: a confirmation once sent must be answered, so that the outcome is
        # known (a cancel arriving now is acted on by the rollback that follows)
        res = link.call(link.confirm_client, Trigger.Request(), link.waits.service,
                        f'the confirmation service of {link.driver}', cancellable=False)
        return None if res.success else (res.message or 'refused, no reason')

    def move(self, joints: np.ndarray | None, pose: np.ndarray | None, expected: np.ndarray,
             tol: float, deadline: float, label: str) -> np.ndarray:
        link = self.link
        d = link.d
        t0 = time.monotonic()
        self._check_commanders(label)
        with d.cond:
            link.faults(label)
            seq0 = d.js_seq
            refused0 = _count(d.status, names.DRIVER_KEY_REFUSED)
            handled0 = _handled(d.status)
            # the driver tells what became of a command in the status after the next cycle's
            # joint states: a robot that rests at the target already shows no move, only the
            # status can tell that the command was taken (else a refusal would pass unseen)
            there = link.at_rest(expected, tol) is not None
        stamp = link.node.get_clock().now().to_msg()
        if link.pub_cmd is None or link.pub_pose is None:
            raise RunError(f'cannot command {label}: not homed in this run (RosRobot.home)')
        if joints is not None:
            link.pub_cmd.publish(conversions.joint_state(stamp, joints))
        elif pose is not None:
            link.pub_pose.publish(conversions.pose_stamped(stamp, pose))

        def arrived():
            link.faults(label)
            st = d.status
            if st is not None and _count(st, names.DRIVER_KEY_REFUSED) > refused0 and \
                    str(st[2].get(names.DRIVER_KEY_LAST_COMMAND, '')).startswith('refused'):
                raise RunError(f'driver refused the move to {label}: '
                               f'{st[2][names.DRIVER_KEY_LAST_COMMAND]}')
            silent = time.monotonic() - max(d.js_time, t0)
            if silent > link.silence():
                raise RunError(f'no joint_states from {link.driver} for {silent:.1f} s while '
                               f'moving to {label} (is the driver running?)')
            if d.js_seq == seq0 or (there and _handled(d.status) <= handled0):
                return None
            return link.at_rest(expected, tol)

        def late() -> str:
            age = time.monotonic() - d.js_time
            if age > 1.0:
                return (f'arrival at {label}: no joint_states from {link.driver} for '
                        f'{age:.1f} s (is the driver running?)')
            return f'arrival at {label}: joint_states at {d.js_q} rad, target {expected} rad'

        q = link.wait(arrived, max(deadline - time.monotonic(), 0.0), late)
        # the settling of the next reading counts from the instant the robot was at rest there
        link.arrived_at = d.js_stamp
        return q

    def wait_at_rest(self, target: np.ndarray | None, tol: float, timeout: float,
                     label: str, period: float = 0.0, settle: float = 0.0) -> np.ndarray:
        link = self.link

        def rest():
            link.geometry_check(label)   # else a changed home never looks like home
            return link.at_rest(target, tol, period)
        q = link.wait(rest, timeout, label)
        if settle > 0.0:
            end = time.monotonic() + settle
            link.wait(lambda: time.monotonic() >= end, settle + 1.0, 'settling')
        return q

    def check_faults(self, label: str) -> None:
        with self.link.d.cond:
            self.link.geometry_check(label)

    def _check_commanders(self, label: str) -> None:
        link = self.link
        now = time.monotonic()
        if now - link.commanders_checked < GRAPH_CHECK_PERIOD:
            return
        link.commanders_checked = now
        others = self._other_commanders()
        # two runs that started unseen by each other: the one with the larger name yields
        if others and link.node.get_fully_qualified_name() > min(others):
            raise RunError(f'another node ({", ".join(others)}) started commanding '
                           f'{link.joint_command_topic} at {label}; stopped so that the two '
                           'never interleave')

    def hold_geometry(self, geometry: dict[str, list[float]] | None) -> None:
        link = self.link
        if geometry is None:
            with link.d.cond:
                link.expected = None
            return
        got = link.get_params(link.dget, list(geometry), f'the driver {link.driver}')
        problem = rules.geometry_mismatch(geometry, got)
        if problem:
            raise RunError(f'the driver reports {problem}')
        want = rules.geometry(geometry)
        with link.d.cond:
            link.expected = want
        link.wait(lambda: link.d.status_geometry is None or link.d.status_geometry == want,
                  link.waits.service, f'the status of {link.driver} to show the adopted '
                  'parameters')

    def set_geometry(self, values: dict[str, Any]) -> str | None:
        link = self.link
        msgs = [typed_parameter(n, v).to_parameter_msg() for n, v in values.items()]
        # not cancellable: a write once sent must be answered, so that the outcome is known
        res = link.call(link.dset, SetParametersAtomically.Request(parameters=msgs),
                        link.waits.service, f'the parameter service of {link.driver}',
                        cancellable=False)
        return None if res.result.successful else (res.result.reason or 'refused, no reason')

    def stop(self) -> None:
        """Ask the driver to stop; wait for its answer the service timeout, or only
        STOP_WAIT_SILENT s when its joint_states have gone silent (a killed driver's service
        stays discovered for its DDS lease, and would only hold the failure up)."""
        link = self.link
        if not link.stop_client.service_is_ready():
            return
        future = link.stop_client.call_async(Trigger.Request())
        done = threading.Event()
        future.add_done_callback(lambda f: done.set())
        with link.d.cond:
            silent = time.monotonic() - link.d.js_time > link.silence()
        done.wait(min(link.waits.service, STOP_WAIT_SILENT) if silent else link.waits.service)


def _count(status: tuple | None, key: str) -> int:
    """A counter of the driver's ``~/status`` as last received (0 before any)."""
    return int(status[2].get(key, 0)) if status else 0


def _handled(status: tuple | None) -> int:
    """The commands the driver's ``~/status`` has counted, accepted or refused."""
    return _count(status, names.DRIVER_KEY_ACCEPTED) + _count(status, names.DRIVER_KEY_REFUSED)

