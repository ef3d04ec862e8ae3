"""``calibrate``: the calibration node, a one-shot calibration, or a client of a running node.

* ``calibrate [--ros-args ...]``: run the node ``fivebar_calibration`` until Ctrl-C.
* ``calibrate --once``: run the node in this process, wait for the rig, calibrate once, show a
  progress bar on stderr, print the report (the paper's Table III analogue) on stdout; exit 0 on
  success, 1 with the one-line reason on failure.
* ``calibrate --client``: the same against a calibration node already running (``--node``,
  resolved in this process's namespace, ``--ros-args -r __ns:=/robot1``): call its ``~/start``,
  follow ``~/progress``, print ``~/result``; ``--corrected-pose N`` then prints N messages of the
  driver's ``corrected_pose``. A node that goes silent during the run (killed: no ``~/progress``
  for ``NODE_SILENT`` s) ends the client with exit 1 and the reason.

Exit codes: 0 calibrated; 1 refused or failed (the reason is printed); 2 bad arguments or a bad
start value (``-p grid_size:=4.0``: one line naming the parameter, no traceback); 3 the
rig or the node was not found within ``--wait`` s; 130 interrupted (the run is cancelled first,
so the robot stops and nothing is adopted). ``-h`` works without ROS.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import signal
import sys
import threading
import time
from typing import Sequence

from .cli_args import split_args

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_NOT_FOUND, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
FINAL_STATES = ('done', 'failed', 'cancelled')
#: --client: seconds without ~/progress from a running node (it sends one at least every
#: second) after which it counts as gone (killed, hung).
NODE_SILENT = 5.0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='calibrate',
        description='fivebar calibration: run the node, calibrate once, or drive a running node. '
                    'ROS arguments (remaps, -p NAME:=VALUE, --params-file) go after --ros-args; '
                    "the node's parameters are listed in the README and by ros2 param list.",
        epilog='exit codes: 0 calibrated, 1 refused or failed, 2 bad arguments, 3 rig or node not '
               'found within --wait, 130 interrupted (the run is cancelled first)')
    mode = p.add_mutually_exclusive_group()
    mode.add_argument('--once', action='store_true',
                      help='run the node here, calibrate once, print the report and exit')
    mode.add_argument('--client', action='store_true',
                      help='start a calibration on a running node and follow it')
    p.add_argument('--node', default=None,
                   help='--client: the calibration node (default fivebar_calibration, '
                        'relative to this namespace)')
    p.add_argument('--wait', type=float, default=30.0, metavar='S',
                   help='seconds to wait for the rig (or the node) to appear (default 30)')
    p.add_argument('--timeout', type=float, default=0.0, metavar='S',
                   help='give up (cancelling the run) after S seconds; 0 = no limit (default)')
    p.add_argument('--corrected-pose', type=int, default=0, metavar='N',
                   help='after success, print N corrected_pose messages of the driver')
    p.add_argument('--json', action='store_true', help='print the result as JSON instead')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    p.add_argument('--verbose', action='store_true', help="--once: show the node's log")
    return p


def progress_line(state: str, point: int, total: int, eta: float, width: int = 30) -> str:
    """A one-line progress bar: ``[#####-----]  12/49 sweeping  eta 8 s``."""
    frac = point / total if total > 0 else 0.0
    fill = int(round(width * min(max(frac, 0.0), 1.0)))
    eta_text = f'eta {eta:.0f} s' if eta is not None and math.isfinite(eta) else ''
    return f'[{"#" * fill}{"-" * (width - fill)}] {point:4d}/{total:<4d} {state:<13} {eta_text}'


class ProgressBar:
    """Progress on stderr: redrawn in place on a terminal, a line per change of state otherwise."""

    def __init__(self, enabled: bool = True, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = hasattr(self.stream, 'isatty') and self.stream.isatty()
        self._last: tuple | None = None
        self._last_decile = -1

    def update(self, state: str, point: int, total: int, eta: float) -> None:
        if not self.enabled:
            return
        key = (state, point, total)
        if key == self._last:
            return
        if self.tty:
            self.stream.write('\r' + progress_line(state, point, total, eta))
            self.stream.flush()
        else:
            decile = int(10 * point / total) if total else 0
            if self._last is None or state != self._last[0] or decile != self._last_decile:
                self.stream.write(progress_line(state, point, total, eta) + '\n')
                self.stream.flush()
            self._last_decile = decile
        self._last = key

    def close(self) -> None:
        if self.enabled and self.tty and self._last is not None:
            self.stream.write('\n')
            self.stream.flush()


def _print_result(result: dict, as_json: bool) -> None:
    from fivebar_calibration import report
    if as_json:
        print(json.dumps(result, indent=2))
    else:
        print(report.table_text(result), end='')


def _fail_line(message: str) -> None:
    print(f'calibrate: {message}', file=sys.stderr)


def _raise_interrupt(signum, frame) -> None:
    # the first signal starts the clean shutdown (cancel the run, stop the robot); a second
    # one (a script's cleanup after Ctrl-C reached the whole group) must not break it off
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise KeyboardInterrupt()


def _init(ros_args: list[str]) -> None:
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    # our own SIGINT/SIGTERM handling: a run is cancelled (robot stopped) before we exit
    rclpy.init(args=['calibrate', *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    # explicitly: a process started in the background of a script inherits SIGINT ignored
    signal.signal(signal.SIGINT, _raise_interrupt)
    signal.signal(signal.SIGTERM, _raise_interrupt)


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


def _corrected_poses(node, topic: str, count: int, timeout: float) -> int:
    """Print ``count`` corrected_pose messages; returns how many were printed."""
    from geometry_msgs.msg import PoseStamped

    from fivebar_interfaces_py import qos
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
            while printed < count and time.monotonic() < deadline:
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


def run_node(ros_args: list[str]) -> int:
    """``calibrate``: the node until Ctrl-C (ros2/demos talker style main)."""
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from fivebar_calibration.calibration_node import CalibrationNode
    _init(ros_args)
    node = spinner = None
    try:
        node = CalibrationNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spinner = Spinner(executor)
        while not spinner.wait(0.2):
            pass
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:  # a bad start value: one FATAL line, no traceback
        from rclpy.logging import get_logger
        get_logger('calibrate').fatal(str(exc))
        return EXIT_USAGE
    finally:
        if node is not None:
            _cancel_and_wait(node, 15.0)
        _shutdown(spinner, node)
    return EXIT_OK


def _shutdown(spinner: Spinner | None, node) -> None:
    """Stop spinning (callbacks drained), then destroy the node and the context."""
    import rclpy
    if spinner is not None:
        spinner.stop()
    if node is not None:
        node.destroy_node()
    rclpy.try_shutdown()


def _cancel_and_wait(node, timeout: float) -> None:
    if not node.running:
        return
    node.cancel()
    node.wait_idle(timeout)


def run_once(args: argparse.Namespace, ros_args: list[str]) -> int:
    """``calibrate --once``."""
    from rclpy.executors import SingleThreadedExecutor

    from fivebar_calibration.calibration_node import CalibrationNode
    if not args.verbose:
        # the node's log would break up the progress bar; warnings and errors still show
        ros_args = [*(ros_args or ['--ros-args']), '--log-level', 'warn']
    _init(ros_args)
    node = spinner = None
    bar = ProgressBar(not args.quiet)
    code = EXIT_FAILED
    try:
        try:
            node = CalibrationNode()
        except ValueError as exc:
            _fail_line(str(exc))
            return EXIT_USAGE
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spinner = Spinner(executor)
        missing = node.wait_for_rig(args.wait)
        if missing:
            _fail_line(f'{missing} not found within {args.wait:g} s')
            return EXIT_NOT_FOUND
        ok, message = node.start()
        if not ok:
            _fail_line(message)
            return EXIT_FAILED
        deadline = time.monotonic() + args.timeout if args.timeout > 0 else math.inf
        while node.running:
            bar.update(*node.progress())
            if time.monotonic() > deadline:
                bar.close()
                node.cancel()
                _cancel_and_wait(node, 15.0)
                _fail_line(f'gave up after --timeout {args.timeout:g} s; the run was cancelled')
                return EXIT_FAILED
            node.wait_progress(0.1)
        bar.update(*node.progress())
        bar.close()
        result = node.last_result() or {}
        _print_result(result, args.json)
        if result.get('success'):
            code = EXIT_OK
            if args.corrected_pose > 0:
                _corrected_poses(node, node.corrected_pose_topic, args.corrected_pose, 5.0)
        else:
            _fail_line(result.get('message', 'failed'))
    except KeyboardInterrupt:
        bar.close()
        if node is not None and node.running:
            _fail_line('interrupted: cancelling the calibration (the robot stops)')
            _cancel_and_wait(node, 15.0)
        code = EXIT_INTERRUPTED
    finally:
        _shutdown(spinner, node)
    return code


def run_client(args: argparse.Namespace, ros_args: list[str]) -> int:
    """``calibrate --client``: start and follow a calibration on a running node."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from fivebar_interfaces_py import conversions, names, qos
    _init(ros_args)
    node = rclpy.create_node('calibrate_client')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = Spinner(executor)
    cal = args.node or names.CALIBRATION_NODE
    ns = node.get_namespace().rstrip('/')
    cal = cal if cal.startswith('/') else f'{ns}/{cal}'
    cond = threading.Condition()
    state = {'progress': None, 'results': [], 'heard': time.monotonic()}

    def on_progress(msg: DiagnosticStatus) -> None:
        with cond:
            state['progress'] = conversions.diagnostic_values(msg)
            state['heard'] = time.monotonic()
            cond.notify_all()

    def on_result(msg: String) -> None:
        try:
            data = json.loads(msg.data)
        except ValueError:
            return
        with cond:
            state['results'].append(data)
            cond.notify_all()

    node.create_subscription(DiagnosticStatus, f'{cal}/progress', on_progress, qos.LATCHED)
    node.create_subscription(String, f'{cal}/result', on_result, qos.LATCHED)
    start = node.create_client(Trigger, f'{cal}/start')
    cancel = node.create_client(Trigger, f'{cal}/cancel')
    bar = ProgressBar(not args.quiet)
    run_id = None
    code = EXIT_FAILED

    def call(client, timeout: float):
        future = client.call_async(Trigger.Request())
        end = time.monotonic() + timeout
        while not future.done() and time.monotonic() < end:
            with cond:
                cond.wait(0.05)
        return future.result() if future.done() else None

    try:
        if not start.wait_for_service(timeout_sec=args.wait):
            _fail_line(f'calibration node {cal} not found within {args.wait:g} s')
            return EXIT_NOT_FOUND
        answer = call(start, 120.0)
        if answer is None:
            _fail_line(f'no answer from {cal}/start')
            return EXIT_FAILED
        if not answer.success:
            _fail_line(answer.message)
            return EXIT_FAILED
        if not args.quiet:
            print(f'calibrate: {answer.message}', file=sys.stderr)
        m = re.search(r'run (\S+?):', answer.message)
        run_id = m.group(1) if m else None
        deadline = time.monotonic() + args.timeout if args.timeout > 0 else math.inf
        result = None
        with cond:
            state['heard'] = time.monotonic()
        while result is None:
            with cond:
                for r in state['results']:
                    if run_id is None or r.get('run') == run_id:
                        result = r
                p = state['progress']
                silent = time.monotonic() - state['heard']
                if result is None:
                    cond.wait(0.1)
            if result is None and silent > NODE_SILENT:
                bar.close()
                where = (f'{p.get(names.CAL_KEY_STATE, "?")}, point {p.get(names.CAL_KEY_POINT)} '
                         f'of {p.get(names.CAL_KEY_TOTAL)}') if p else 'unknown state'
                _fail_line(f'calibration node {cal} went silent during run {run_id} (no '
                           f'progress for {silent:.0f} s; last: {where}): killed or hung')
                return EXIT_FAILED
            if p is not None and (run_id is None or p.get('run') == run_id):
                bar.update(p.get(names.CAL_KEY_STATE, '?'), int(p.get(names.CAL_KEY_POINT, 0)),
                           int(p.get(names.CAL_KEY_TOTAL, 0)),
                           float(p.get(names.CAL_KEY_ETA, 'nan')))
            if time.monotonic() > deadline and result is None:
                call(cancel, 10.0)
                _fail_line(f'gave up after --timeout {args.timeout:g} s; the run was cancelled')
                return EXIT_FAILED
        bar.close()
        _print_result(result, args.json)
        if result.get('success'):
            code = EXIT_OK
            if args.corrected_pose > 0:
                driver = result.get('driver', f'{ns}/{names.DRIVER_NODE}')
                topic = f'{driver.rsplit("/", 1)[0]}/{names.CORRECTED_POSE}'
                _corrected_poses(node, topic, args.corrected_pose, 5.0)
        else:
            _fail_line(result.get('message', 'failed'))
    except KeyboardInterrupt:
        bar.close()
        if run_id is not None:
            _fail_line('interrupted: cancelling the calibration (the robot stops)')
            call(cancel, 10.0)
        code = EXIT_INTERRUPTED
    finally:
        _shutdown(spinner, node)
    return code


def main(argv: Sequence[str] | None = None) -> int:
    own, ros_args = split_args(sys.argv[1:] if argv is None else argv)
    p = parser()
    try:
        args = p.parse_args(own)
    except SystemExit as exc:  # -h (0) or a bad argument (2), as argparse decided
        return int(exc.code or 0)
    if args.node and not args.client:
        p.print_usage(sys.stderr)
        _fail_line('--node needs --client')
        return EXIT_USAGE
    if args.once:
        return run_once(args, ros_args)
    if args.client:
        return run_client(args, ros_args)
    return run_node(ros_args)


if __name__ == '__main__':
    sys.exit(main())
