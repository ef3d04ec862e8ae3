"""ROS 2 node ``interferometer``: the simulated two-beam laser interferometer.

Thin: the measurement model and the beam state live in ``interferometer_model``. It reads the
plant's true end point on ``sim/ground_truth`` (simulated sensors only) and publishes
``measured_position`` at ``rate``; see docs/CONTRACT.md.

Time: a sample measures the newest ground truth received and carries that ground truth's stamp
(the simulation instant the driver describes), not the time it is published, so a sample is
never dated later than the position it shows however late it leaves (load, high time_scale).
``~/zero`` zeroes on a ground truth stamped at or after the request (it waits up to
``ZERO_TIMEOUT``), never on the last one received, which a busy executor may have taken from
its queue long after it was sent (the driver and this node share one ROS clock).

The beams see the rig's frame rotation: ``sim_profile``'s ``frame_rotation`` (when a profile is
given) plus ``beam_misalignment``. Pass the driver's ``sim_profile`` to both nodes to simulate a
profile's rotation.
"""

from __future__ import annotations

import time
from typing import Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from rclpy.time import Time
from std_srvs.srv import Trigger

from fivebar_driver import params
from fivebar_driver.interferometer_model import InterferometerConfig, InterferometerModel
from fivebar_driver.node_common import (
    NO_EVENTS_PUB,
    NO_EVENTS_SUB,
    StartupError,
    declare,
    run,
    value,
)
from fivebar_driver.profiles import ProfileError, load_profile
from fivebar_interfaces_py import conversions, measurement, names, qos

SUMMARY = ('interferometer: simulated two-beam laser interferometer reading sim/ground_truth.\n'
           'Topics: measured_position (pub, frame interferometer, m), /diagnostics (pub); '
           'sim/ground_truth (sub). Services: ~/zero, ~/interrupt_beam.')
#: Ground truth older than this (wall s) is not measured: the driver is gone.
GROUND_TRUTH_TIMEOUT = 2.0
#: Wall time (s) ~/zero waits for a ground truth stamped after the request (the driver's
#: slowest publish_rate is 1 Hz).
ZERO_TIMEOUT = 2.0
DIAGNOSTICS_PERIOD = 1.0  # s; also published on every change


class InterferometerNode(Node):
    def __init__(self) -> None:
        super().__init__(names.INTERFEROMETER_NODE)
        declare(self, params.INTERFEROMETER_PARAMS)
        self.frame_rotation = 0.0
        profile = value(self, names.P_SIM_PROFILE)
        if profile:
            try:
                self.frame_rotation = load_profile(profile).frame_rotation
            except ProfileError as exc:
                raise StartupError(str(exc)) from None
        reason = params.check_interferometer_write({n: value(self, n) for n in
                                               (names.P_MODE, names.P_NOISE_SIGMA)})
        if reason:
            raise StartupError(reason)
        seed = value(self, names.P_SEED)
        self.model = InterferometerModel(self._config(), None if seed < 0 else seed)
        self.model.set_blocked(value(self, names.P_BEAM_INTERRUPTED))
        self.samples = 0
        self.truth: np.ndarray | None = None
        self.truth_stamp = None            # builtin_interfaces/Time of self.truth
        self.truth_time = -np.inf
        self._zero_waiters: list[tuple[int, Future]] = []   # (request time ns, future)
        self._last_diag = None

        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.pub = self.create_publisher(PointStamped, names.MEASURED_POSITION, qos.SENSOR,
                                         event_callbacks=NO_EVENTS_PUB)
        self.pub_diag = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, qos.STATE,
                                              event_callbacks=NO_EVENTS_PUB)
        self.create_subscription(PointStamped, names.SIM_GROUND_TRUTH, self._on_truth,
                                 qos.SENSOR, event_callbacks=NO_EVENTS_SUB)
        # the zero answer waits for the next ground truth: it must not hold the default group
        self.create_service(Trigger, names.ZERO, self._on_zero,
                            callback_group=ReentrantCallbackGroup())
        self.create_service(Trigger, names.INTERRUPT_BEAM, self._on_interrupt)
        self.timer = None
        self._start_timer()
        self.create_timer(DIAGNOSTICS_PERIOD, lambda: self._publish_diagnostics(force=True))
        self._publish_diagnostics(force=True)
        self.get_logger().info(
            f'ready: mode {self.model.config.mode}, rate {value(self, names.P_RATE):g} Hz, '
            f'rotation {self.model.config.rotation:g} rad')

    def _config(self) -> InterferometerConfig:
        return InterferometerConfig(
            mode=value(self, names.P_MODE),
            noise_sigma=tuple(value(self, names.P_NOISE_SIGMA)),
            resolution=value(self, names.P_RESOLUTION),
            rotation=self.frame_rotation + value(self, names.P_MISALIGNMENT))

    def _start_timer(self) -> None:
        if self.timer is not None:
            self.destroy_timer(self.timer)
        self.timer = self.create_timer(1.0 / value(self, names.P_RATE), self._sample)

    # -- parameters ------------------------------------------------------------------------
    def _check_parameters(self, parameters: Sequence[Parameter]) -> SetParametersResult:
        reason = params.check_interferometer_write({p.name: p.value for p in parameters})
        return SetParametersResult(successful=reason is None, reason=reason or '')

    def _apply_parameters(self, parameters: Sequence[Parameter]) -> None:
        changed = {p.name for p in parameters}
        self.model.reconfigure(self._config())
        if names.P_BEAM_INTERRUPTED in changed:
            self.model.set_blocked(value(self, names.P_BEAM_INTERRUPTED))
        if names.P_RATE in changed:
            self._start_timer()
        self._publish_diagnostics()

    # -- data ------------------------------------------------------------------------------
    def _on_truth(self, msg: PointStamped) -> None:
        try:
            xy = conversions.point_xy(msg)
        except ValueError:
            return
        was_fresh = self._truth_fresh()
        self.truth, self.truth_stamp, self.truth_time = xy, msg.header.stamp, time.monotonic()
        self.model.observe(xy)
        if self._zero_waiters:
            stamp = Time.from_msg(msg.header.stamp).nanoseconds
            for asked, w in self._zero_waiters:
                if stamp >= asked and not w.done():
                    w.set_result(xy)
        if not was_fresh:
            self._publish_diagnostics()

    def _truth_fresh(self) -> bool:
        return self.truth is not None and \
            time.monotonic() - self.truth_time < GROUND_TRUTH_TIMEOUT

    def _sample(self) -> None:
        if not self._truth_fresh():
            self._publish_diagnostics()
            return
        reading = self.model.read(self.truth)
        if reading is None:
            return
        # stamped when the measured position was true, not when it is sent
        self.pub.publish(conversions.point_stamped(self.truth_stamp, reading,
                                                   names.INTERFEROMETER_FRAME))
        self.samples += 1

    async def _on_zero(self, request: Trigger.Request,
                       response: Trigger.Response) -> Trigger.Response:
        # zero where the robot is now: on a ground truth of now or later, not the last one taken
        waiter = Future()
        entry = (self.get_clock().now().nanoseconds, waiter)
        self._zero_waiters.append(entry)

        def expire() -> None:
            if not waiter.done():
                waiter.set_result(None)

        timer = self.create_timer(ZERO_TIMEOUT, expire, callback_group=ReentrantCallbackGroup())
        try:
            point = await waiter
        finally:
            timer.cancel()
            self.destroy_timer(timer)
            self._zero_waiters.remove(entry)
        if point is None:
            response.success = False
            response.message = (f'cannot zero: no ground truth on {names.SIM_GROUND_TRUTH} '
                                f'stamped after the request within {ZERO_TIMEOUT:g} s')
            self.get_logger().error(response.message)
            return response
        if value(self, names.P_BEAM_INTERRUPTED):
            self.set_parameters([Parameter(names.P_BEAM_INTERRUPTED, value=False)])
        self.model.zero(point)
        response.success = True
        # never the zero point itself: it is ground truth, which the calibration must not see
        response.message = f'zeroed: zero_epoch {self.model.zero_epoch}'
        self.get_logger().info(response.message)
        self._publish_diagnostics()
        return response

    def _on_interrupt(self, request: Trigger.Request,
                      response: Trigger.Response) -> Trigger.Response:
        self.model.interrupt()
        response.success = True
        response.message = 'beam interrupted: no samples until ~/zero'
        self.get_logger().warning(response.message)
        self._publish_diagnostics()
        return response

    # -- diagnostics -----------------------------------------------------------------------
    def _publish_diagnostics(self, force: bool = False) -> None:
        m = self.model
        values = {
            'mode': m.config.mode,
            'zeroed': 'true' if m.zeroed else 'false',
            'beam': 'ok' if m.valid else 'interrupted',
            'zero_epoch': m.zero_epoch,
            'samples_published': self.samples,
            'rotation': float(m.config.rotation),
            'noise_sigma': [float(x) for x in m.config.noise_sigma],
            'resolution': float(m.config.resolution),
        }
        if not m.valid:
            level = DiagnosticStatus.ERROR
            message = ('beam interrupted' if m.beam_blocked else 'count lost after a beam '
                       'interruption') + ': no samples until ~/zero'
        elif not self._truth_fresh():
            level, message = DiagnosticStatus.WARN, f'no ground truth on {names.SIM_GROUND_TRUTH}'
        elif m.config.mode == measurement.DISPLACEMENT and not m.zeroed:
            level, message = DiagnosticStatus.WARN, 'not zeroed: counting from power-on'
        else:
            level, message = DiagnosticStatus.OK, 'measuring'
        key = (level, message, tuple(str(v) for k, v in values.items()
                                     if k != 'samples_published'))
        if key == self._last_diag and not force:
            return
        self._last_diag = key
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [conversions.diagnostic_status(self.get_fully_qualified_name(), level,
                                                    message, values, 'fivebar')]
        self.pub_diag.publish(msg)


def main(args: Sequence[str] | None = None) -> int:
    return run(args, 'interferometer', SUMMARY, params.INTERFEROMETER_PARAMS, InterferometerNode)


if __name__ == '__main__':
    raise SystemExit(main())
