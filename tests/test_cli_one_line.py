"""One line where one line is promised, for what only a process shows: ``identify`` writing to a
pipe whose reader has gone (``identify ... --json | head -c 600``), and ``scripts/run`` given
arguments that are no ROS arguments of the calibration node (refused before anything starts).
"""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import pytest
from ident_helpers import sweep
from rosutil import executable

from fivebar_calibration.formats.sweep_csv import write_sweep
from fivebar_calibration.identification.study import paper_truth

RUN = Path(__file__).resolve().parents[1] / 'scripts' / 'run'


def test_identify_to_a_reader_that_stopped_reading_ends_quietly(tmp_path):
    csv = tmp_path / 'sweep.csv'
    write_sweep(csv, sweep('displacement', noise=1e-5, seed=1, true=paper_truth(True)))
    exe = str(executable('fivebar_calibration', 'identify'))
    read, write = os.pipe()
    os.close(read)   # the reader has gone before the first byte (head -c 600, sooner)
    try:
        gone = subprocess.run([exe, '-i', str(csv), '--json'], stdout=write,
                              stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write)
    # the identification's exit code (a good sweep: 0), nothing on stderr
    assert gone.returncode == 0 and gone.stderr == '', gone.stderr


@pytest.mark.parametrize('args, words', [
    (('--bogus',), "run: unknown argument '--bogus': the calibration node's parameters are "
                   'given as -p NAME:=VALUE (scripts/run -h)'),
    (('grid_size:=3',), 'run: grid_size:=3: a parameter is given as -p grid_size:=3'),
    (('-p', 'grid_size:=3', '-p'), 'run: -p needs a value (-p NAME:=VALUE)'),
    (('--param', 'mode:=absolute'), 'use FIVEBAR_MODE=absolute scripts/run'),
], ids=['flag', 'no-p', 'trailing-p', 'param-mode'])
def test_scripts_run_refuses_what_is_no_ros_argument_at_once(tmp_path, args, words):
    env = {**os.environ, 'ROS_HOME': str(tmp_path / 'ros_home'), 'TMPDIR': str(tmp_path)}
    t0 = time.monotonic()
    proc = subprocess.run([str(RUN), *args], env=env, capture_output=True, text=True,
                          timeout=30, stdin=subprocess.DEVNULL)
    took = time.monotonic() - t0
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count('\n') == 1 and proc.stderr.endswith(words + '\n'), proc.stderr
    assert took < 5.0 and not list(tmp_path.iterdir()), 'nothing may start'
