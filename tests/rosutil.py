"""Helpers for multi-process ROS 2 tests: domain ids, installed executables, a test-side client.

* ``allocate_domain``: a ROS_DOMAIN_ID held by a file lock for the test's life, so parallel runs
  (and concurrent test sessions on one machine) never cross-talk.
* ``NodeProcess``: an installed executable (``<prefix>/lib/<pkg>/<exe>``, as ``ros2 run`` finds
  it) started in its own process with a log file, stopped with SIGINT then SIGKILL.
* ``RosHarness``: the test's own rclpy Context and node, an executor spinning in a thread that is
  joined at teardown, and waits on conditions with timeouts that fail the test (no sleeps).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import random
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

LOCK_DIR = Path('/tmp/fivebar-ros-domains')


@contextlib.contextmanager
def allocate_domain() -> Iterator[int]:
    """Hold a free ROS_DOMAIN_ID in 1..100 (file lock) for the duration of the block."""
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    ids = list(range(1, 101))
    random.Random(os.getpid() ^ time.monotonic_ns()).shuffle(ids)
    for domain in ids:
        fh = open(LOCK_DIR / f'{domain}.lock', 'w')
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        try:
            yield domain
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
            fh.close()
        return
    raise RuntimeError('no free ROS_DOMAIN_ID in 1..100')


@contextlib.contextmanager
def ros_context() -> Iterator[Context]:
    """An rclpy Context of the test's own on a ROS_DOMAIN_ID of its own (in-process nodes),
    shut down when the block ends."""
    with allocate_domain() as domain:
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain)
        try:
            yield ctx
        finally:
            rclpy.try_shutdown(context=ctx)


def ros_env(domain: int, **extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'
    env.update(extra)
    return env


def executable(package: str, name: str) -> Path:
    """Find ``<prefix>/lib/<package>/<name>`` on AMENT_PREFIX_PATH, as ``ros2 run`` does."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if not prefix:
            continue
        marker = Path(prefix, 'share', 'ament_index', 'resource_index', 'packages', package)
        path = Path(prefix, 'lib', package, name)
        if marker.is_file() and path.is_file() and os.access(path, os.X_OK):
            return path
    raise FileNotFoundError(f'{package}/{name} not found on AMENT_PREFIX_PATH')


def wait_until(predicate: Callable[[], Any], timeout: float, what: str,
               cond: threading.Condition | None = None) -> Any:
    """Return predicate()'s first truthy value; fail with ``what`` after timeout seconds."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        left = deadline - time.monotonic()
        if left <= 0:
            raise AssertionError(f'timed out after {timeout:.1f} s waiting for {what}')
        if cond is not None:
            with cond:
                cond.wait(min(left, 0.05))
        else:
            # polling a child process or a file: nothing to wait on but time
            time.sleep(min(left, 0.02))


class NodeProcess:
    """An installed ROS executable in its own process, its output in a log file."""

    def __init__(self, package: str, name: str, args: list[str], env: dict[str, str],
                 log_dir: Path):
        self.package, self.name = package, name
        log_dir.mkdir(parents=True, exist_ok=True)
        self.log_path = log_dir / f'{package}-{name}-{time.monotonic_ns()}.log'
        self._log = open(self.log_path, 'wb')
        self.proc = subprocess.Popen(
            [str(executable(package, name)), *args], env=env, stdout=self._log,
            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)

    def log(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors='replace')

    def wait_for_log(self, text: str, timeout: float = 20.0) -> None:
        wait_until(lambda: text in self.log() or self.proc.poll() is not None, timeout,
                   f'{text!r} in the log of {self.name}')
        assert text in self.log(), f'{self.name} exited ({self.proc.returncode}):\n{self.log()}'

    def alive(self) -> bool:
        return self.proc.poll() is None

    def kill(self) -> None:
        if self.alive():
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(10)

    def interrupt(self) -> None:
        """SIGINT (Ctrl-C) to its process group, without waiting (``stop`` waits)."""
        if self.alive():
            os.killpg(self.proc.pid, signal.SIGINT)

    def stop(self, timeout: float = 10.0) -> int:
        if self.alive():
            try:
                os.killpg(self.proc.pid, signal.SIGINT)
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10)
        self._log.close()
        return self.proc.returncode


class RosHarness:
    """The test's own Context, node and executor thread, with waits that fail on timeout."""

    def __init__(self, domain: int, name: str = 'fivebar_test'):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.cond = threading.Condition()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        self._clients: dict[tuple[type, str], Any] = {}

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # context shut down while spinning
                if self.context.ok():
                    raise
            with self.cond:
                self.cond.notify_all()

    def close(self) -> None:
        self.context.try_shutdown()
        self._thread.join(10)
        self.executor.shutdown()
        self.node.destroy_node()

    def wait(self, predicate: Callable[[], Any], timeout: float, what: str) -> Any:
        return wait_until(predicate, timeout, what, self.cond)

    def subscribe(self, msg_type, topic: str, qos) -> list:
        """Subscribe and collect every message into the returned list."""
        got: list = []
        self.node.create_subscription(msg_type, topic, got.append, qos)
        return got

    def publisher(self, msg_type, topic: str, qos):
        return self.node.create_publisher(msg_type, topic, qos)

    def call(self, srv_type, name: str, request=None, timeout: float = 20.0,
             resend: float = 0.0):
        """Call a service; ``resend`` (s, idempotent requests only): send it again while no
        answer came (a server restarted a moment ago still counts as available through the
        dead one until its DDS lease ends, and a request sent then reaches nobody)."""
        client = self._client(srv_type, name)
        request = request if request is not None else srv_type.Request()
        self.wait(client.service_is_ready, timeout, f'service {name}')
        futures = [client.call_async(request)]
        deadline = time.monotonic() + timeout
        while True:
            step = min(resend, deadline - time.monotonic()) if resend else timeout
            try:
                done = self.wait(lambda: next((f for f in futures if f.done()), None),
                                 max(step, 0.0), f'answer from {name}')
                return done.result()
            except AssertionError:
                if not resend or time.monotonic() >= deadline:
                    raise
                futures.append(client.call_async(request))

    def _client(self, srv_type, name: str):
        """One client per service for the harness's life: a new client is two new DDS
        endpoints that every process of the domain discovers, and each fresh one is another
        chance of the server answering before it has matched the client's reader (rmw_fastrtps
        waits 100 ms for that match, then drops the answer: 'failed to send response
        (timeout)')."""
        key = (srv_type, name)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv_type, name)
        return self._clients[key]

    def set_parameters(self, node: str, params: dict[str, Any], atomic: bool = False,
                       timeout: float = 20.0):
        """Set parameters through the standard service; returns the SetParametersResult list."""
        msgs = [Parameter(k, value=v).to_parameter_msg() for k, v in params.items()]
        if atomic:
            req = SetParametersAtomically.Request(parameters=msgs)
            return [self.call(SetParametersAtomically, f'{node}/set_parameters_atomically',
                              req, timeout, resend=1.0).result]
        req = SetParameters.Request(parameters=msgs)
        return list(self.call(SetParameters, f'{node}/set_parameters', req, timeout,
                              resend=1.0).results)

    def get_parameters(self, node: str, names: list[str], timeout: float = 20.0) -> dict:
        req = GetParameters.Request(names=names)
        res = self.call(GetParameters, f'{node}/get_parameters', req, timeout, resend=1.0)
        # rclpy answers an empty values list when any name is undeclared: that gives {}
        return {n: Parameter.from_parameter_msg(ParameterMsg(name=n, value=v)).value
                for n, v in zip(names, res.values, strict=False)}
