#!/usr/bin/env python3
"""The multi-process fault tests, repeated under a concurrent CPU load; exits 1 on a failure.

    source scripts/env.sh && python bench/bench_fault_stress.py [--runs 20] [--load 2]

Starts ``--load`` busy processes (plain Python loops at the tests' priority; each stops by
itself after ``--max-seconds``) and runs ``pytest tests/test_faults.py -n 2`` (as scripts/test
runs it) ``--runs`` times in a row while they spin. Target (issue 8): every run passes.
Prints one line per run and a RESULT line with the pass count and the wall time per run.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _burn(seconds: float) -> None:
    end = time.monotonic() + seconds
    x = 0
    while time.monotonic() < end:
        x = (x * 1103515245 + 12345) % 2 ** 31


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--runs', type=int, default=20)
    p.add_argument('--load', type=int, default=2, help='busy processes (default 2: one a core)')
    p.add_argument('--max-seconds', type=float, default=3600.0,
                   help='the load stops by itself after this long')
    p.add_argument('-k', default='', help='pytest -k expression (default: all fault tests)')
    p.add_argument('--workers', type=int, default=2, help='pytest-xdist workers, as scripts/test')
    args = p.parse_args(argv)
    # SIGTERM ends the runs like Ctrl-C: the finally clauses stop the load and the tests
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    burners = [mp.Process(target=_burn, args=(args.max_seconds,), daemon=True)
               for _ in range(args.load)]
    for b in burners:
        b.start()
    passed, walls = 0, []
    try:
        for i in range(args.runs):
            cmd = [sys.executable, '-m', 'pytest', str(ROOT / 'tests' / 'test_faults.py'), '-q',
                   '-p', 'no:cacheprovider', '-n', str(args.workers)] + \
                (['-k', args.k] if args.k else [])
            t0 = time.monotonic()
            # a session of its own: a stop of this script stops pytest, its workers and nodes
            proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, text=True,
                                    start_new_session=True)
            try:
                stdout, _ = proc.communicate()
            finally:
                if proc.poll() is None:
                    os.killpg(proc.pid, signal.SIGTERM)
                    proc.wait(30.0)
            walls.append(time.monotonic() - t0)
            tail = (stdout.strip().splitlines() or ['(no output)'])[-1]
            ok = proc.returncode == 0
            passed += ok
            print(f'run {i + 1:2d}: {"pass" if ok else "FAIL"} in {walls[-1]:.1f} s: {tail}',
                  flush=True)
            if not ok:
                print(stdout[-4000:], flush=True)
    finally:
        for b in burners:
            b.terminate()
            b.join(5.0)
    if not walls:
        return 1
    print(f'RESULT fault tests under load {args.load}: {passed}/{args.runs} runs passed, '
          f'median {sorted(walls)[len(walls) // 2]:.1f} s per run')
    return 0 if passed == args.runs else 1


if __name__ == '__main__':
    sys.exit(main())
