"""``calibrate``: the calibration node, a one-shot calibration, or a client of a running node.

* ``calibrate [--ros-args ...]``: run the node ``fivebar_calibration`` until Ctrl-C.
* ``calibrate --once``: run the node in this process, wait for the rig, calibrate once, show a
  progress bar on stderr, print the report (the paper's Table III analogue) on stdout; exit 0 on
  success, 1 with the one-line reason on failure.
* ``calibrate --client``: the same against a calibration node already running (``--node``,
  resolved in this process's namespace, ``--ros-args -r __ns:=/robot1``): call its ``~/start``,
  follow ``~/progress``, print ``~/result``; ``--corrected-pose N`` then prints N messages of the
  driver's ``corrected_pose``. ``--attach``: follow the run already in progress instead
  (started by ``~/start`` or another client; Ctrl-C cancels it all the same). A node that goes
  silent during the run (killed: no ``~/progress`` for ``NODE_SILENT`` s) ends the client with
  exit 1 and the reason (``calibrate_client.py``).

Exit codes: 0 calibrated; 1 refused or failed (the reason is printed); 2 bad arguments or a bad
start value (``-p grid_size:=4.0``: one line naming the parameter, no traceback); 3 the
rig or the node was not found within ``--wait`` s; 130 interrupted and cancelled.

Ctrl-C and SIGTERM are one and the same: the run is cancelled (``--client``: the
node's ``~/cancel``), the command waits (bounded: ``cli_outcome.settle_timeout``) for the node's
final record of the run, and what it prints and its exit code come from that record
(``cli_outcome.interrupted``): ``interrupted during sweeping: cancelled, nothing adopted`` (130),
``... the driver's previous values were restored (rolled back)`` (130), ``... completed before
the interrupt took effect`` (0: a run already persisting completes), or ``no result from the
node within N s: outcome unknown`` (1). ``-h`` works without ROS.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from fivebar_calibration.cli.args import calibrate_parser, split_args
from fivebar_calibration.cli.outcome import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_NOT_FOUND,
    EXIT_OK,
    EXIT_USAGE,
    Outcome,
    ProgressBar,
    finished,
    interrupted,
    recorded,
    run_from_answer,
    settle_timeout,
    state_from_answer,
)
from fivebar_interfaces_py.contract.param_spec import wants_help

if TYPE_CHECKING:
    from fivebar_calibration.ros.node import CalibrationNode

__all__ = ['main', 'ProgressBar', 'EXIT_OK', 'EXIT_FAILED', 'EXIT_USAGE', 'EXIT_NOT_FOUND',
           'EXIT_INTERRUPTED']


# -- interrupts -----------------------------------------------------------------------------------

class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived while the command could still cancel its run."""


class Interrupts:
    """SIGINT and SIGTERM, handled alike. Until ``quiet()`` the first raises ``Interrupted`` in
    the main thread; every later one, and any after ``quiet()``, is only noted (``event``,
    ``signal``), so a script's cleanup signalling the whole group cannot break the shutdown off.

    A command calls ``quiet()`` as soon as it has threads of its own (the executor's, the
    run's) and from then on polls ``event`` in its waits (``interrupted()``). An exception
    raised into the main thread while it waits on a lock that those threads share can leave
    the lock released under its holder (a ``with`` block is not signal-safe in CPython): the
    run's thread and the cancel then deadlock. Seen once as a ``calibrate --once`` that never
    exited after Ctrl-C."""

    def __init__(self) -> None:
        self.signal: str | None = None
        self.event = threading.Event()
        self._raising = True

    def install(self) -> None:
        # explicitly: a process started in the background of a script inherits SIGINT ignored
        signal.signal(signal.SIGINT, self._on_signal)
        signal.signal(signal.SIGTERM, self._on_signal)

    def quiet(self) -> None:
        self._raising = False

    def interrupted(self) -> bool:
        return self.event.is_set()

    def check(self) -> None:
        """Raise ``Interrupted`` here, from the command's own code, if a signal was noted."""
        if self.event.is_set():
            raise Interrupted(self.signal)

    def _on_signal(self, signum, _frame) -> None:
        if self.signal is None:
            self.signal = signal.Signals(signum).name
        self.event.set()
        if self._raising:
            self._raising = False
            raise Interrupted(self.signal)


INTERRUPTS = Interrupts()


# -- output ---------------------------------------------------------------------------------------

def _print_result(result: dict, as_json: bool) -> None:
    from fivebar_calibration.output import report
    if as_json:
        print(json.dumps(result, indent=2))
    elif result.get('kind') == 'repeatability':   # an attached client may follow one
        print(result.get('message', ''))
    else:
        print(report.table_text(result), end='')


def _fail_line(message: str) -> None:
    print(f'calibrate: {message}', file=sys.stderr)


def emit(outcome: Outcome, as_json: bool) -> int:
    """Print the outcome (the record on stdout, the line on stderr); its exit code. From here
    on a signal is only noted: the outcome is what the node recorded and is being told."""
    INTERRUPTS.quiet()
    if outcome.result is not None:
        _print_result(dict(outcome.result), as_json)
    if outcome.line:
        _fail_line(outcome.line)
    sys.stdout.flush()
    return outcome.code


def emit_finished(outcome: Outcome, args: argparse.Namespace,
                  poses: Callable[[], object]) -> int:
    """``emit`` a run that ended by itself; then the corrected poses on success. A signal
    that arrives meanwhile only ends the poses: the run completed before it."""
    code = emit(outcome, args.json)
    if code == EXIT_OK and args.corrected_pose > 0 and INTERRUPTS.signal is None:
        poses()
    if code == EXIT_OK and INTERRUPTS.signal is not None:
        _fail_line(interrupted(outcome.result, started=True, found='done').line)
    return code


# -- ROS plumbing ---------------------------------------------------------------------------------

def _init(ros_args: list[str], node: bool = True) -> None:
    """rclpy.init after a check of the ROS arguments (``parameters.start_ros``); ``node``: they
    are the calibration node's (its ``-p`` names and types are checked too). StartupError
    (one line) for arguments or start values that cannot be used."""
    from fivebar_calibration import settings as cfg
    from fivebar_interfaces_py.runtime.parameters import start_ros
    # our own SIGINT/SIGTERM handling (INTERRUPTS): a run is cancelled before we exit
    start_ros('calibrate', ros_args, tuple(cfg.PARAMETERS.values()) if node else None)


class Spinner:
    """An executor spinning in a thread until ``stop``, which waits for callbacks in flight."""

    def __init__(self, executor) -> None:
        self.executor = executor
        self._run = threading.Event()
        self._run.set()
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True, name='calibrate-spin')
        self.thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException
        try:
            while self._run.is_set():
                self.executor.spin_once(timeout_sec=0.1)
        except ExternalShutdownException:
            pass
        finally:
            self.done.set()

    def wait(self, timeout: float) -> bool:
        """True once spinning ended. An Event, not Thread.join: a join interrupted by Ctrl-C
        can report a running thread as stopped (CPython), and the node would be destroyed under
        the executor."""
        return self.done.wait(timeout)

    def stop(self) -> None:
        self._run.clear()
        self.done.wait(5.0)
        self.thread.join(1.0)
        # single-threaded: once the thread has stopped no callback is in flight
        self.executor.shutdown(timeout_sec=2.0)


def spin(node) -> Spinner:
    from rclpy.executors import SingleThreadedExecutor
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    return Spinner(executor)


def shutdown(spinner: Spinner | None, node) -> None:
    """Stop spinning (callbacks drained), then destroy the node and the context."""
    import rclpy
    if spinner is not None:
        spinner.stop()
    if node is not None:
        node.destroy_node()
    rclpy.try_shutdown()


def corrected_poses(node, topic: str, count: int, timeout: float) -> int:
    """Print ``count`` corrected_pose messages (fewer on a signal); how many were printed."""
    from geometry_msgs.msg import PoseStamped

    from fivebar_interfaces_py.contract import qos
    got: list = []
    cond = threading.Condition()

    def on_pose(msg: PoseStamped) -> None:
        with cond:
            got.append(msg)
            cond.notify_all()

    # destroyed below while the executor spins: no event handlers (qos.NO_EVENTS_SUB)
    sub = node.create_subscription(PoseStamped, topic, on_pose, qos.STATE,
                                   event_callbacks=qos.NO_EVENTS_SUB)
    deadline = time.monotonic() + timeout
    printed = 0
    try:
        with cond:
            while printed < count and time.monotonic() < deadline and \
                    not INTERRUPTS.event.is_set():
                if len(got) > printed:
                    m = got[printed]
                    print(f'{topic}: x = {m.pose.position.x * 1e3:.4f} mm, '
                          f'y = {m.pose.position.y * 1e3:.4f} mm ({m.header.frame_id}, '
                          f'stamp {m.header.stamp.sec}.{m.header.stamp.nanosec:09d})')
                    printed += 1
                    continue
                cond.wait(0.1)
    finally:
        node.destroy_subscription(sub)
    return printed


# -- the three commands ---------------------------------------------------------------------------

def run_node(ros_args: list[str]) -> int:
    """``calibrate``: the node until Ctrl-C or SIGTERM (ros2/demos talker style main)."""
    from rclpy.executors import ExternalShutdownException

    from fivebar_calibration.ros.node import CalibrationNode
    from fivebar_interfaces_py.runtime.parameters import StartupError
    node = spinner = None
    try:
        _init(ros_args)
        node = CalibrationNode()
        INTERRUPTS.quiet()   # threads from here on: polled, never raised (Interrupts)
        spinner = spin(node)
        while not spinner.wait(0.2) and not INTERRUPTS.interrupted():
            pass
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, StartupError) as exc:  # a bad start value: one FATAL line, no traceback
        from rclpy.logging import get_logger
        get_logger('calibrate').fatal(str(exc))
        return EXIT_USAGE
    finally:
        INTERRUPTS.quiet()
        if node is not None and node.running:
            node.cancel()
            node.wait_idle(15.0)
        shutdown(spinner, node)
    return EXIT_OK


def node_settle_timeout(node) -> float:
    """``settle_timeout`` from the calibration node's own timeouts (defaults if unreadable)."""
    from fivebar_interfaces_py.contract import names
    try:
        return settle_timeout(float(node.get_parameter(names.P_CAL_SERVICE_TIMEOUT).value),
                              float(node.get_parameter(names.P_CAL_POINT_TIMEOUT).value))
    except Exception:  # a node without them: the documented defaults
        return settle_timeout(5.0, 30.0)


class OnceRun:
    """``calibrate --once``: the node in this process, one run, its outcome."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.node: CalibrationNode | None = None
        self.spinner: Spinner | None = None
        self.answer: tuple[bool, str] | None = None
        self.bar = ProgressBar(not args.quiet)

    def main(self, ros_args: list[str]) -> int:
        from fivebar_calibration.ros.node import CalibrationNode
        if not self.args.verbose:
            # the node's log would break up the progress bar; warnings and errors still show
            ros_args = [*(ros_args or ['--ros-args']), '--log-level', 'warn']
        from fivebar_interfaces_py.runtime.parameters import StartupError
        try:
            try:
                _init(ros_args)
                self.node = CalibrationNode()
            except (ValueError, StartupError) as exc:
                return emit(Outcome(EXIT_USAGE, str(exc)), self.args.json)
            INTERRUPTS.quiet()   # threads from here on: polled, never raised (Interrupts)
            self.spinner = spin(self.node)
            return self._calibrate()
        except Interrupted:   # raised by the handler before the node, by check() after
            self.bar.close()
            return emit(self._settle('interrupted', EXIT_INTERRUPTED), self.args.json)
        finally:
            INTERRUPTS.quiet()
            shutdown(self.spinner, self.node)

    def _calibrate(self) -> int:
        node, args = self.node, self.args
        assert node is not None   # main() made it before calling this
        deadline = time.monotonic() + args.wait
        while missing := node.wait_for_rig(min(0.2, max(deadline - time.monotonic(), 0.0))):
            INTERRUPTS.check()
            if time.monotonic() >= deadline:
                return emit(Outcome(EXIT_NOT_FOUND,
                                    f'{missing} not found within {args.wait:g} s'), args.json)
        answer = node.start(interrupted=INTERRUPTS.interrupted)
        if answer is None:   # interrupted during the checks before motion
            raise Interrupted(INTERRUPTS.signal)
        self.answer = answer
        if not answer[0]:
            return emit(Outcome(EXIT_FAILED, answer[1]), args.json)
        deadline = time.monotonic() + args.timeout if args.timeout > 0 else math.inf
        while node.running:
            INTERRUPTS.check()
            self.bar.update(*node.progress())
            if time.monotonic() > deadline:
                self.bar.close()
                return emit(self._settle(f'gave up after --timeout {args.timeout:g} s',
                                         EXIT_FAILED), args.json)
            node.wait_progress(0.1)
        INTERRUPTS.quiet()
        self.bar.update(*node.progress())
        self.bar.close()
        outcome = finished(recorded(node.last_result()) or {})
        return emit_finished(outcome, args, lambda: corrected_poses(
            node, node.corrected_pose_topic, args.corrected_pose, 5.0))

    def _settle(self, why: str, cancelled_code: int) -> Outcome:
        """Cancel the run (if one is going on), wait for its final record, the outcome."""
        INTERRUPTS.quiet()
        node = self.node
        if node is None:
            return interrupted(None, started=False, why=why, cancelled_code=cancelled_code)
        found = node.progress()[0]
        if node.running:
            _fail_line(f'{why}: cancelling the calibration (the robot stops)')
            found = state_from_answer(node.cancel()[1]) or found
        bound = node_settle_timeout(node)
        result = node.last_result() if node.wait_idle(bound) else None
        run_dir = run_from_answer(self.answer[1])[1] if self.answer else None
        started = result is not None or node.running or bool(self.answer and self.answer[0])
        return interrupted(recorded(result), started=started, found=found, waited=bound,
                           run_dir=run_dir, why=why, cancelled_code=cancelled_code)


def main(argv: Sequence[str] | None = None) -> int:
    INTERRUPTS.install()
    args = None
    try:
        own, ros_args = split_args(sys.argv[1:] if argv is None else argv)
        p = calibrate_parser()
        if wants_help(ros_args):   # -h after --ros-args: ours too, not rcl's
            own = ['-h']
        try:
            args = p.parse_args(own)
        except SystemExit as exc:  # -h (0) or a bad argument (2), as argparse decided
            return int(exc.code or 0)
        for flag, given in (('--node', args.node), ('--attach', args.attach)):
            if given and not args.client:
                p.print_usage(sys.stderr)
                _fail_line(f'{flag} needs --client')
                return EXIT_USAGE
        if args.once:
            return OnceRun(args).main(ros_args)
        if args.client:
            from fivebar_calibration.cli.client import run_client
            return run_client(args, ros_args)
        return run_node(ros_args)
    except Interrupted:   # before a command could start anything (argument parsing, imports)
        if args is not None and not (args.once or args.client):
            return EXIT_OK   # the node, stopped while it started: nothing to tell
        return emit(interrupted(None, started=False), False)


if __name__ == '__main__':
    sys.exit(main())
