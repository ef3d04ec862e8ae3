"""A node's high-rate subscriptions on a companion node spun by rclpy's EventsExecutor.

rclpy's ``SingleThreadedExecutor`` rebuilds its wait set from every entity of its nodes at each
wake-up: on this project's 2-core machine a message at 500 Hz cost ~0.6 ms of CPU on a bare
node and ~1.0 ms on a node with ~20 services and clients (the calibration node has about 25).
rclpy's ``EventsExecutor`` (``rclpy.experimental``, in the pinned rclpy 7.1.6) takes the same
messages for ~0.18 ms each. It is used here only for what it does well: subscriptions, on a
node of their own (``<parent>_feed``, the parent's namespace, no parameter services), spun with
``spin_once`` in a thread of its own. Its ``spin()`` does not release the GIL while it waits,
so it is never called; services, clients, timers and guard conditions stay on the parent.

The callbacks run on the feed's thread: they must be safe beside the parent's executor. With
``lock`` (the driver's and interferometer's loop lock, ``node_common.Ticker``) each runs under it.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile

from fivebar_interfaces_py.contract import qos

#: Longest wait (s) of one spin_once: how long ``close`` may wait for the thread.
SPIN_PERIOD = 0.1


class Feed:
    """``subscribe`` as ``qos.subscription``, then ``start``; ``close`` before the parent goes."""

    def __init__(self, parent: Node, lock: threading.RLock | None = None,
                 suffix: str = 'feed') -> None:
        self._lock = lock
        name = f'{parent.get_name()}_{suffix}'
        # a node-name remap given to the process (``-r __node:=cal_b``, as ros2 launch's
        # ``name=`` passes it) applies to every node of the context: the feed would take the
        # parent's name, and rcl warns of two rosout publishers for it. A rule of the node's
        # own comes before the global ones; the other global remaps still apply.
        self.node = rclpy.create_node(name, namespace=parent.get_namespace(),
                                      context=parent.context, start_parameter_services=False,
                                      cli_args=['--ros-args', '-r', f'__node:={name}'])
        self._executor = EventsExecutor(context=parent.context)
        self._executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name=self.node.get_name(),
                                        daemon=True)

    def subscribe(self, msg_type: type, topic: str, callback: Callable[[Any], None],
                  profile: QoSProfile) -> Any:
        lock = self._lock
        if lock is not None:
            inner = callback

            def callback(msg: Any) -> None:
                with lock:
                    inner(msg)
        return qos.subscription(self.node, msg_type, topic, callback, profile)

    def start(self) -> None:
        if not self._thread.is_alive() and not self._stop.is_set():
            self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.node.context.ok():
            self._executor.spin_once(timeout_sec=SPIN_PERIOD)

    def close(self) -> None:
        """Stop the thread (within SPIN_PERIOD), then the executor and the node."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()
        self._executor.shutdown()
        self.node.destroy_node()
