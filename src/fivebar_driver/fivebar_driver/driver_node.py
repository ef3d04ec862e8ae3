"""ROS 2 node ``fivebar_driver``: wires the controller and the simulated motors to topics.

Thin: the states, command checks and trajectories live in ``controller``, the motors in
``backend``, the parameter checks in ``params``. See docs/CONTRACT.md for the interface.
"""

from __future__ import annotations

import math
import time
from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from fivebar_driver import params
from fivebar_driver.backend import BackendConfig, SimulatedMotorBackend
from fivebar_driver.controller import (
    HOMING,
    IDLE,
    MOVING,
    UNHOMED,
    Controller,
    HomingResult,
    Limits,
)
from fivebar_driver.node_common import (
    NO_EVENTS_PUB,
    NO_EVENTS_SUB,
    StartupError,
    declare,
    run,
    value,
)
from fivebar_driver.profiles import ProfileError, load_profile
from fivebar_interfaces_py import conversions, kinematics, names, qos

SUMMARY = ('fivebar_driver: simulated five-bar robot driver (incremental encoders, 64-index '
           'homing, trapezoidal moves).\nTopics: joint_states, corrected_pose, sim/ground_truth, '
           '~/status (pub); joint_command, target_pose (sub). Services: ~/home, ~/stop.')
LOOP_DIAGNOSTICS_PERIOD = 1.0  # s
LIMIT_PARAMS = (names.P_MAX_VELOCITY, names.P_MAX_ACCELERATION, names.P_JOINT_LOWER,
                names.P_JOINT_UPPER, names.P_SINGULARITY_MARGIN, names.P_INDEX_MARGIN,
                names.P_REFUSE_INDEX_RISK)


def _bool(flag: bool) -> str:
    return 'true' if flag else 'false'


class DriverNode(Node):
    def __init__(self) -> None:
        super().__init__(names.DRIVER_NODE)
        declare(self, params.DRIVER_PARAMS)
        self.bounds = params.GeometryBounds(
            tuple(value(self, names.P_NOMINAL_HOME)), tuple(value(self, names.P_NOMINAL_LENGTHS)),
            value(self, names.P_HOME_BOUND), value(self, names.P_LENGTH_BOUND))
        nominal = {names.P_HOME_POSITION: self.bounds.nominal_home,
                   names.P_LINK_LENGTHS: self.bounds.nominal_lengths,
                   names.P_LINK_LENGTHS_EXTENDED: []}
        reason = params.check_geometry(self._geometry_values(), self.bounds)
        if reason:
            # values given at start are checked as strictly as later writes
            self.get_logger().error(f'start values refused ({reason}); using nominal values')
            self._set_geometry(nominal)
        self.calibration_status = self._load_calibration_file(nominal)

        try:
            self.profile = load_profile(value(self, names.P_SIM_PROFILE))
        except ProfileError as exc:
            raise StartupError(str(exc)) from None
        cpr = value(self, names.P_COUNTS_PER_REV)
        n_index = value(self, names.P_INDEX_PER_REV)
        if cpr < 1 or n_index < 1 or cpr % n_index:
            raise StartupError('counts_per_revolution must be a positive multiple of '
                               'index_pulses_per_revolution')
        seed = value(self, names.P_SIM_SEED)
        self.backend = SimulatedMotorBackend(self.profile)
        self.backend.configure(BackendConfig(
            counts_per_revolution=cpr, index_per_revolution=n_index,
            switch_sigma=value(self, names.P_SWITCH_SIGMA),
            homing_velocity=value(self, names.P_HOMING_VELOCITY),
            seed=None if seed < 0 else seed))
        self.backend.activate()
        self.controller = Controller(self.backend, self._model(), self._limits(),
                                     2.0 * math.pi / n_index)

        self.last_command = 'none'
        self.accepted = self.refused = 0
        self._home_waiters: list[Future] = []
        self._cache_key = None
        self._cache = (np.zeros(2), np.zeros(2))
        self._plan_fk = None
        self._plan_poses = self._plan_truth = np.zeros((0, 2))
        zero = Time()
        self._msgs = (conversions.joint_state(zero, (0.0, 0.0)),
                      conversions.pose_stamped(zero, (0.0, 0.0)),
                      conversions.point_stamped(zero, (0.0, 0.0), names.BASE_FRAME))
        self._last_status = None

        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        pub = self._publisher
        self.pub_joints = pub(JointState, names.JOINT_STATES, qos.STATE)
        self.pub_pose = pub(PoseStamped, names.CORRECTED_POSE, qos.STATE)
        self.pub_truth = pub(PointStamped, names.SIM_GROUND_TRUTH, qos.STATE)
        self.pub_status = pub(DiagnosticStatus, names.DRIVER_STATUS, qos.LATCHED)
        self.pub_diag = pub(DiagnosticArray, names.DIAGNOSTICS, qos.STATE)
        self.create_subscription(JointState, names.JOINT_COMMAND, self._on_joint_command,
                                 qos.COMMAND, event_callbacks=NO_EVENTS_SUB)
        self.create_subscription(PoseStamped, names.TARGET_POSE, self._on_target_pose,
                                 qos.COMMAND, event_callbacks=NO_EVENTS_SUB)
        # the home answer waits for the control loop: it must not hold the loop's group
        self.create_service(Trigger, names.HOME, self._on_home,
                            callback_group=ReentrantCallbackGroup())
        self.create_service(Trigger, names.STOP, self._on_stop)
        self.timer = None
        self._rate = value(self, names.P_PUBLISH_RATE)
        self._time_scale = value(self, names.P_TIME_SCALE)
        self._cycles = 0
        self._last_stamp = None
        self._diag_mark = (time.monotonic(), 0)
        self._start_timer()
        self.create_timer(LOOP_DIAGNOSTICS_PERIOD, self._publish_loop_diagnostics)
        self._publish_status()
        self.get_logger().info(
            f'ready: profile {self.profile.name}, publish_rate '
            f'{value(self, names.P_PUBLISH_RATE):g} Hz, time_scale '
            f'{value(self, names.P_TIME_SCALE):g}; calibration_file: {self.calibration_status}; '
            'call ~/home before moving')

    def _publisher(self, msg_type, topic: str, profile):
        return self.create_publisher(msg_type, topic, profile, event_callbacks=NO_EVENTS_PUB)

    # -- parameters ------------------------------------------------------------------------
    def _geometry_values(self) -> dict:
        return {n: value(self, n) for n in params.GEOMETRY}

    def _set_geometry(self, values: dict) -> None:
        self.set_parameters_atomically([Parameter(n, Parameter.Type.DOUBLE_ARRAY, list(v))
                                        for n, v in values.items()])

    def _model(self) -> kinematics.FiveBarParams:
        g = self._geometry_values()
        return params.geometry_model(g[names.P_HOME_POSITION], g[names.P_LINK_LENGTHS],
                                     g[names.P_LINK_LENGTHS_EXTENDED])

    def _limits(self) -> Limits:
        return Limits(
            lower=np.array(value(self, names.P_JOINT_LOWER)),
            upper=np.array(value(self, names.P_JOINT_UPPER)),
            max_velocity=value(self, names.P_MAX_VELOCITY),
            max_acceleration=value(self, names.P_MAX_ACCELERATION),
            singularity_margin=value(self, names.P_SINGULARITY_MARGIN),
            index_margin=value(self, names.P_INDEX_MARGIN),
            refuse_index_risk=value(self, names.P_REFUSE_INDEX_RISK))

    def _load_calibration_file(self, nominal: dict) -> str:
        """Adopt the calibration file whole, or keep the start values and say why."""
        path = value(self, names.P_CALIBRATION_FILE)
        if not path:
            return 'none'
        try:
            found = params.load_calibration_file(
                path, params.section_names(self.get_name(), self.get_namespace()), self.bounds,
                self._geometry_values())
        except params.CalibrationFileError as exc:
            self.get_logger().error(f'calibration file not adopted: {exc}; running on '
                                    'nominal values')
            self._set_geometry(nominal)
            return f'error: {exc}; running on nominal values'
        self._set_geometry(found)
        self.get_logger().info(f'calibration file {path} adopted: {", ".join(found)}')
        return f'loaded {path}: {", ".join(found)}'

    def _check_parameters(self, parameters: Sequence[Parameter]) -> SetParametersResult:
        """On-set: validate only (no side effects); unknown names pass through."""
        changes = {p.name: p.value for p in parameters}
        state = self.controller.state
        busy = self.controller.busy_reason() if state in (HOMING, MOVING) else None
        current = {n: value(self, n) for n in (*params.GEOMETRY, names.P_JOINT_LOWER,
                                               names.P_JOINT_UPPER)}
        reason = params.check_driver_write(changes, current, self.bounds, busy,
                                           self.controller.reading.counts * self.controller.step)
        return SetParametersResult(successful=reason is None, reason=reason or '')

    def _apply_parameters(self, parameters: Sequence[Parameter]) -> None:
        """Post-set: adopt what was accepted, all at once."""
        changed = {p.name for p in parameters}
        if changed & set(params.GEOMETRY):
            self.controller.model = self._model()
            g = self._geometry_values()
            self.get_logger().info(
                'adopted ' + ', '.join(f'{n} = {g[n]}' for n in params.GEOMETRY if n in changed))
        if changed & set(LIMIT_PARAMS):
            self.controller.limits = self._limits()
        self._time_scale = value(self, names.P_TIME_SCALE)
        if names.P_PUBLISH_RATE in changed:
            self._rate = value(self, names.P_PUBLISH_RATE)
            self._start_timer()
        self._publish_status()

    # -- control loop ----------------------------------------------------------------------
    def _start_timer(self) -> None:
        if self.timer is not None:
            self.destroy_timer(self.timer)
        self.timer = self.create_timer(1.0 / self._rate, self._tick)

    def _tick(self) -> None:
        # fixed simulated step: a late tick slows the simulation instead of jumping it
        events = self.controller.update(self._time_scale / self._rate)
        stamp = self.get_clock().now().to_msg()
        c = self.controller
        q = c.believed()
        plan = c.plan
        if plan is not None and (c.state == MOVING or events):
            if plan.version != self._plan_fk:
                # the kinematics of the whole move in one vectorised call
                self._plan_poses = kinematics.forward(c.plan_believed(), c.model).values
                self._plan_truth = self.backend.ground_truth(plan.position)
                self._plan_fk = plan.version
            pose, truth = self._plan_poses[plan.index], self._plan_truth[plan.index]
        else:
            key = (q.tobytes(), self.backend.true_angles().tobytes(), c.model)
            if key != self._cache_key:
                # idle: kinematics only when something changed
                self._cache = (kinematics.forward(q, c.model).values,
                               self.backend.ground_truth())
                self._cache_key = key
            pose, truth = self._cache
        # messages are reused: building three new ones per cycle costs more than filling them
        js, ps, gt = self._msgs
        js.header.stamp = ps.header.stamp = gt.header.stamp = stamp
        js.position = q.tolist()
        js.velocity = c.velocity.tolist()
        ps.pose.position.x, ps.pose.position.y = float(pose[0]), float(pose[1])
        gt.point.x, gt.point.y = float(truth[0]), float(truth[1])
        self.pub_joints.publish(js)
        self.pub_pose.publish(ps)
        self.pub_truth.publish(gt)
        self._cycles += 1
        self._last_stamp = stamp
        for kind, result in events:
            if kind == 'homed':
                self._finish_home(result)
        if events:
            self._publish_status()

    # -- commands --------------------------------------------------------------------------
    def _record(self, what: str, reason: str | None, accepted_text: str = '') -> None:
        if reason:
            self.refused += 1
            self.last_command = f'refused: {what}: {reason}'
            self.get_logger().warning(f'{what} refused: {reason}')
        else:
            self.accepted += 1
            self.last_command = f'accepted: {what}{accepted_text}'
        self._publish_status()

    def _on_joint_command(self, msg: JointState) -> None:
        try:
            q = conversions.joint_positions(msg)
        except ValueError as exc:
            self._record(names.JOINT_COMMAND, str(exc))
            return
        reason = self.controller.move_joints(q)
        self._record(names.JOINT_COMMAND, reason,
                     f' to ({q[0]:.6f}, {q[1]:.6f}) rad')

    def _on_target_pose(self, msg: PoseStamped) -> None:
        try:
            xy = conversions.pose_xy(msg, names.BASE_FRAME)
        except ValueError as exc:
            self._record(names.TARGET_POSE, str(exc))
            return
        reason = self.controller.move_pose(xy)
        self._record(names.TARGET_POSE, reason, f' to ({xy[0]:.6f}, {xy[1]:.6f}) m')

    async def _on_home(self, request: Trigger.Request,
                       response: Trigger.Response) -> Trigger.Response:
        reason = self.controller.start_homing()
        self._record('home', reason)
        if reason:
            response.success, response.message = False, reason
            return response
        waiter = Future()
        self._home_waiters.append(waiter)
        result: HomingResult = await waiter
        response.success, response.message = result.success, result.message
        return response

    def _finish_home(self, result: HomingResult) -> None:
        # one call site per severity: rclpy refuses to change a call site's severity
        if result.success:
            self.get_logger().info(result.message)
        else:
            self.get_logger().error(result.message)
        if result.success and self.controller.index_risk:
            self.get_logger().warning('homed with an index-slip risk (refuse_index_risk false)')
        waiters, self._home_waiters = self._home_waiters, []
        for w in waiters:
            w.set_result(result)

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        was_homing = self.controller.state == HOMING
        response.message = self.controller.stop()
        response.success = True
        if was_homing:
            self._finish_home(HomingResult(False, 'homing aborted by ~/stop: not homed'))
        self.accepted += 1
        self.last_command = f'accepted: stop: {response.message}'
        self._publish_status()
        return response

    # -- status ----------------------------------------------------------------------------
    def _publish_loop_diagnostics(self) -> None:
        """Control-loop health on /diagnostics (1 Hz): lets a subscriber count what it lost.

        ``cycles`` is the number of joint_states (and corrected_pose) messages published so far,
        the last of them stamped ``last_stamp``.
        """
        now = time.monotonic()
        t0, n0 = self._diag_mark
        self._diag_mark = (now, self._cycles)
        rate = (self._cycles - n0) / (now - t0) if now > t0 else 0.0
        stamp = self._last_stamp
        level = DiagnosticStatus.OK if rate >= 0.95 * self._rate else DiagnosticStatus.WARN
        values = {
            'publish_rate': self._rate,
            'loop_rate': round(rate, 1),
            'cycles': self._cycles,
            'last_stamp': f'{stamp.sec}.{stamp.nanosec:09d}' if stamp else '',
            'state': self.controller.state,
        }
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [conversions.diagnostic_status(
            self.get_fully_qualified_name(), level, f'control loop {rate:.1f} Hz', values,
            'fivebar')]
        self.pub_diag.publish(msg)

    def _publish_status(self) -> None:
        c = self.controller
        g = self._geometry_values()
        values = {
            'state': c.state,
            'homed': _bool(c.state in (IDLE, MOVING)),
            'last_command': self.last_command,
            'commands_accepted': self.accepted,
            'commands_refused': self.refused,
            'switch_to_index': [float(x) for x in c.switch_to_index],
            'index_risk': _bool(c.index_risk),
            'home_position': [float(x) for x in g[names.P_HOME_POSITION]],
            'link_lengths': [float(x) for x in g[names.P_LINK_LENGTHS]],
            'link_lengths_extended': [float(x) for x in g[names.P_LINK_LENGTHS_EXTENDED]],
            'calibration_file_status': self.calibration_status,
            'sim_profile': self.profile.name,
        }
        level, message = DiagnosticStatus.OK, c.state
        if c.state == UNHOMED:
            level, message = DiagnosticStatus.WARN, 'not homed: call ~/home'
        if c.index_risk:
            level, message = DiagnosticStatus.WARN, f'{c.state}; index-slip risk'
        if self.calibration_status.startswith('error'):
            level, message = DiagnosticStatus.ERROR, f'{message}; calibration file not adopted'
        key = (level, message, tuple(map(str, values.values())))
        if key == self._last_status:
            return
        self._last_status = key
        self.pub_status.publish(conversions.diagnostic_status(
            self.get_fully_qualified_name(), level, message, values, 'fivebar'))


def main(args: Sequence[str] | None = None) -> int:
    return run(args, 'driver', SUMMARY, params.DRIVER_PARAMS, DriverNode)


if __name__ == '__main__':
    raise SystemExit(main())
