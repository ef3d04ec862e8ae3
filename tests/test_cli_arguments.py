"""Command-line values a user gets wrong, and a node renamed on the command line.

* A value that cannot mean what was typed is refused with one line and exit 2, never read as
  "use the default": ``identify --counts-per-revolution 0``, ``calibrate --wait -1``.
* ``-r __node:=NAME`` (as ``ros2 launch``'s ``name=`` passes it) renames every node of the
  process; the companion feed node keeps its own name (``NAME_feed``), so rcl has no two rosout
  publishers of one name to warn about.
"""

from __future__ import annotations

import dataclasses
import subprocess

import pytest
import rclpy
import yaml
from ident_helpers import paper_truth, run_main, sweep
from rclpy.context import Context
from rosutil import allocate_domain, executable, ros_env
from sensor_msgs.msg import JointState

from fivebar_calibration.cli import identify as identify_cli
from fivebar_calibration.cli.args import calibrate_parser
from fivebar_calibration.formats.sweep_csv import write_sweep
from fivebar_calibration.sweep.record import make_meta
from fivebar_interfaces_py.contract import qos
from fivebar_interfaces_py.runtime.feed import Feed

CPR = 4194304


@pytest.fixture(scope='module')
def sweep_with_cpr(tmp_path_factory):
    """A sweep CSV whose meta lines carry the encoder's counts per revolution."""
    path = tmp_path_factory.mktemp('cpr') / 'sweep.csv'
    sw = sweep('displacement', noise=1e-5, seed=1, true=paper_truth(True))
    sw = dataclasses.replace(sw, meta=make_meta('displacement', noise_sigma=sw.meta['noise_sigma'],
                                                 counts_per_revolution=CPR))
    write_sweep(path, sw)
    return path


def _one_line(proc, code: int = 2) -> str:
    assert proc.returncode == code, (proc.stdout, proc.stderr)
    assert 'Traceback' not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    return lines[0]


@pytest.mark.parametrize('value', ['0', '-5', '2.5', 'many'])
def test_identify_refuses_a_counts_per_revolution_that_is_no_positive_integer(
        sweep_with_cpr, value):
    proc = run_main(identify_cli.main, '-i', str(sweep_with_cpr), '--export', 'cia402',
                    '--counts-per-revolution', value)
    line = _one_line(proc)
    assert line.startswith('identify: error: argument --counts-per-revolution'), line
    assert proc.stdout == ''   # no export made with another value


def test_identify_takes_a_given_counts_per_revolution_over_the_sweeps(sweep_with_cpr):
    given = run_main(identify_cli.main, '-i', str(sweep_with_cpr), '--export', 'cia402',
                     '--counts-per-revolution', str(CPR // 4))
    own = run_main(identify_cli.main, '-i', str(sweep_with_cpr), '--export', 'cia402')
    assert given.returncode == own.returncode == 0, (given.stderr, own.stderr)
    assert yaml.safe_load(given.stdout)['counts_per_revolution'] == CPR // 4
    assert yaml.safe_load(own.stdout)['counts_per_revolution'] == CPR


@pytest.mark.parametrize('args, words', [
    (('--once', '--wait', '-1'), 'argument --wait: must be 0 or more seconds, got -1'),
    (('--once', '--wait', 'nan'), 'argument --wait: must be 0 or more seconds, got nan'),
    (('--client', '--timeout', '-3'), 'argument --timeout: must be 0 or more seconds'),
    (('--client', '--corrected-pose', '-2'), 'argument --corrected-pose: must be an integer'),
])
def test_calibrate_refuses_a_negative_wait_timeout_or_pose_count(capsys, args, words):
    # the parser calibrate's main uses (main itself installs signal handlers: not in pytest)
    with pytest.raises(SystemExit) as exit_:
        calibrate_parser().parse_args(list(args))
    assert exit_.value.code == 2
    assert words in capsys.readouterr().err.strip().splitlines()[-1]
    assert calibrate_parser().parse_args(['--once', '--wait', '0']).wait == 0.0


def test_the_feed_keeps_its_own_name_under_a_node_name_remap_and_the_topic_remaps():
    with allocate_domain() as domain:
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain, args=[
            'calibrate', '--ros-args', '-r', '__node:=cal_b', '-r', 'joint_states:=js_b'])
        parent = feed = None
        try:
            parent = rclpy.create_node('fivebar_calibration', context=ctx)
            assert parent.get_name() == 'cal_b'
            feed = Feed(parent)
            assert feed.node.get_name() == 'cal_b_feed'
            sub = feed.subscribe(JointState, 'joint_states', lambda _m: None, qos.STATE)
            assert sub.topic_name == '/js_b'   # the process's other remaps still apply
        finally:
            if feed is not None:
                feed.close()
            if parent is not None:
                parent.destroy_node()
            rclpy.try_shutdown(context=ctx)


@pytest.mark.ros
def test_calibrate_once_renamed_on_the_command_line_says_one_line_and_no_rcl_warning():
    with allocate_domain() as domain:
        proc = subprocess.run(
            [str(executable('fivebar_calibration', 'calibrate')), '--once', '--wait', '0.5',
             '--ros-args', '-r', '__node:=cal_b'], env=ros_env(domain), capture_output=True,
            text=True, timeout=60, stdin=subprocess.DEVNULL)
    line = _one_line(proc, code=3)
    assert line == 'calibrate: the driver /fivebar_driver not found within 0.5 s', proc.stderr
    assert 'already registered' not in proc.stderr + proc.stdout
