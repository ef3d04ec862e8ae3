"""``fivebarctl``: the rig's services, parameters, status and topics from a shell, with no ``ros2``
command (a venv install has none; with a ROS install ``ros2 service call`` etc. work as well).

    fivebarctl call NODE SERVICE          a std_srvs/Trigger service: home, stop, reset_fault,
                                          confirm_calibration (driver); zero, interrupt_beam
                                          (interferometer); start, cancel, repeatability
                                          (calibration node). Prints the answer.
    fivebarctl param get NODE NAME...     the values, as YAML (``[0.785398, 2.356194]``)
    fivebarctl param set NODE NAME VALUE [NAME VALUE ...]
                                          one atomic write through the node's standard parameter
                                          services; VALUE is read as ``ros2 param set`` reads it
                                          (YAML: ``2.0``, ``[0.7, 2.4]``, ``true``, ``'[]'``;
                                          ``1e-5`` is a double)
    fivebarctl param list NODE            every parameter with its value
    fivebarctl status [NODE]              the latched status: the driver's ``~/status``
                                          (default), the calibration node's ``~/progress``, the
                                          interferometer's entry of ``/diagnostics``
    fivebarctl echo TOPIC [--once | -n N] messages of a topic (``corrected_pose``,
                                          ``fivebar_calibration/result``: JSON, latched, ...)
    fivebarctl nodes                      the nodes on this ROS_DOMAIN_ID

NODE and TOPIC are ROS names; relative ones resolve in this process's namespace
(``--ros-args -r __ns:=/robot1``), as ``calibrate --client --node`` does. ``--wait S`` (default
10): how long the node, service or topic may take to appear. ``--json``: one JSON object per
answer, value or message.

Exit codes: 0 done; 1 the node refused (its reason is printed) or nothing came within
``--timeout``; 2 bad input (no such service or parameter on a node that is there, a value
that cannot be sent, bad arguments); 3 not found within ``--wait``; 130 interrupted (a service
call already sent may still take effect). Every failure is one line on stderr.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, NoReturn, TypeVar

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.srv import (
    DescribeParameters,
    GetParameters,
    ListParameters,
    SetParametersAtomically,
)
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger

from fivebar_calibration.cli import ctl_values as cv
from fivebar_calibration.cli.args import int_at_least, seconds, split_args
from fivebar_interfaces_py.contract import names, naming, qos

PROG = 'fivebarctl'
EXIT_OK, EXIT_REFUSED, EXIT_USAGE, EXIT_NOT_FOUND, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
#: Seconds a node that is there (its endpoints discovered) may take to show a service or topic
#: more before it counts as not having it: endpoints of one node are discovered together.
GRACE = 1.5
TRIGGER = 'std_srvs/srv/Trigger'
T = TypeVar('T')


class CtlError(Exception):
    """Ends the command: the exit code and the one line for stderr."""

    def __init__(self, code: int, line: str) -> None:
        super().__init__(line)
        self.code, self.line = code, line


class Interrupted(Exception):
    """SIGINT or SIGTERM (polled in the waits: never raised into rclpy)."""


STOP = threading.Event()


def _on_signal(_signum: int, _frame: Any) -> None:
    STOP.set()


# -- arguments ------------------------------------------------------------------------------------

class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:   # one line, no usage dump
        raise CtlError(EXIT_USAGE, f'{self.prog}: error: {message} (see {PROG} -h)')


def parser() -> argparse.ArgumentParser:
    common = _Parser(add_help=False)
    common.add_argument('--wait', type=seconds, default=10.0, metavar='S',
                        help='seconds the node, service or topic may take to appear (default 10)')
    common.add_argument('--json', action='store_true', help='print JSON instead')
    p = _Parser(prog=PROG, description=(__doc__ or '').replace('``', ''),
                formatter_class=argparse.RawDescriptionHelpFormatter,
                epilog=f'{PROG} COMMAND -h: the options of a command.')
    sub = p.add_subparsers(dest='command', required=True, metavar='COMMAND')
    c = sub.add_parser('call', parents=[common], help='call a std_srvs/Trigger service')
    c.add_argument('node', help='the node, e.g. fivebar_driver')
    c.add_argument('service', help='its service, e.g. home (or ~/home)')
    c.add_argument('--timeout', type=seconds, default=0.0, metavar='S',
                   help='give up waiting for the answer after S s (default 0: no limit)')
    pp = sub.add_parser('param', help='read or write parameters')
    psub = pp.add_subparsers(dest='action', required=True, metavar='ACTION')
    g = psub.add_parser('get', parents=[common], help='print parameter values')
    g.add_argument('node')
    g.add_argument('names', nargs='+', metavar='NAME')
    s = psub.add_parser('set', parents=[common],
                        help='write parameters (one atomic set; values as YAML)')
    s.add_argument('node')
    s.add_argument('pairs', nargs='+', metavar='NAME VALUE')
    ls = psub.add_parser('list', parents=[common], help='every parameter and its value')
    ls.add_argument('node')
    st = sub.add_parser('status', parents=[common], help="a node's latched status")
    st.add_argument('node', nargs='?', default='fivebar_driver',
                    help='default fivebar_driver')
    e = sub.add_parser('echo', parents=[common], help="print a topic's messages")
    e.add_argument('topic')
    count = e.add_mutually_exclusive_group()
    count.add_argument('--once', action='store_const', const=1, dest='count',
                       help='one message, then exit')
    count.add_argument('-n', type=int_at_least(1), dest='count', metavar='N',
                       help='N messages, then exit (default: until Ctrl-C)')
    e.add_argument('--timeout', type=seconds, default=0.0, metavar='S',
                   help='with --once / -n: give up after S s (default 0: no limit)')
    sub.add_parser('nodes', parents=[common], help='the nodes on this ROS_DOMAIN_ID')
    return p


# -- ROS ------------------------------------------------------------------------------------------

def _fqn(namespace: str, name: str) -> str:
    return namespace.rstrip('/') + '/' + name


def _split(fqn: str) -> tuple[str, str]:
    ns, name = fqn.rsplit('/', 1)
    return ns or '/', name


def _domain() -> str:
    return os.environ.get('ROS_DOMAIN_ID', '0') or '0'


class Ctl:
    """This command's node and its waits: all in the main thread, spun between looks."""

    def __init__(self, node: Any, wait: float) -> None:
        self.node, self.wait = node, wait
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(node)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()

    def spin(self, step: float = 0.05) -> None:
        if STOP.is_set():
            raise Interrupted
        self.executor.spin_once(timeout_sec=step)

    def until(self, look: Callable[[], T], timeout: float) -> T | None:
        """``look()``'s first truthy value, spinning between looks; None after ``timeout``."""
        end = time.monotonic() + timeout
        while True:
            value = look()
            if value:
                return value
            if time.monotonic() >= end:
                return None
            self.spin()

    def resolve(self, name: str) -> str:
        if name.startswith('~'):
            raise CtlError(EXIT_USAGE, f'{name}: a private name needs its node: give NODE and '
                                       'the name without ~/')
        return naming.resolve(self.node.get_namespace(), name)

    # -- the graph --------------------------------------------------------------------------------
    def nodes(self) -> list[str]:
        return sorted(_fqn(ns, n) for n, ns in self.node.get_node_names_and_namespaces()
                      if not n.startswith('_'))

    def _endpoints(self, fqn: str) -> tuple[dict[str, list[str]], dict[str, list[str]]]:
        """(services, published topics) of a node, name -> types; empty while not there."""
        ns, name = _split(fqn)
        try:
            services = self.node.get_service_names_and_types_by_node(name, ns)
            topics = self.node.get_publisher_names_and_types_by_node(name, ns)
        except Exception:   # noqa: BLE001 - rclpy raises while the node is not (yet) known
            return {}, {}
        return dict(services), dict(topics)

    def endpoint(self, fqn: str, look: Callable[[dict, dict], T | None],
                 missing: Callable[[dict, dict], str]) -> T:
        """Wait for ``look(services, topics)`` of node ``fqn`` to give a value. The node not
        there within --wait: exit 3; there but without it GRACE s later: exit 2 with
        ``missing(services, topics)``."""
        end = time.monotonic() + self.wait
        seen = None
        while True:
            services, topics = self._endpoints(fqn)
            value = look(services, topics)
            if value:
                return value
            now = time.monotonic()
            if seen is None and (services or topics):
                seen = now
            if seen is not None and now - seen >= GRACE:
                raise CtlError(EXIT_USAGE, missing(services, topics))
            if now >= end:
                if seen is not None or fqn in self.nodes():
                    raise CtlError(EXIT_USAGE, missing(services, topics))
                raise CtlError(EXIT_NOT_FOUND, f'node {fqn} not found within {self.wait:g} s '
                                               f'(ROS_DOMAIN_ID {_domain()}; {PROG} nodes '
                                               'lists the nodes there)')
            self.spin()

    def answer(self, client: Any, request: Any, timeout: float, what: str) -> Any:
        """A service's answer (``timeout`` 0: no limit); exit 1 when none came in time."""
        future = client.call_async(request)
        end = time.monotonic() + timeout if timeout > 0 else float('inf')
        while not future.done():
            if time.monotonic() >= end:
                raise CtlError(EXIT_REFUSED, f'no answer from {what} within {timeout:g} s')
            try:
                self.spin()
            except Interrupted:
                raise CtlError(EXIT_INTERRUPTED, f'interrupted before {what} answered (the '
                                                 'request was sent: it may still take '
                                                 'effect)') from None
        return future.result()

    def client(self, srv_type: type, name: str) -> Any:
        client = self.node.create_client(srv_type, name)
        if not self.until(client.service_is_ready, self.wait):
            raise CtlError(EXIT_NOT_FOUND, f'service {name} not ready within {self.wait:g} s')
        return client


# -- call -----------------------------------------------------------------------------------------

def call(ctl: Ctl, args: argparse.Namespace) -> int:
    fqn = ctl.resolve(args.node)
    service = f'{fqn}/{args.service.removeprefix("~/").strip("/")}'

    def missing(services: dict, _topics: dict) -> str:
        triggers = sorted(s.rsplit('/', 1)[1] for s, t in services.items() if TRIGGER in t)
        has = f'its Trigger services: {", ".join(triggers)}' if triggers else \
            'it has no Trigger services'
        return f'{fqn} has no service {args.service} ({has})'

    types = ctl.endpoint(fqn, lambda s, _t: s.get(service), missing)
    if TRIGGER not in types:
        hint = f'; {PROG} param reads and writes parameters' if 'rcl_interfaces' in \
            types[0] else ''
        raise CtlError(EXIT_USAGE, f'{service} is a {types[0]} service; {PROG} call calls '
                                   f'{TRIGGER} services{hint}')
    res = ctl.answer(ctl.client(Trigger, service), Trigger.Request(), args.timeout, service)
    if args.json:
        print(json.dumps({'service': service, 'success': bool(res.success),
                          'message': res.message}))
    elif res.success:
        print(res.message or 'done')
    if not res.success:
        if not args.json:
            print(f'{PROG}: {service}: {res.message or "refused"}', file=sys.stderr)
        return EXIT_REFUSED
    return EXIT_OK


# -- param ----------------------------------------------------------------------------------------

class Params:
    """The standard parameter services of one node."""

    def __init__(self, ctl: Ctl, node: str) -> None:
        self.ctl = ctl
        self.fqn = fqn = ctl.resolve(node)
        listing = f'{fqn}/list_parameters'
        ctl.endpoint(fqn, lambda s, _t: listing in s,
                     lambda _s, _t: f'{fqn} has no parameter services')
        self._types = (ListParameters, DescribeParameters, GetParameters,
                       SetParametersAtomically)
        self._clients: dict[str, Any] = {}

    def _call(self, which: int, service: str, request: Any) -> Any:
        srv = self._types[which]
        if service not in self._clients:
            self._clients[service] = self.ctl.client(srv, f'{self.fqn}/{service}')
        return self.ctl.answer(self._clients[service], request, max(self.ctl.wait, 5.0),
                               f'{self.fqn}/{service}')

    def names(self) -> list[str]:
        srv = self._types[0]
        res = self._call(0, 'list_parameters', srv.Request(prefixes=[], depth=0))
        return sorted(res.result.names)

    def check(self, wanted: Sequence[str]) -> None:
        known = self.names()
        for name in wanted:
            if name not in known:
                raise CtlError(EXIT_USAGE, f'{self.fqn} has no parameter {name}'
                                           f'{cv.close_names(name, known)}')

    def get(self, wanted: Sequence[str]) -> list[Any]:
        res = self._call(2, 'get_parameters', self._types[2].Request(names=list(wanted)))
        if len(res.values) != len(wanted):
            raise CtlError(EXIT_REFUSED, f'{self.fqn} did not give {", ".join(wanted)}')
        return [parameter_value_to_python(v) for v in res.values]

    def types(self, wanted: Sequence[str]) -> list[int]:
        res = self._call(1, 'describe_parameters', self._types[1].Request(names=list(wanted)))
        if len(res.descriptors) != len(wanted):
            return [cv.NOT_SET] * len(wanted)
        return [int(d.type) for d in res.descriptors]

    def set(self, values: Sequence[tuple[str, int, Any]]) -> tuple[bool, str]:
        msgs = [Parameter(n, Parameter.Type(t), v).to_parameter_msg() for n, t, v in values]
        res = self._call(3, 'set_parameters_atomically',
                         self._types[3].Request(parameters=msgs))
        return bool(res.result.successful), res.result.reason


def param(ctl: Ctl, args: argparse.Namespace) -> int:
    if args.action == 'set' and len(args.pairs) % 2:
        raise CtlError(EXIT_USAGE, f'{PROG} param set: give NAME VALUE pairs (a value is '
                                   f'missing after {args.pairs[-1]})')
    params = Params(ctl, args.node)
    if args.action == 'list':
        names = params.names()
        values = params.get(names) if names else []
        if args.json:
            print(json.dumps({n: cv.plain(v) for n, v in zip(names, values, strict=True)}))
        for n, v in zip(names, values, strict=True):
            if not args.json:
                print(f'{n}: {cv.format_value(v)}')
        return EXIT_OK
    if args.action == 'get':
        params.check(args.names)
        values = params.get(args.names)
        if args.json:
            print(json.dumps({n: cv.plain(v) for n, v in zip(args.names, values, strict=True)}))
        elif len(values) == 1:
            print(cv.format_value(values[0]))
        else:
            for n, v in zip(args.names, values, strict=True):
                print(f'{n}: {cv.format_value(v)}')
        return EXIT_OK
    pairs = list(zip(args.pairs[::2], args.pairs[1::2], strict=True))
    params.check([n for n, _ in pairs])
    declared = params.types([n for n, _ in pairs])
    parsed = []
    for (name, text), want in zip(pairs, declared, strict=True):
        kind, value = cv.parse_value(text, want)
        parsed.append((name, kind, value, text, want))
    try:
        ok, reason = params.set([(n, k, v) for n, k, v, _, _ in parsed])
    except (TypeError, ValueError) as exc:   # a value rclpy cannot hold (an integer too large)
        raise CtlError(EXIT_USAGE, f'{PROG} param set: {exc}') from None
    if not ok:
        hints = ''.join(cv.type_hint(t, k, w) for _, k, _, t, w in parsed if k != w)
        raise CtlError(EXIT_REFUSED, f'{params.fqn} refused: {reason or "no reason given"}'
                                     f'{hints}')
    if args.json:
        print(json.dumps({n: cv.plain(v) for n, _, v, _, _ in parsed}))
    else:
        for n, _, v, _, _ in parsed:
            print(f'set {params.fqn} {n} = {cv.format_value(v)}')
    return EXIT_OK


# -- status and echo ------------------------------------------------------------------------------

def _status_data(msg: Any) -> dict:
    return {'name': msg.name, 'level': cv.level_name(msg.level), 'message': msg.message,
            'values': {kv.key: kv.value for kv in msg.values}}


def _print_status(msg: Any, as_json: bool) -> None:
    if as_json:
        print(json.dumps(_status_data(msg)))
    else:
        print(cv.status_text(msg.name, msg.level, msg.message,
                             [(kv.key, kv.value) for kv in msg.values]))
    sys.stdout.flush()


def _subscribe_latched(ctl: Ctl, msg_type: type, topic: str, got: list) -> Any:
    return qos.subscription(ctl.node, msg_type, topic, got.append, qos.LATCHED)


def status(ctl: Ctl, args: argparse.Namespace) -> int:
    fqn = ctl.resolve(args.node)
    status_type = 'diagnostic_msgs/msg/DiagnosticStatus'
    own = (f'{fqn}/{names.DRIVER_STATUS[2:]}', f'{fqn}/{names.CAL_PROGRESS[2:]}')

    def look(_services: dict, topics: dict) -> str | None:
        for topic in own:
            if status_type in topics.get(topic, ()):
                return topic
        if 'diagnostic_msgs/msg/DiagnosticArray' in topics.get(names.DIAGNOSTICS, ()):
            return names.DIAGNOSTICS
        return None

    topic = ctl.endpoint(fqn, look,
                         lambda _s, _t: f'{fqn} publishes no status (no ~/status, ~/progress '
                                        f'or {names.DIAGNOSTICS})')
    got: list = []
    if topic == names.DIAGNOSTICS:
        # not latched: the node's entry comes with its next publication (its period)
        qos.subscription(ctl.node, DiagnosticArray, topic, got.append, qos.STATE)

        def mine() -> Any:
            return next((s for m in got for s in m.status if s.name == fqn), None)
    else:
        _subscribe_latched(ctl, DiagnosticStatus, topic, got)

        def mine() -> Any:
            return got[-1] if got else None
    msg = ctl.until(mine, max(ctl.wait, 2.0))
    if msg is None:
        raise CtlError(EXIT_REFUSED, f'no status from {fqn} on {topic} within '
                                     f'{max(ctl.wait, 2.0):g} s')
    _print_status(msg, args.json)
    return EXIT_OK


def _message_type(type_name: str) -> type:
    pkg, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def _qos_of(infos: Sequence[Any]) -> Any:
    """A subscription QoS that every publisher of the topic matches (as ros2 topic echo)."""
    reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=10,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _print_message(msg: Any, as_json: bool, first: bool) -> None:
    data = cv.message_data(msg)
    if hasattr(msg, 'level') and hasattr(msg, 'values') and hasattr(msg, 'hardware_id'):
        if not first and not as_json:
            print('---')
        _print_status(msg, as_json)
        return
    if as_json:
        if isinstance(data, dict) and list(data) == ['data'] and isinstance(data['data'], str):
            try:
                data = json.loads(data['data'])   # a JSON record (~/result): as itself
            except ValueError:
                pass
        print(json.dumps(data, allow_nan=False))
    else:
        if not first:
            print('---')
        print(cv.message_text(msg, data))
    sys.stdout.flush()


def echo(ctl: Ctl, args: argparse.Namespace) -> int:
    topic = ctl.resolve(args.topic)
    infos = ctl.until(lambda: ctl.node.get_publishers_info_by_topic(topic), ctl.wait)
    if not infos:
        known = [t for t, _ in ctl.node.get_topic_names_and_types()]
        raise CtlError(EXIT_NOT_FOUND, f'no publisher of {topic} within {ctl.wait:g} s '
                                       f'(ROS_DOMAIN_ID {_domain()})'
                                       f'{cv.close_names(topic, known)}')
    type_name = infos[0].topic_type
    try:
        msg_type = _message_type(type_name)
    except (ImportError, AttributeError, ValueError):
        raise CtlError(EXIT_USAGE, f'{topic}: message type {type_name} is not installed '
                                   'here') from None
    got: list = []
    qos.subscription(ctl.node, msg_type, topic, got.append, _qos_of(infos))
    want = args.count or 0
    end = time.monotonic() + args.timeout if args.timeout > 0 and want else float('inf')
    printed = 0
    try:
        while not want or printed < want:
            while got and (not want or printed < want):
                _print_message(got.pop(0), args.json, printed == 0)
                printed += 1
            if want and printed >= want:
                break
            if time.monotonic() >= end:
                raise CtlError(EXIT_REFUSED, f'{printed} of {want} messages on {topic} within '
                                             f'{args.timeout:g} s')
            ctl.spin(0.1)
    except Interrupted:
        if want:   # stopped before the messages asked for
            raise CtlError(EXIT_INTERRUPTED, f'interrupted after {printed} of {want} '
                                             f'messages on {topic}') from None
    return EXIT_OK   # an echo without a count ends with Ctrl-C: that is its normal end


def nodes(ctl: Ctl, args: argparse.Namespace) -> int:
    """The nodes once discovery has settled (the list unchanged for a second)."""
    end = time.monotonic() + ctl.wait
    last, since = ctl.nodes(), time.monotonic()
    while time.monotonic() < end and not (last and time.monotonic() - since >= 1.0):
        ctl.spin(0.1)
        now = ctl.nodes()
        if now != last:
            last, since = now, time.monotonic()
    if not last:
        raise CtlError(EXIT_NOT_FOUND, f'no nodes found within {ctl.wait:g} s '
                                       f'(ROS_DOMAIN_ID {_domain()})')
    print(json.dumps(last) if args.json else '\n'.join(last))
    return EXIT_OK


COMMANDS: dict[str, Callable[[Ctl, argparse.Namespace], int]] = {
    'call': call, 'param': param, 'status': status, 'echo': echo, 'nodes': nodes}


def main(argv: Sequence[str] | None = None) -> int:
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    own, ros_args = split_args(sys.argv[1:] if argv is None else argv)
    ctl = None
    try:
        try:
            args = parser().parse_args(own)
        except SystemExit as exc:   # -h
            return int(exc.code or 0)
        try:
            rclpy.init(args=[PROG, *ros_args], signal_handler_options=SignalHandlerOptions.NO)
        except Exception as exc:   # noqa: BLE001 - bad ROS arguments: one line
            text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise CtlError(EXIT_USAGE, f'{PROG}: bad ROS arguments ({type(exc).__name__}: '
                                       f'{text})') from None
        node = rclpy.create_node(f'_{PROG}_{os.getpid()}', start_parameter_services=False,
                                 enable_rosout=False)
        ctl = Ctl(node, args.wait)
        return COMMANDS[args.command](ctl, args)
    except CtlError as exc:
        line = exc.line if exc.line.startswith(f'{PROG}') else f'{PROG}: {exc.line}'
        print(line, file=sys.stderr)
        return exc.code
    except Interrupted:
        print(f'{PROG}: interrupted', file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:   # | head: the reader has gone, nothing more to say
        # stdout to /dev/null: the flush at exit would fail on the closed pipe again
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    finally:
        if ctl is not None:
            ctl.close()
        try:
            rclpy.try_shutdown()
        except Exception:   # noqa: BLE001 - shutting down: nothing left to tell
            pass


if __name__ == '__main__':
    sys.exit(main())
