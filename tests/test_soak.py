"""Soak: calibrations back to back on one rig, no failure and no memory growth.

The short form (5 runs: enough to see the +17 % a run's uncollected matplotlib garbage once
added by the 5th run) runs in CI; ``@pytest.mark.long`` (FIVEBAR_LONG=1) runs the 20 of the
issue, as bench/bench_soak.py does. RSS is each node's VmRSS (/proc/<pid>/status) after each
run; the growth is measured from the 2nd run (the 1st loads what a run needs once: matplotlib,
the identification library) to the last and must stay within 10 %.
"""

from __future__ import annotations

import pytest
from rig import SOAK_CALIBRATION, SOAK_MAX_GROWTH, SOAK_RATE, Calibration, soak, start_rig

pytestmark = pytest.mark.ros


def _soak(spawn, ros, tmp_path, runs: int) -> None:
    procs = start_rig(spawn, out=tmp_path / 'out', rate=SOAK_RATE, cal_extra=SOAK_CALIBRATION)
    cal = Calibration(ros)
    seen = soak(cal, {'driver': procs.driver, 'interferometer': procs.interferometer,
                      'calibration': procs.calibration}, runs, log=print)
    print(seen.summary())
    assert seen.failures == [], seen.failures
    _, growth = seen.worst()
    assert growth <= SOAK_MAX_GROWTH, seen.summary()
    for p in procs:
        assert p.alive() and 'Traceback' not in p.log()


def test_soak_short(spawn, ros, tmp_path):
    _soak(spawn, ros, tmp_path, 5)


@pytest.mark.long
def test_soak_20_calibrations(spawn, ros, tmp_path):
    _soak(spawn, ros, tmp_path, 20)
