"""Two drivers of one name on one ROS domain: the later one stops at start, with one FATAL line
and exit 1, so that no run mixes their services and parameters; a driver restarted right after
a SIGKILL is not taken for a namesake (the killed one's endpoints stay in the graph for the DDS
lease, but its latched status, the evidence used, died with it). Driver processes over DDS;
the pure ordering rule in-process."""

from __future__ import annotations

import pytest
from rosutil import wait_until
from test_driver_ros import driver_args

from fivebar_driver.nodes.driver import started_before

NAMESAKE = 'another node named /fivebar_driver runs on this ROS domain'


def test_the_later_process_is_the_one_that_yields():
    a, b = '100 11@host', '200 12@host'
    assert started_before(a, b) and not started_before(b, a)
    assert not started_before(a, a) and not started_before('', a) and not started_before(a, '')


@pytest.mark.ros
def test_a_second_driver_of_the_same_name_stops_at_start_a_restarted_one_does_not(spawn):
    killed = spawn('fivebar_driver', 'driver', *driver_args())
    killed.wait_for_log('ready:')
    killed.kill()                     # no goodbye: its endpoints linger in the graph
    first = spawn('fivebar_driver', 'driver', *driver_args())
    first.wait_for_log('ready:')
    second = spawn('fivebar_driver', 'driver', *driver_args())
    wait_until(lambda: not second.alive(), 30, 'the second driver to stop')
    log = second.log()
    assert second.proc.returncode == 1, log
    lines = [ln for ln in log.splitlines() if NAMESAKE in ln]
    assert len(lines) == 1 and lines[0].startswith('[FATAL]'), log
    assert 'Traceback' not in log
    # the first had matched its peers by then: the killed one did not count as a namesake
    assert first.alive() and NAMESAKE not in first.log(), first.log()
