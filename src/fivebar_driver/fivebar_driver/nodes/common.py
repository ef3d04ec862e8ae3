"""What the driver and interferometer nodes share: main() with a clean stop, callback guards.

Stopping. rclpy's own signal handlers shut the context down at once, from a thread of
theirs, while a timer callback may be publishing: the log then ends in ``RCLError: Failed to
publish: publisher's context is invalid`` or the executor's ``failed to initialize wait set``.
``run`` therefore starts rclpy without them and turns SIGINT and SIGTERM into a stop request
(``StopSignals``): the executor finishes the callback it is in and returns, the node stops the
robot and its timers (``close``), is destroyed, and only then does the context go. A requested
stop exits with code 0, a ``StartupError`` with 1 (one FATAL line, no traceback), ROS arguments
that cannot be used (``parameters.ArgumentError``: unknown, unparsable, a missing
``--params-file``, a ``-p`` name the node does not have) with 2, as a wrong argument of its own.
``-h`` prints the parameters, also after ``--ros-args``.
"""

from __future__ import annotations

import functools
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import rclpy
from rclpy.exceptions import InvalidHandle
from rclpy.executors import (
    ConditionReachedException,
    ExternalShutdownException,
    ShutdownException,
    SingleThreadedExecutor,
    TimeoutException,
)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.logging import get_logger
from rclpy.node import Node

from fivebar_interfaces_py.contract.param_spec import ParamSpec, usage, wants_help
from fivebar_interfaces_py.runtime.parameters import ArgumentError, StartupError, start_ros

F = TypeVar('F', bound=Callable[..., Any])


def _ignore(signum: int, frame: Any) -> None:
    """Python-level handler: the wake-up fd has told StopSignals already."""


class StopSignals:
    """SIGINT and SIGTERM set ``requested`` (an Event) and ``received`` (the signal's name).

    Python runs a signal handler in the main thread between two bytecodes, possibly in the
    middle of a callback, and not at all while the executor waits inside rcl. So the handler does
    nothing; the C-level handler writes the signal number to the wake-up fd at once, and a thread
    of this class reads it, sets the request and calls ``wake`` (attached by ``run``: it triggers
    a guard condition, so that the executor's ``spin_once`` returns).
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.requested = threading.Event()
        self.received: str | None = None
        self._lock = threading.Lock()
        self._wake: Callable[[], None] | None = None
        self._read, self._write = os.pipe()
        os.set_blocking(self._write, False)
        self._old_fd = signal.set_wakeup_fd(self._write, warn_on_full_buffer=False)
        self._old = {s: signal.signal(s, _ignore) for s in self.SIGNALS}
        self._thread = threading.Thread(target=self._relay, name='stop-signals', daemon=True)
        self._thread.start()

    def attach(self, wake: Callable[[], None] | None) -> None:
        """What to call when a stop is requested (None: nothing, e.g. before a node goes)."""
        with self._lock:
            self._wake = wake
        if wake is not None and self.requested.is_set():
            wake()

    def _relay(self) -> None:
        wanted = {int(s) for s in self.SIGNALS}
        while True:
            try:
                data = os.read(self._read, 64)
            except OSError:
                return
            if not data:
                return   # close(): the write end is gone
            for signum in data:
                if signum in wanted and not self.requested.is_set():
                    self.received = signal.Signals(signum).name
                    self.requested.set()
                    with self._lock:
                        if self._wake is not None:
                            self._wake()

    def close(self) -> None:
        """Restore the previous handlers and end the thread."""
        self.attach(None)
        signal.set_wakeup_fd(self._old_fd)
        for s, handler in self._old.items():
            signal.signal(s, handler)
        os.close(self._write)
        self._thread.join(5.0)
        os.close(self._read)


class Ticker:
    """A node's fixed-rate loop in a thread of its own, instead of an executor timer.

    An rclpy timer costs the executor a wait-set rebuild and a task per call: ~0.6 ms of CPU
    a call on this project's 2-core machine, ~15 % of a core at 250 Hz before the loop does
    anything; this thread costs ~0.09 ms a call. ``callback`` runs under ``lock``, which ``run``
    also holds for every executor callback of the node, so a tick and a callback never overlap,
    as when both ran on the executor's thread. ``period()`` (s) is read at every cycle (a rate
    parameter applies at once). Ticks keep their schedule; a loop late by more than a period
    starts the schedule again from now instead of catching up in a burst.

    An exception in ``callback`` ends the loop and is raised on the executor's thread (a guard
    condition), where a timer's would have been: the node stops as it did. A tick that
    completes a future a service callback awaits calls ``wake``: the executor resumes awaiting
    callbacks only when it wakes, and no timer wakes it at the loop's rate any more.
    """

    def __init__(self, node: Node, period: Callable[[], float], callback: Callable[[], None],
                 name: str) -> None:
        self.lock = threading.RLock()
        self._period, self._callback = period, callback
        self._stop = threading.Event()
        self._error: BaseException | None = None
        # its trigger makes the executor spin once: it raises a tick's exception, if there is
        # one, and resumes the callbacks awaiting a future (wake)
        self._guard = node.create_guard_condition(self._raise)
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)

    def wake(self) -> None:
        """Make the executor spin once (it resumes the callbacks awaiting a future)."""
        self._guard.trigger()

    def start(self) -> None:
        if not self._thread.is_alive() and not self._stop.is_set():
            self._thread.start()

    def stop(self) -> None:
        """End the loop and wait for a tick in progress (from any thread but the loop's)."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join()

    def _loop(self) -> None:
        due = time.monotonic()
        while True:
            period = self._period()
            due += period
            now = time.monotonic()
            if due < now - period:
                due = now
            if self._stop.wait(max(due - now, 0.0)):
                return
            with self.lock:
                if self._stop.is_set():
                    return
                try:
                    self._callback()
                except BaseException as exc:  # raised again on the executor's thread
                    self._error = exc
                    self._guard.trigger()
                    return

    def _raise(self) -> None:
        if self._error is not None:
            raise self._error


def spin_once_locked(executor: SingleThreadedExecutor, lock: threading.RLock | None,
                     timeout_sec: float | None = None) -> None:
    """``executor.spin_once`` with the callback (not the wait) under ``lock`` (``Ticker``)."""
    if lock is None:
        executor.spin_once(timeout_sec)
        return
    try:
        handler = executor.wait_for_ready_callbacks(timeout_sec)[0]
    except (ShutdownException, TimeoutException, ConditionReachedException):
        return
    with lock:
        handler()
    if handler.exception() is not None:
        raise handler.exception()
    handler.result()


def while_context_ok(callback: F) -> F:
    """Guard a node's timer callback against a context shut down under it.

    Under ``run`` the context outlives every callback; a node embedded elsewhere (rclpy's
    default signal handlers, a launch of its own) may see it go mid-callback: the callback
    then returns quietly instead of ending the process with ``RCLError`` from ``publish``.
    """
    @functools.wraps(callback)
    def guarded(node: Node, *args: Any) -> Any:
        if not node.context.ok():
            return None
        try:
            return callback(node, *args)
        except (_rclpy.RCLError, InvalidHandle):
            if node.context.ok():
                raise
            return None
    return guarded  # type: ignore[return-value]


def _arguments(args: Sequence[str] | None, prog: str, summary: str,
               specs: Sequence[ParamSpec]) -> tuple[list[str] | None, int]:
    """(ROS arguments, 0), or (None, exit code) after -h or a wrong argument."""
    argv = list(sys.argv[1:] if args is None else args)
    mine = argv[:argv.index('--ros-args')] if '--ros-args' in argv else argv
    if '-h' in mine or '--help' in mine or wants_help(argv):
        print(usage(prog, summary, specs))
        return None, 0
    if mine:
        print(f'{prog}: unknown argument {mine[0]!r} (ROS arguments go after --ros-args)',
              file=sys.stderr)
        print(usage(prog, summary, specs), file=sys.stderr)
        return None, 2
    return argv, 0


def run(args: Sequence[str] | None, prog: str, summary: str, specs: Sequence[ParamSpec],
        make_node: Callable[[], Node]) -> int:
    """main() as ros2/demos' talker: -h without ROS, then init, spin, clean shutdown.

    The node may define ``close(reason)``: called after the spin ends and before the node is
    destroyed (stop the robot, the timers); ``ticker`` (a ``Ticker``): its loop runs while
    the node spins, and stops before ``close``; and ``feed``
    (``fivebar_interfaces_py.runtime.feed``): started with the loop (``close`` closes it).
    """
    argv, code = _arguments(args, prog, summary, specs)
    if argv is None:
        return code
    stop = StopSignals()
    node = executor = None
    ticker: Ticker | None = None
    try:
        start_ros(prog, argv, specs)   # rclpy.init, after a check of the ROS arguments
        executor = SingleThreadedExecutor()
        node = make_node()
        executor.add_node(node)
        # a guard condition with a callback: its trigger makes spin_once return (a bare
        # executor.wake() would not); rclpy.spin's own loop otherwise, nothing added per cycle
        stop.attach(node.create_guard_condition(lambda: None).trigger)
        ticker = getattr(node, 'ticker', None)
        lock = ticker.lock if ticker is not None else None
        if ticker is not None:
            ticker.start()
        feed = getattr(node, 'feed', None)
        if feed is not None:
            feed.start()
        while node.context.ok() and not stop.requested.is_set():
            spin_once_locked(executor, lock)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ArgumentError as exc:
        get_logger(prog).fatal(str(exc))
        code = 2
    except StartupError as exc:
        get_logger(prog).fatal(str(exc))
        code = 1
    finally:
        stop.attach(None)
        if node is not None:
            if ticker is not None:
                ticker.stop()
            if hasattr(node, 'close'):
                node.close(stop.received or 'shutdown')
            node.destroy_node()
        if executor is not None:
            executor.shutdown()
        rclpy.try_shutdown()
        stop.close()
    return code
