#!/usr/bin/env python3
"""Interrupt ``scripts/run`` at random moments; check that what it says is what happened.

    source scripts/env.sh && python bench/bench_interrupts.py [--trials 20] [--seed 13]

One uninterrupted run first measures how long a run takes (T); then each trial starts
``scripts/run`` (a small, fast calibration, a fresh ``ROS_HOME``) and signals it at a moment
drawn uniformly from [0, 1.1 T] (seeded): Ctrl-C as a terminal sends it (SIGINT to the process
group) on even trials, SIGTERM to the script alone on odd ones. Each trial passes only if the
printed outcome, the exit code, the run's report.json (``state``, ``adopted``, ``rolled_back``,
``interrupted_in``) and calibration.yaml agree:

* exit 0: report success and adopted, calibration.yaml written; said ``completed before the
  interrupt took effect`` unless the signal came after the calibration had ended; a cancel the
  node recorded before ``persisting`` must not have let the run complete;
* exit 130: said ``cancelled, nothing adopted`` / ``rolled back`` / ``before ... started``; the
  report (if the run got one) cancelled and not adopted, no calibration.yaml; the state named
  is the report's ``interrupted_in``;
* anything else (exit 1: failed or outcome unknown, exit 2) is an inconsistency;

and no ``Traceback`` in its output or in any node's log. The driver's parameters are taken from
the report (``adopted`` at the end of the run) and the presence of a new calibration.yaml: the
script stops the driver before a reader could ask it. Public tools only: Python and the
installed executables (``scripts/run``). Prints a line per trial and RESULT lines; exits 1 on
any inconsistency.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))

from rosutil import allocate_domain, ros_env  # noqa: E402

RUN = ROOT / 'scripts' / 'run'
#: Small and fast, but every step of a real run (plots too, so persisting takes a moment).
CALIBRATION = ('-p', 'grid_size:=3', '-p', 'samples_per_point:=5', '-p', 'verify_points:=2',
               '-p', 'plots:=true')
TIME_SCALE = '5'
STATE_WORDS = re.compile(r'interrupted during (\w+)|interrupted after the run ended \((\w+)\)')


@dataclass
class Trial:
    k: int
    signal: str
    at: float                    # s after the start
    delivered: bool = False      # the script was still running when signalled
    code: int | None = None
    took: float = 0.0            # s from the signal to the exit
    kind: str = '?'
    said_state: str | None = None
    problems: list = field(default_factory=list)


def run_once(env: dict, at: float | None, sig: signal.Signals | None, tmp: Path):
    """Run scripts/run, signalled ``at`` s after its start; (code, out, err, delivered, took)."""
    out_path, err_path = tmp / 'run.out', tmp / 'run.err'
    with open(out_path, 'wb') as out, open(err_path, 'wb') as err:
        proc = subprocess.Popen([str(RUN), *CALIBRATION], env=env, stdout=out, stderr=err,
                                stdin=subprocess.DEVNULL, start_new_session=True)
        delivered, t_sig = False, time.monotonic()
        try:
            if at is not None:
                try:
                    proc.wait(timeout=at)   # the random moment (a timer, not a synchronisation)
                except subprocess.TimeoutExpired:
                    t_sig = time.monotonic()
                    if sig == signal.SIGINT:
                        os.killpg(proc.pid, signal.SIGINT)    # Ctrl-C on a terminal
                    else:
                        proc.send_signal(signal.SIGTERM)       # a supervisor's stop
                    delivered = True
            proc.wait(timeout=180)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
    took = time.monotonic() - t_sig
    return (proc.returncode, out_path.read_text(errors='replace'),
            err_path.read_text(errors='replace'), delivered, took)


def node_logs(err: str) -> dict[str, str]:
    """The node logs of the run (scripts/run names their folder), by file name."""
    m = re.search(r'logs in (\S+)', err)
    if not m or not Path(m.group(1)).is_dir():
        return {}
    return {p.name: p.read_text(errors='replace') for p in Path(m.group(1)).glob('*.log')}


def traceback_of(text: str) -> str | None:
    """The exception line ending the first traceback in ``text``, if there is one."""
    if 'Traceback' not in text:
        return None
    tail = text[text.index('Traceback'):].splitlines()
    for line in tail[1:]:
        if line and not line.startswith((' ', 'Traceback', 'During handling', 'The above')):
            return line.strip()
    return tail[0]


def report_of(err: str) -> dict | None:
    m = re.search(r'output (\S+)\s*$', err, re.MULTILINE)
    if not m:
        return None
    try:
        return json.loads((Path(m.group(1)) / 'report.json').read_text())
    except (OSError, ValueError):
        return None


def judge(t: Trial, out: str, err: str, logs: dict[str, str], report: dict | None,
          yaml: bool) -> None:
    """Fill ``t.kind``, ``t.said_state`` and ``t.problems`` from what the trial left."""
    p = t.problems
    for what, text in (('output', out + err), *logs.items()):
        exc = traceback_of(text)
        if exc:
            p.append(f'Traceback in {what}: {exc}')
    m = STATE_WORDS.search(err)
    t.said_state = (m.group(1) or m.group(2)) if m else None
    if report and t.said_state and report.get('interrupted_in') not in (None, t.said_state):
        p.append(f'said {t.said_state}, report interrupted_in {report["interrupted_in"]}')
    if t.code == 0:
        t.kind = 'completed' if 'completed before the interrupt took effect' in err else \
            'finished'
        if t.delivered and t.kind == 'finished' and 'calibrate: started run' in err and \
                report and report.get('cancel_requested'):
            p.append('the cancel reached the node, yet no "completed before" was said')
        late = (None, 'persisting', 'done')
        if report and report.get('cancel_requested') and report.get('interrupted_in') not in late:
            p.append(f'a cancel during {report["interrupted_in"]} did not stop the run (the node '
                     'completes a run only once persisting)')
        if not (report and report.get('success') and report.get('adopted')):
            p.append('exit 0 without a successful, adopted report')
        if not yaml:
            p.append('exit 0 without calibration.yaml')
    elif t.code == 130:
        rolled = 'rolled back' in err
        before = re.search(r'before (a|the) run started|before the calibration started', err)
        t.kind = 'rolled back' if rolled else 'before start' if before else \
            'cancelled' if 'nothing adopted' in err else '?'
        if t.kind == '?':
            p.append('exit 130 without the words of a cancel')
        if yaml:
            p.append('exit 130 but calibration.yaml written')
        if report is not None:
            if report.get('state') != 'cancelled' or report.get('adopted'):
                p.append(f'exit 130 but report state {report.get("state")}, adopted '
                         f'{report.get("adopted")}')
            if 'rolled_back' in report and bool(report['rolled_back']) != rolled:
                p.append(f'said rolled back {rolled}, report rolled_back {report["rolled_back"]}')
    else:
        last = err.strip().splitlines()[-1] if err.strip() else ''
        t.kind = f'exit {t.code}'
        p.append(f'exit {t.code}: {last}')
    if not t.delivered and t.code != 0:
        p.append('not interrupted, yet it did not succeed')


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--trials', type=int, default=20)
    ap.add_argument('--seed', type=int, default=13)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    trials: list[Trial] = []
    with allocate_domain() as domain:
        base = ros_env(domain, FIVEBAR_TIME_SCALE=TIME_SCALE)
        for name in ('FIVEBAR_MODE', 'FIVEBAR_PROFILE'):
            base.pop(name, None)
        with tempfile.TemporaryDirectory(prefix='fivebar-bench-int-') as tmp:
            env = dict(base, ROS_HOME=f'{tmp}/ros_home', TMPDIR=tmp)
            t0 = time.monotonic()
            code, _, err, _, _ = run_once(env, None, None, Path(tmp))
            whole = time.monotonic() - t0
            if code != 0:
                print(f'RESULT interrupts: the uninterrupted run failed (exit {code}): '
                      f'{err.strip().splitlines()[-1:]}')
                return 1
        print(f'uninterrupted run: {whole:.1f} s; moments drawn from [0, {1.1 * whole:.1f}] s')
        for k in range(args.trials):
            sig = signal.SIGINT if k % 2 == 0 else signal.SIGTERM
            t = Trial(k + 1, sig.name, rng.uniform(0.0, 1.1 * whole))
            with tempfile.TemporaryDirectory(prefix='fivebar-bench-int-') as tmp:
                env = dict(base, ROS_HOME=f'{tmp}/ros_home', TMPDIR=tmp)
                t.code, out, err, t.delivered, t.took = run_once(env, t.at, sig, Path(tmp))
                yaml = (Path(tmp) / 'ros_home' / 'fivebar_calibration' /
                        'calibration.yaml').is_file()
                judge(t, out, err, node_logs(err), report_of(err), yaml)
            trials.append(t)
            print(f'trial {t.k:2d}: {t.signal} at {t.at:5.2f} s '
                  f'{"" if t.delivered else "(after the exit) "}-> exit {t.code} '
                  f'{t.kind}{f" ({t.said_state})" if t.said_state else ""}'
                  + (f', {t.took:.2f} s to exit' if t.delivered else '')
                  + (f'; INCONSISTENT: {"; ".join(t.problems)}' if t.problems else ''))
    return summary(trials, args.seed)


def summary(trials: list[Trial], seed: int) -> int:
    bad = [t for t in trials if t.problems]
    kinds: dict[str, int] = {}
    for t in trials:
        key = t.kind + (f' ({t.said_state})' if t.said_state else '')
        kinds[key] = kinds.get(key, 0) + 1
    took = [t.took for t in trials if t.delivered]
    print(f'RESULT interrupts: {len(trials)} trials (seed {seed}), {len(trials) - len(bad)} '
          f'consistent, {len(bad)} inconsistent: '
          + ', '.join(f'{n} {k}' for k, n in sorted(kinds.items())))
    if took:
        print(f'RESULT interrupt to exit (rig stopped): median {statistics.median(took):.2f} s, '
              f'max {max(took):.2f} s over {len(took)} delivered signals')
    for t in bad:
        print(f'RESULT inconsistent trial {t.k} ({t.signal} at {t.at:.2f} s): '
              + '; '.join(t.problems))
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())
