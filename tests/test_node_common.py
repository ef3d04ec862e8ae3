"""The nodes' shared stop machinery (fivebar_driver.node_common), in the test's own process:
SIGTERM/SIGINT become a stop request, timer callbacks survive a context shut down under them."""

import os
import signal
import threading

import pytest
import rclpy
from rclpy.context import Context
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from fivebar_driver.node_common import StopSignals, while_context_ok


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
