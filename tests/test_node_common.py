"""The nodes' shared stop machinery (fivebar_driver.nodes.common), in the test's own process:
SIGTERM/SIGINT become a stop request, timer callbacks survive a context shut down under them,
the nodes' fixed-rate loop (``Ticker``) keeps its rate beside the executor's callbacks."""

import os
import signal
import threading
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rosutil import ros_context

from fivebar_driver.nodes.common import StopSignals, spin_once_locked, while_context_ok
from fivebar_driver.nodes.common import Ticker as Loop


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_a_signal_becomes_a_stop_request_and_handlers_are_restored(sig):
    before = signal.getsignal(sig)
    stop = StopSignals()
    woken = threading.Event()
    stop.attach(woken.set)
    try:
        os.kill(os.getpid(), sig)
        assert woken.wait(5.0), 'no wake-up within 5 s'
        assert stop.requested.is_set() and stop.received == sig.name
        os.kill(os.getpid(), sig)   # a second one changes nothing (and kills nothing)
    finally:
        stop.close()
    assert signal.getsignal(sig) == before
    assert stop.received == sig.name


class Ticker:
    """A node-like object with a context and a callback that fails as publish does."""

    def __init__(self, context: Context, shut_down_midway: bool = False):
        self.context = context
        self.calls = 0
        self.shut_down_midway = shut_down_midway

    @while_context_ok
    def tick(self) -> str:
        self.calls += 1
        if self.shut_down_midway:   # another thread shuts the context down mid-callback
            self.context.shutdown()
        raise _rclpy.RCLError("Failed to publish: publisher's context is invalid")


def test_timer_callbacks_are_guarded_against_a_shut_down_context(ros_domain):
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    t = Ticker(context)
    with pytest.raises(_rclpy.RCLError):   # a live context: the error is real, it propagates
        t.tick()
    context.shutdown()
    assert t.tick() is None and t.calls == 1   # gone: the callback does not even run


def test_a_context_that_goes_during_the_callback_ends_it_quietly(ros_domain):
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    t = Ticker(context, shut_down_midway=True)
    assert t.tick() is None and t.calls == 1


@pytest.fixture
def loop_node():
    with ros_context() as context:
        node = rclpy.create_node('ticker_test', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        yield node, executor
        executor.shutdown()
        node.destroy_node()


def test_the_loop_ticks_at_its_rate_never_beside_a_callback_and_stops_at_once(loop_node):
    node, executor = loop_node
    inside = threading.Event()
    overlaps, ticks = [], []
    rate = [200.0]

    def tick():
        if inside.is_set():
            overlaps.append('tick during a callback')
        ticks.append(time.monotonic())

    ticker = Loop(node, lambda: 1.0 / rate[0], tick, 'test-loop')
    guard = node.create_guard_condition(lambda: (inside.set(), time.sleep(0.02), inside.clear()))
    t_start = time.monotonic()
    ticker.start()
    end = t_start + 1.0
    while time.monotonic() < end:
        guard.trigger()               # a 20 ms callback every 0.1 s: the loop waits for it
        spin_once_locked(executor, ticker.lock, 0.05)
        time.sleep(0.08)
    rate[0] = 50.0                    # read at every cycle: a new rate applies at once
    t_change = time.monotonic()
    while time.monotonic() < t_change + 1.0:
        spin_once_locked(executor, ticker.lock, 0.05)
    ticker.stop()
    stopped = len(ticks)
    assert overlaps == []
    # counted over fixed windows: the loops above may overrun theirs on a loaded machine (47
    # ticks were once counted from t_change + 0.1 s to a stop() that came late)
    fast = [t for t in ticks if t <= t_start + 1.0]
    slow = [t for t in ticks if t_change + 0.1 < t <= t_change + 1.0]
    # the callbacks hold the loop back 0.2 s in all: up to 40 ticks lost, never a burst
    assert 100 <= len(fast) <= 201, len(fast)
    assert 25 <= len(slow) <= 46, len(slow)   # 50 Hz over 0.9 s: 45 (still 200 Hz: ~180)
    time.sleep(0.1)
    assert len(ticks) == stopped      # no tick after stop() returned


def test_an_exception_in_the_loop_is_raised_on_the_executors_thread(loop_node):
    node, executor = loop_node

    def tick():
        raise RuntimeError('backend gone')

    ticker = Loop(node, lambda: 0.01, tick, 'test-loop')
    ticker.start()
    with pytest.raises(RuntimeError, match='backend gone'):
        end = time.monotonic() + 5.0
        while time.monotonic() < end:
            spin_once_locked(executor, ticker.lock, 0.1)
    ticker.stop()


def test_a_future_completed_by_the_loop_resumes_its_awaiting_callback(loop_node):
    """No timer wakes the executor at the loop's rate: ``wake`` makes it resume the awaiter."""
    from rclpy.task import Future
    node, executor = loop_node
    waiter: Future = Future()
    answered = threading.Event()
    ticker = None

    def tick():
        if not waiter.done():
            waiter.set_result(True)
            ticker.wake()

    async def awaiting():
        await waiter
        answered.set()

    executor.create_task(awaiting)
    spin_once_locked(executor, None, 0.1)          # the task runs up to its await
    ticker = Loop(node, lambda: 0.01, tick, 'test-loop')
    ticker.start()
    t0 = time.monotonic()
    while not answered.is_set() and time.monotonic() - t0 < 5.0:
        spin_once_locked(executor, ticker.lock, 10.0)   # would block 10 s without the wake
    ticker.stop()
    assert answered.is_set() and time.monotonic() - t0 < 2.0
