"""The driver node's wiring of the calibration it runs on: identity, slip record and lease.

Thin, like the node: what a set means lives in ``calibration_record`` and ``params``, the lease
state machine in ``lease.CalibrationLease``, the slip in ``controller`` / ``index_slip``. Here:

* the pre-set callback: a geometry write without ``calibration_id`` also sets 'manual' and
  clears the record, in the same atomic set (so ``ros2 param get`` shows it too); it notes the
  leased parameters' values before the set;
* a record written alone while the present homing's index slip stands
  (``index_slip.record_write``): cleared, the calibration is dropped (the nominal geometry and
  no record added to the same set, ``dropped`` saying why until the next geometry write);
  one that contradicts the slip is refused (``check``, from the node's on-set callback);
* after a set: the record and the slip policy to the controller, a lease started or superseded;
* ``~/confirm_calibration`` and the lease timer: on expiry every leased parameter is put back
  through the node's own ``set_parameters_atomically`` (checked and applied like any write, the
  parameter services then answer the reverted values), with a WARN saying why.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

from rclpy.parameter import Parameter
from rclpy.timer import Timer
from std_srvs.srv import Trigger

from fivebar_driver.control import calibration_record, index_slip, params
from fivebar_driver.control.controller import Controller
from fivebar_driver.control.lease import CalibrationLease
from fivebar_interfaces_py.contract import names
from fivebar_interfaces_py.contract.names import JOINT_NAMES
from fivebar_interfaces_py.runtime.parameters import typed_parameter


class DriverHost(Protocol):
    """What the wiring uses of its driver node: the node's controller, parameter values and
    bounds, its status and command record, and rclpy's Node calls (the node is an rclpy Node)."""

    controller: Controller
    bounds: params.GeometryBounds

    def value(self, name: str) -> Any: ...

    def publish_status(self) -> None: ...

    def record_command(self, what: str, reason: str | None, accepted_text: str = '',
                       next_cycle: bool = False) -> None: ...

    def get_logger(self) -> Any: ...

    def add_pre_set_parameters_callback(self, callback: Callable) -> None: ...

    def create_service(self, srv_type: Any, name: str, callback: Callable) -> Any: ...

    def create_timer(self, period: float, callback: Callable) -> Timer: ...

    def destroy_timer(self, timer: Timer) -> bool: ...

    def set_parameters(self, parameter_list: list[Parameter]) -> Any: ...

    def set_parameters_atomically(self, parameter_list: list[Parameter]) -> Any: ...

#: s between checks of a pending lease (the status counts down in whole seconds).
LEASE_POLL = 0.05


def parameters(values: dict[str, Any]) -> list[Parameter]:
    return [typed_parameter(n, v) for n, v in values.items()]


class CalibrationWiring:
    """Identity, record and lease of one driver node (created by the node, after its
    controller, before its own on-set / post-set callbacks are added)."""

    def __init__(self, node: DriverHost, clock: Callable[[], float] = time.monotonic):
        self.node = node
        self.clock = clock
        self.lease = CalibrationLease()
        self.timer: Timer | None = None
        self.reverting = False
        self._before: dict[str, Any] = {}
        self._duration = 0.0
        self._revert_blocked = ''
        #: why the calibration was dropped (an index slip, its record cleared); '' = it was not
        #: or a geometry write came since. ``_dropping``: the set in progress drops it.
        self.dropped = ''
        self._dropping = ''
        c = node.controller
        c.slip_policy = node.value(names.P_INDEX_SLIP_POLICY)
        c.set_switch_record(calibration_record.record_of(
            node.value(names.P_CALIBRATION_SWITCH_TO_INDEX)))
        node.add_pre_set_parameters_callback(self._pre_set)
        node.create_service(Trigger, names.CONFIRM_CALIBRATION, self._on_confirm)

    # -- parameter sets --------------------------------------------------------------------
    def _pre_set(self, parameter_list: list[Parameter]) -> list[Parameter]:
        self._dropping = ''
        if self.reverting:
            return parameter_list
        self._before = {n: self.node.value(n) for n in params.LEASED}
        changes = {p.name: p.value for p in parameter_list}
        extra: dict[str, Any] = {}
        action, why = self.record_verdict(changes)
        if action == index_slip.DROP:
            # the calibration no longer describes the robot: nominal values, in the same set
            b = self.node.bounds
            extra = calibration_record.dropped(changes, {
                names.P_HOME_POSITION: list(b.nominal_home),
                names.P_LINK_LENGTHS: list(b.nominal_lengths), names.P_LINK_LENGTHS_EXTENDED: []})
            self._dropping = why
        extra.update(calibration_record.manual_additions({**changes, **extra}))
        return [*parameter_list, *parameters(extra)]

    def record_verdict(self, changes: dict[str, Any]) -> tuple[str, str]:
        """``index_slip.record_write`` of a set (KEEP for any set but a record written alone)."""
        if not calibration_record.record_only(changes):
            return index_slip.KEEP, ''
        c = self.node.controller
        return index_slip.record_write(
            c.standing_slip, calibration_record.record_of(
                changes[names.P_CALIBRATION_SWITCH_TO_INDEX]),
            c.switch_to_index, c.index_spacing, JOINT_NAMES)

    def check(self, changes: dict[str, Any]) -> str | None:
        """On-set: why a set is refused for what it would make the driver forget, or None."""
        action, why = self.record_verdict(changes)
        return f'{names.P_CALIBRATION_SWITCH_TO_INDEX}: {why}' \
            if action == index_slip.REFUSE else None

    def after_set(self, parameter_list: Sequence[Parameter]) -> None:
        """Post-set: the record and policy to the controller; a lease started or ended."""
        changes = {p.name: p.value for p in parameter_list}
        c, log = self.node.controller, self.node.get_logger()
        if names.P_INDEX_SLIP_POLICY in changes:
            c.slip_policy = changes[names.P_INDEX_SLIP_POLICY]
        if names.P_CALIBRATION_SWITCH_TO_INDEX in changes:
            note = c.set_switch_record(calibration_record.record_of(
                changes[names.P_CALIBRATION_SWITCH_TO_INDEX]))
            if self._dropping:
                log.warning(self._dropping)
            elif note:
                log.warning(f'calibration_switch_to_index changed: {note}')
        if calibration_record.changes_geometry(changes):
            self.dropped, self._dropping = self._dropping, ''
        if self.reverting or not calibration_record.changes_geometry(changes):
            return
        duration = calibration_record.lease_duration(changes)
        if duration > 0.0:
            self.lease.start(self._before, self.clock(), duration)
            self._duration = duration
            self._start_timer()
            log.info(f'calibration {changes.get(names.P_CALIBRATION_ID, "")!r} adopted on a '
                     f'lease of {duration:g} s: call {names.CONFIRM_CALIBRATION} to keep it')
        elif self.lease.supersede():
            self._stop_timer()
            log.warning('pending calibration lease ended by a geometry write without a lease: '
                        'that write is permanent')

    # -- the lease -------------------------------------------------------------------------
    def _start_timer(self) -> None:
        if self.timer is None:
            self.timer = self.node.create_timer(LEASE_POLL, self._tick)

    def _stop_timer(self) -> None:
        if self.timer is not None:
            self.node.destroy_timer(self.timer)
            self.timer = None

    def _tick(self) -> None:
        previous = self.lease.due(self.clock())
        if previous is not None:
            self._revert(previous)
        self.node.publish_status()

    def _revert(self, previous: dict[str, Any]) -> None:
        self.reverting = True
        try:
            result = self.node.set_parameters_atomically(parameters(previous))
        finally:
            self.reverting = False
        if not result.successful:
            # moving or homing: put back once the robot is at rest (the next ticks)
            if result.reason != self._revert_blocked:
                self._revert_blocked = result.reason
                self.node.get_logger().warning(f'calibration lease expired; the revert waits: '
                                               f'{result.reason}')
            return
        self._revert_blocked = ''
        self.lease.reverted()
        self._stop_timer()
        self.node.get_logger().warning(
            f'calibration lease of {self._duration:g} s expired without '
            f'{names.CONFIRM_CALIBRATION}: put back {", ".join(previous)} as they were before '
            f'the adoption (calibration_id {previous.get(names.P_CALIBRATION_ID, "")!r})')

    def _on_confirm(self, request: Trigger.Request,
                    response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = self.lease.confirm(self.clock())
        if response.success:
            self._stop_timer()
            # permanent now: the parameter says so (0 = permanent), as after any unleased write
            self.reverting = True
            try:
                self.node.set_parameters([typed_parameter(names.P_CALIBRATION_LEASE, 0.0)])
            finally:
                self.reverting = False
            self.node.get_logger().info(response.message)
        self.node.record_command('confirm_calibration',
                                 None if response.success else response.message)
        return response

    def close(self) -> None:
        self._stop_timer()

    def status_values(self) -> dict[str, Any]:
        return calibration_record.status_values(self.node.controller, self.node.value,
                                                self.lease.text(self.clock()))
