"""The driver node over the CANopen backend, in this process (a Context of its own, the executor
in a thread): a drive fault reaches ``~/status`` and the log, motion is refused with the
reason until ``~/reset_fault``. The simulated drives run in the node's process, so the test
injects the fault into them directly.
"""

from __future__ import annotations

import os
import threading

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rosutil import wait_until
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from fivebar_driver.nodes.common import spin_once_locked
from fivebar_driver.nodes.driver import DriverNode
from fivebar_interfaces_py.contract import conversions, names, qos

DRIVER = f'/{names.DRIVER_NODE}'


class InProcess:
    """The driver and a client node in one Context, spun by a thread joined at teardown, as
    ``node_common.run`` spins the driver: its loop (``ticker``) and its ``feed`` started, each
    callback under the loop's lock."""

    def __init__(self, domain: int, extra: dict | None = None):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        overrides = {names.P_BACKEND: names.BACKEND_CIA402, names.P_CAN_INTERFACE: 'virtual',
                     names.P_CAN_CHANNEL: f'driver-test-{os.getpid()}',
                     names.P_SIM_PROFILE: 'paper_experiment', names.P_TIME_SCALE: 50.0,
                     names.P_SIM_SEED: 1, **(extra or {})}
        self.driver = DriverNode(context=self.context, parameter_overrides=[
            Parameter(k, value=v) for k, v in overrides.items()])
        self.client = rclpy.create_node('cia402_test_client', context=self.context)
        self.status: list[DiagnosticStatus] = []
        self.client.create_subscription(DiagnosticStatus, f'{DRIVER}/status',
                                        self.status.append, qos.LATCHED)
        self.commands = self.client.create_publisher(JointState, names.JOINT_COMMAND,
                                                     qos.COMMAND)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.driver)
        self.executor.add_node(self.client)
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        self.driver.ticker.start()
        self.driver.feed.start()

    def _spin(self) -> None:
        while self._running:
            spin_once_locked(self.executor, self.driver.ticker.lock, 0.05)

    def close(self) -> None:
        self._running = False
        self._thread.join(10)
        self.driver.close('test end')           # stops the robot and leaves the bus
        self.executor.shutdown()
        self.driver.destroy_node()
        self.client.destroy_node()
        self.context.try_shutdown()

    def values(self) -> dict:
        return conversions.diagnostic_values(self.status[-1]) if self.status else {}

    def wait_status(self, predicate, what: str) -> dict:
        wait_until(lambda: self.status and predicate(self.values()), 20, what)
        return self.values()

    def call(self, service: str) -> Trigger.Response:
        client = self.client.create_client(Trigger, f'{DRIVER}/{service.removeprefix("~/")}')
        wait_until(client.service_is_ready, 20, service)
        future = client.call_async(Trigger.Request())
        wait_until(future.done, 20, f'the answer of {service}')
        self.client.destroy_client(client)
        return future.result()

    def command(self, q) -> None:
        wait_until(lambda: self.commands.get_subscription_count() > 0, 20, 'joint_command')
        self.commands.publish(conversions.joint_state(self.client.get_clock().now().to_msg(), q))


@pytest.fixture
def rig(ros_domain):
    r = InProcess(ros_domain)
    yield r
    r.close()


def test_a_drive_fault_is_shown_refuses_motion_and_is_reset_by_the_service(rig, capfd):
    v = rig.wait_status(lambda v: v.get(names.DRIVER_KEY_STATE) == 'unhomed', 'status')
    assert v[names.DRIVER_KEY_FAULT] == '' and v[names.DRIVER_KEY_BACKEND] == 'cia402'
    assert v[names.DRIVER_KEY_CAN].startswith('virtual driver-test-')
    assert rig.call(names.RESET_FAULT).message == 'no fault to reset'
    home = rig.call(names.HOME)
    assert home.success and home.message.startswith('homed: motor_1 switch-to-index 2.7'), \
        home.message

    rig.driver.hardware.simulation.drives[1].send_emcy(0x3210)
    fault = 'motor_2 (node 2): EMCY 0x3210 Voltage (error register 0x05)'
    v = rig.wait_status(lambda v: v[names.DRIVER_KEY_FAULT], 'the fault in ~/status')
    assert v[names.DRIVER_KEY_FAULT] == fault
    assert rig.status[-1].level == DiagnosticStatus.ERROR
    assert rig.status[-1].message == f'fault: {fault}'
    wait_until(lambda: f'drive fault: {fault}; motion refused until ~/reset_fault'
               in capfd.readouterr().err, 10, 'the fault in the log')

    refused = rig.values()[names.DRIVER_KEY_REFUSED]
    rig.command([0.9, 2.2])
    v = rig.wait_status(lambda v: v[names.DRIVER_KEY_REFUSED] != refused, 'the refusal')
    assert v[names.DRIVER_KEY_LAST_COMMAND] == (
        f'refused: joint_command: drive fault: {fault}; call ~/reset_fault')
    home = rig.call(names.HOME)
    assert not home.success and home.message == f'drive fault: {fault}; call ~/reset_fault'

    reset = rig.call(names.RESET_FAULT)
    assert reset.success and reset.message == f'fault reset ({fault})'
    v = rig.wait_status(lambda v: v[names.DRIVER_KEY_FAULT] == '', 'the fault cleared')
    assert v[names.DRIVER_KEY_STATE] == 'idle' and rig.status[-1].level == DiagnosticStatus.OK
    rig.command([0.9, 2.2])
    rig.wait_status(lambda v: v[names.DRIVER_KEY_LAST_COMMAND].startswith(
        'accepted: joint_command') and v[names.DRIVER_KEY_STATE] == 'idle', 'the move')
    assert np.allclose(rig.driver.controller.believed(), [0.9, 2.2], atol=1e-6)
