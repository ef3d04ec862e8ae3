#!/usr/bin/env python3
"""Benchmark: the driver's publish rate at 1 kHz, received by a subscriber in another process.

Starts the installed driver (``<prefix>/lib/fivebar_driver/driver``) with ``publish_rate`` 1000 Hz
in its own process, homes it and keeps it moving (so that every cycle runs the kinematics), and
counts ``joint_states`` and ``corrected_pose`` here, in a second process, for N seconds. The
driver's loop statistics on ``/diagnostics`` (messages published so far, stamp of the last one)
give the number sent in the window, so the loss is counted, not estimated.

    source scripts/env.sh && python bench/bench_publish_rate.py [--seconds 10] [--gaps]

Prints one result line (for the README); exits 0 when >= 99 % arrived at >= 99 % of the rate.
A benchmark, not a test: it sleeps while it measures, and its figure depends on the machine's load.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor  # noqa: E402
from rosutil import NodeProcess, allocate_domain, ros_env  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from fivebar_interfaces_py.contract import conversions, names, qos  # noqa: E402

POSES = ([0.75, 2.30], [0.95, 2.10])  # believed joint angles (rad) the driver shuttles between
DRIVER = f'/{names.DRIVER_NODE}'


def stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class Counter:
    """The subscriber: keeps stamps only, so that its callbacks stay far below 1 ms."""

    def __init__(self, context: Context):
        self.node = rclpy.create_node('bench_subscriber', context=context)
        self.joints: list[int] = []
        self.poses: list[int] = []
        self.loop: list[tuple[int, int]] = []   # (cycles, stamp of the last message) at 1 Hz
        self.state = ''
        n = self.node
        n.create_subscription(JointState, names.JOINT_STATES,
                              lambda m: self.joints.append(stamp_ns(m.header.stamp)), qos.STATE)
        n.create_subscription(PoseStamped, names.CORRECTED_POSE,
                              lambda m: self.poses.append(stamp_ns(m.header.stamp)), qos.STATE)
        n.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self._on_diag, qos.STATE)
        n.create_subscription(DiagnosticStatus, f'{DRIVER}/status', self._on_status, qos.LATCHED)
        self.cmd = n.create_publisher(JointState, names.JOINT_COMMAND, qos.COMMAND)
        self.shuttle = False
        self._target = 0
        # keep the driver moving: a new target whenever it reports idle
        n.create_timer(0.02, self._next_move)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.name == DRIVER:
                v = conversions.diagnostic_values(s)
                if v.get('last_stamp'):
                    sec, ns = v['last_stamp'].split('.')
                    self.loop.append((int(v['cycles']), int(sec) * 1_000_000_000 + int(ns)))

    def _on_status(self, msg: DiagnosticStatus) -> None:
        self.state = conversions.diagnostic_values(msg).get('state', '')

    def _next_move(self) -> None:
        if self.shuttle and self.state == 'idle':
            self._target ^= 1
            self.state = 'commanded'
            self.cmd.publish(conversions.joint_state(self.node.get_clock().now().to_msg(),
                                                     POSES[self._target]))


def wait(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise SystemExit(f'timed out waiting for {what}')
        time.sleep(0.05)


def spin(executor: SingleThreadedExecutor) -> None:
    try:
        executor.spin()
    except ExternalShutdownException:
        pass


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=10.0, help='measurement window, s')
    ap.add_argument('--rate', type=float, default=1000.0, help='driver publish_rate, Hz')
    ap.add_argument('--gaps', action='store_true', help='also print the gaps between messages')
    args = ap.parse_args()

    with allocate_domain() as domain, tempfile.TemporaryDirectory() as logs:
        driver = NodeProcess('fivebar_driver', 'driver', [
            '--ros-args', '--params-file', str(ROOT / 'config' / 'driver.yaml'),
            '-p', f'publish_rate:={args.rate}', '-p', 'sim_profile:=paper_simulation'],
            ros_env(domain), Path(logs))
        context = Context()
        rclpy.init(context=context, domain_id=domain)
        counter = Counter(context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(counter.node)
        spinner = threading.Thread(target=spin, args=(executor,), daemon=True)
        spinner.start()
        try:
            return measure(counter, driver, args)
        finally:
            context.try_shutdown()
            spinner.join(10)
            driver.stop()


def measure(counter: Counter, driver: NodeProcess, args) -> int:
    client = counter.node.create_client(Trigger, f'{DRIVER}/home')
    wait(lambda: client.service_is_ready() or not driver.alive(), 60, 'the driver')
    if not driver.alive():
        print(driver.log(), file=sys.stderr)
        return 1
    future = client.call_async(Trigger.Request())
    wait(future.done, 60, 'homing')
    if not future.result().success:
        print(f'homing failed: {future.result().message}', file=sys.stderr)
        return 1
    wait(lambda: counter.cmd.get_subscription_count() > 0 and counter.loop, 30, 'the driver')
    counter.shuttle = True
    time.sleep(1.0)  # warm up: the first moves start
    first = len(counter.loop)
    time.sleep(args.seconds)
    wait(lambda: len(counter.loop) >= first + 2, 10, 'loop diagnostics')
    counter.shuttle = False
    (c0, s0), (c1, s1) = counter.loop[first], counter.loop[-1]
    sent, window = c1 - c0, (s1 - s0) * 1e-9
    got_j = sum(s0 < s <= s1 for s in counter.joints)
    got_p = sum(s0 < s <= s1 for s in counter.poses)
    achieved = sent / window
    pct_j, pct_p = 100.0 * got_j / sent, 100.0 * got_p / sent
    if args.gaps:
        # bursts of loss (a long gap) mean the subscriber was descheduled: KEEP_LAST 10 overflows
        gaps = np.diff(np.sort([s for s in counter.joints if s0 < s <= s1])) * 1e-6
        print(f'joint_states gaps: median {np.median(gaps):.3f} ms, p99 '
              f'{np.percentile(gaps, 99):.3f} ms, max {gaps.max():.1f} ms')
    load = os.getloadavg()[0]
    print(f'driver publish_rate {args.rate:g} Hz, moving, {window:.1f} s: achieved '
          f'{achieved:.1f} Hz; received in another process: joint_states {pct_j:.2f} % '
          f'({got_j}/{sent}), corrected_pose {pct_p:.2f} % ({got_p}/{sent}) '
          f'[{os.cpu_count()}-core {platform.machine()}, Python {platform.python_version()}, '
          f'load {load:.1f}]')
    return 0 if achieved >= 0.99 * args.rate and min(pct_j, pct_p) >= 99.0 else 1


if __name__ == '__main__':
    raise SystemExit(main())
