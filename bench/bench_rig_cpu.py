#!/usr/bin/env python3
"""Benchmark: the CPU an idle rig costs, per process, with a reference of the machine's speed.

Starts the installed driver, interferometer and calibration node as the multi-process tests do
(``tests/rig.py``: driver and interferometer at ``--rate`` Hz, no calibration running), waits
``--settle`` s for them to be up, then reads each process's CPU time (``/proc/<pid>/stat``, user
+ system) over ``--seconds`` s. What an idle rig costs is what every multi-process test pays for
as long as it runs, on a 2-core machine shared by two test workers.

    source scripts/env.sh && python bench/bench_rig_cpu.py [--rate 250] [--seconds 10] [--runs 3]

The machine's speed varies from day to day here (the same commands have taken twice as long):
each line also gives the time of a fixed pure-Python loop (10 million additions), measured just
before, so figures from different days can be compared. A benchmark, not a test: it sleeps while
it measures, and its figure depends on the machine's load.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE',
                      str(ROOT / 'tests' / 'fastdds_discovery.xml'))

from rig import start_rig  # noqa: E402
from rosutil import NodeProcess, allocate_domain, ros_env  # noqa: E402

TICK = os.sysconf('SC_CLK_TCK')


def cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def reference_loop() -> float:
    """Seconds for 10 million additions in a Python loop: this machine's speed today."""
    t0 = time.perf_counter()
    s = 0
    for i in range(10_000_000):
        s += i
    return time.perf_counter() - t0


def one_run(rate: float, settle: float, seconds: float) -> dict[str, float]:
    tmp = Path(tempfile.mkdtemp(prefix='bench_rig_cpu_'))
    with allocate_domain() as domain:
        procs: list[NodeProcess] = []

        def spawn(package, name, *args, env=None):
            p = NodeProcess(package, name, list(args), ros_env(domain, **(env or {})),
                            tmp / 'logs')
            procs.append(p)
            return p
        try:
            rig = start_rig(spawn, out=tmp / 'out', rate=rate)
            rig.calibration.wait_for_log('ready:', 30.0)
            time.sleep(settle)   # a benchmark: the nodes' start-up is not what it measures
            pids = {'driver': rig.driver.proc.pid, 'interferometer': rig.interferometer.proc.pid,
                    'calibration': rig.calibration.proc.pid}
            c0 = {n: cpu_seconds(p) for n, p in pids.items()}
            t0 = time.monotonic()
            time.sleep(seconds)
            dt = time.monotonic() - t0
            return {n: (cpu_seconds(p) - c0[n]) / dt * 100.0 for n, p in pids.items()}
        finally:
            for p in reversed(procs):
                p.interrupt()
            for p in reversed(procs):
                p.stop()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--rate', type=float, default=250.0, help='driver/interferometer rate, Hz')
    ap.add_argument('--seconds', type=float, default=10.0)
    ap.add_argument('--settle', type=float, default=3.0)
    ap.add_argument('--runs', type=int, default=3)
    args = ap.parse_args()
    for k in range(args.runs):
        ref = reference_loop()
        got = one_run(args.rate, args.settle, args.seconds)
        load = os.getloadavg()[0]
        print(f'run {k + 1}: rate {args.rate:g} Hz, idle rig, % of a core: '
              + ', '.join(f'{n} {v:.1f}' for n, v in got.items())
              + f'; total {sum(got.values()):.1f} %; reference loop {ref:.2f} s; load {load:.2f}',
              flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
