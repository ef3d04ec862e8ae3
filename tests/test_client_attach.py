"""``calibrate --client --attach``: follow a run already in progress on a running node.

A run started elsewhere (``~/start`` called by another client, here the test) is followed from
its latched ``~/progress`` as if this client had started it: the progress, the outcome from the
node's record, and Ctrl-C cancels it. A plain ``--client`` that finds a run going says how to
attach; ``--attach`` with no run going says there is none. Installed executables, each in a
process of its own, in a ROS domain of the test's own.
"""

from __future__ import annotations

import signal

import pytest
from rig import NOMINAL_HOME, NOMINAL_LENGTHS, Calibration, Client, start_rig
from rosutil import wait_until

from fivebar_interfaces_py.contract import names

pytestmark = pytest.mark.ros

NOMINAL = {names.P_HOME_POSITION: NOMINAL_HOME, names.P_LINK_LENGTHS: NOMINAL_LENGTHS}
#: Slow and long enough that the run is still sweeping after two clients started (a client
#: takes seconds to start on a loaded machine): real-time moves, 36 points of 20 samples. The
#: test cancels it during the sweep.
SLOW = 1.0
LONG_RUN = ('-p', 'plots:=false', '-p', 'grid_size:=6', '-p', 'samples_per_point:=20')


def test_a_client_attaches_to_a_run_in_progress_follows_it_and_cancels_it_on_ctrl_c(
        spawn, ros, ros_domain, tmp_path):
    out = tmp_path / 'out'
    start_rig(spawn, out=out, time_scale=SLOW, rate=200.0, cal_extra=LONG_RUN)
    cal = Calibration(ros)
    answer = cal.start()
    assert answer.success, answer.message
    run = cal.run_id(answer)
    cal.wait_point(1, 60)

    # a plain client finds the run going: refused, with the way to follow it
    plain = Client(ros_domain, '--quiet', log_dir=tmp_path / 'clients')
    code, _, err = plain.wait(60)
    assert code == 1, err
    assert err.strip().splitlines()[-1].startswith('calibrate: already running: ')
    assert err.strip().endswith('(calibrate --client --attach follows it)'), err

    attached = Client(ros_domain, '--attach', log_dir=tmp_path / 'clients')
    wait_until(lambda: 'calibrate: attached to run' in attached.stderr() or
               attached.proc.poll() is not None, 60, 'the client to attach')
    line = next(x for x in attached.stderr().splitlines() if 'attached to run' in x)
    assert line.startswith(f'calibrate: attached to run {run} (sweeping, point ')
    assert line.endswith('on /fivebar_calibration; Ctrl-C cancels it')
    point = cal.point()
    cal.wait_point(point + 1, 60)   # it follows: the progress bar on stderr moves
    wait_until(lambda: 'sweeping' in attached.stderr().split(line, 1)[1], 30,
               'the progress bar of the attached client')
    attached.proc.send_signal(signal.SIGINT)
    code, _, err = attached.wait(90)
    assert code == 130, err
    assert 'interrupted during sweeping: cancelled, nothing adopted' in err, err
    result = cal.result(run)
    assert result['state'] == 'cancelled' and not result['adopted']
    assert cal.driver_params() == NOMINAL
    assert not (out / 'calibration.yaml').exists()

    # nothing going on now: nothing to attach to
    idle = Client(ros_domain, '--attach', '--quiet', log_dir=tmp_path / 'clients')
    code, _, err = idle.wait(60)
    assert code == 1, err
    assert err.strip().splitlines()[-1] == ('calibrate: no run in progress on '
                                            '/fivebar_calibration to attach to (it is '
                                            'cancelled); calibrate --client starts one')
