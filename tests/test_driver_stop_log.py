"""A requested stop is no error: cancelling a homing logs INFO, not ERROR (one DriverNode in
this process, conftest.make_driver; its loop ticked by hand, its log read from stderr)."""

from __future__ import annotations

from std_srvs.srv import Trigger

from fivebar_driver.control.controller import HOMING, UNHOMED


def test_stopping_a_homing_logs_info_and_answers_the_home_call(make_driver, capfd):
    node = make_driver()
    c = node.controller
    assert c.start_homing() is None
    node._tick()
    assert c.state == HOMING
    capfd.readouterr()
    res = node._on_stop(Trigger.Request(), Trigger.Response())
    assert res.success and c.state == UNHOMED
    err = capfd.readouterr().err
    lines = [ln for ln in err.splitlines() if 'homing aborted by ~/stop' in ln]
    assert lines and all(ln.startswith('[INFO]') for ln in lines), err
    assert '[ERROR]' not in err, err
    assert node.last_command.startswith('accepted: stop')
