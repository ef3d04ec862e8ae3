#!/usr/bin/env python3
"""Soak benchmark: 20 calibrations back to back on one rig; exits 1 on any failure or on more
than 10 % resident-memory growth of any node from the 2nd run to the 20th.

    source scripts/env.sh && python bench/bench_soak.py [--runs 20] [--time-scale 200]

Driver, interferometer and calibration node run as the installed executables, each in its own
process, in a ROS domain of their own (tests/rig.py, the same rig as tests/test_soak.py, whose
short form runs in CI). RSS is VmRSS from /proc/<pid>/status after each run. Prints one line per
run and a RESULT line (for the README).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from rig import (  # noqa: E402
    SOAK_CALIBRATION,
    SOAK_MAX_GROWTH,
    SOAK_RATE,
    Calibration,
    calibration_args,
    driver_args,
    interferometer_args,
    soak,
)
from rosutil import NodeProcess, RosHarness, allocate_domain, ros_env  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=20)
    ap.add_argument('--time-scale', type=float, default=200.0)
    args = ap.parse_args()
    with allocate_domain() as domain, tempfile.TemporaryDirectory(prefix='fivebar-soak-') as tmp:
        env = ros_env(domain)
        logs = Path(tmp) / 'logs'
        procs = {
            'driver': NodeProcess('fivebar_driver', 'driver', driver_args(
                'paper_experiment', args.time_scale, SOAK_RATE), env, logs),
            'interferometer': NodeProcess('fivebar_driver', 'interferometer',
                                          interferometer_args(SOAK_RATE), env, logs),
            'calibration': NodeProcess('fivebar_calibration', 'calibrate', calibration_args(
                Path(tmp) / 'out', *SOAK_CALIBRATION), env, logs),
        }
        ros = RosHarness(domain, 'fivebar_bench_soak')
        try:
            seen = soak(Calibration(ros), procs, args.runs, log=print)
        finally:
            ros.close()
            for p in reversed(list(procs.values())):
                p.stop()
    name, growth = seen.worst()
    ok = not seen.failures and growth <= SOAK_MAX_GROWTH
    for f in seen.failures:
        print(f'FAILED {f}')
    print(f'RESULT soak: {seen.summary()}; worst {name} {100 * growth:+.1f} % (target <= '
          f'{100 * SOAK_MAX_GROWTH:.0f} %): {"ok" if ok else "MISSED"}')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
