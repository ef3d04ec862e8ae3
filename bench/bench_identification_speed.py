#!/usr/bin/env python3
"""Speed of the 5-parameter regression (issue 3 figures); exits 1 if a target is missed.

    source scripts/env.sh && python bench/bench_identification_speed.py [--repeat R] [--quick]

Data: N targets uniform in the +-25 mm square around the nominal home point, the paper's truth
with dL, sigma 0.01 mm per axis, displacement mode; free set home+lengths (5 parameters),
started from the nominal model. Targets:

* our regression (``regression.fit``, Gauss-Newton with the analytic Jacobian) on 100 000
  points in <= 1 s;
* linear growth: time per point at 10k, 30k, 100k and 300k points within +-35 % of the 100k
  figure (10k is printed but not judged: fixed costs such as the warm start weigh there);
* >= 10 x faster than ``scipy.optimize.least_squares`` with its default finite-difference
  Jacobian (``least_squares(residuals, x0, args=(problem,))``: TRF, 2-point differences) on the
  same data and the same residual function, measured side by side in this run: the two fits
  alternate, ``--repeat`` runs each, best of each (the median ratio of the rounds is printed
  too). For context the
  run also times least_squares with our analytic Jacobian (TRF and LM) and the full
  ``identify`` call (fit plus intervals, covariance, statistics).

Timings are the best of ``--repeat`` runs (default 5), wall clock, on whatever else the machine
is doing: the load average is printed with them. ``--blas-threads 1`` runs with a one-thread
BLAS: scipy's TRF makes BLAS/LAPACK calls at every iteration, and on a busy 2-core machine the
threaded BLAS's spinning workers slow it 2-3 x (the fit itself makes no BLAS call over the
rows), so the one-thread figure is the baseline at its best.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
from scipy.optimize import least_squares

from fivebar_calibration.identification import build_problem, identify
from fivebar_calibration.identification import model_fit as mf
from fivebar_calibration.identification.analysis.statistics import covariance
from fivebar_calibration.identification.solvers import regression as reg
from fivebar_calibration.identification.study import paper_truth, simulate_sweep
from fivebar_interfaces_py.model import kinematics as kin


def data(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    center = kin.home_point(kin.NOMINAL)
    targets = center + rng.uniform(-0.025, 0.025, (n, 2))
    sw = simulate_sweep(paper_truth(True), targets, mode='displacement', noise=0.01e-3,
                        rng=rng)
    prob, _ = build_problem(sw, 'home+lengths', 'displacement', kin.NOMINAL)
    return sw, prob


def best_times(fns: dict, repeat: int) -> dict:
    """{name: (best wall time, last output, every round's time)}, the fns run in turn for
    ``repeat`` rounds: interleaved, a change of the machine's load hits every fn alike (timed
    one after the other, a burst of load during one fn's runs biased the ratio either way)."""
    times: dict = {k: [] for k in fns}
    outs: dict = {}
    for _ in range(repeat):
        for k, fn in fns.items():
            t = time.perf_counter()
            outs[k] = fn()
            times[k].append(time.perf_counter() - t)
    return {k: (min(times[k]), outs[k], times[k]) for k in fns}


def best_time(fn, repeat: int):
    best, out = np.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--repeat', type=int, default=5)
    ap.add_argument('--quick', action='store_true', help='small sizes only (smoke run)')
    ap.add_argument('--blas-threads', type=int, default=0,
                    help='run with OPENBLAS_NUM_THREADS=N (0: as the environment has it); the '
                         "threaded BLAS slows scipy's least_squares on a busy 2-core machine")
    args = ap.parse_args()
    if args.blas_threads > 0 and os.environ.get('OPENBLAS_NUM_THREADS') != str(args.blas_threads):
        # fixed when numpy loads its BLAS: run again with it set
        env = {**os.environ, 'OPENBLAS_NUM_THREADS': str(args.blas_threads)}
        os.execve(sys.executable, [sys.executable, *sys.argv], env)
    sizes = (2000, 5000, 10000) if args.quick else (10_000, 30_000, 100_000, 300_000)
    ref = sizes[-2]
    print(f'load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; best of '
          f'{args.repeat}; OPENBLAS_NUM_THREADS {os.environ.get("OPENBLAS_NUM_THREADS", "unset")}')
    per_point = {}
    for n in sizes:
        _, prob_n = data(n)
        t, res = best_time(lambda p=prob_n: reg.fit(p), args.repeat)
        per_point[n] = t / n
        print(f'  ours (gn, analytic)  N = {n:7d}: {t:7.3f} s  {t / n * 1e6:6.2f} us/point  '
              f'{res.n_iter} full-data iterations, {res.nfev} residual / {res.njev} Jacobian '
              f'evaluations incl. the warm start ({res.message})')
    sw, prob = data(ref)
    # scipy's default: TRF with 2-point finite differences on the same residual function;
    # timed interleaved with ours, the same number of runs each
    side = best_times({'ours': lambda: reg.fit(prob),
                       'fd': lambda: least_squares(mf.residuals, prob.x0, args=(prob,))},
                      args.repeat)
    t_ours, ours, rounds_ours = side['ours']
    t_fd, fd, rounds_fd = side['fd']
    se = np.sqrt(np.diag(covariance(ours.residuals, ours.jac)))
    t_trf, trf = best_time(lambda: least_squares(mf.residuals, prob.x0, jac=mf.jacobian,
                                                 args=(prob,)), max(1, args.repeat - 1))
    t_lm, lm = best_time(lambda: least_squares(mf.residuals, prob.x0, jac=mf.jacobian,
                                               args=(prob,), method='lm'),
                         max(1, args.repeat - 1))
    t_id, rep = best_time(lambda: identify(sw, param_set='home+lengths'),
                          max(1, args.repeat - 1))
    print(f'  side by side at N = {ref}:')
    print(f'    ours (gn, analytic Jacobian)          {t_ours:7.3f} s  nfev {ours.nfev}, '
          f'njev {ours.njev}')
    for name, t, r in (('least_squares trf, 2-point (default)', t_fd, fd),
                       ('least_squares trf, analytic jac', t_trf, trf),
                       ('least_squares lm, analytic jac', t_lm, lm)):
        dev = np.max(np.abs(r.x - ours.x) / se)
        print(f'    {name:38s}{t:7.3f} s  nfev {r.nfev}, njev {r.njev}; '
              f'{t / t_ours:5.1f} x ours; estimate differs by {dev:.2g} standard errors')
    print(f'    identify() (fit + statistics)         {t_id:7.3f} s  ({rep.message})')
    pair = np.array(rounds_fd) / np.array(rounds_ours)
    print(f'INFO default least_squares / ours round by round: median {np.median(pair):.1f} x, '
          f'range {pair.min():.1f}-{pair.max():.1f} x over {pair.size} interleaved rounds')
    # where the time goes: the shared kinematics (fivebar_interfaces_py) evaluated once
    q = kin.NOMINAL.home + sw.dq
    t_fk, c = best_time(lambda: kin.forward(q, kin.NOMINAL), args.repeat)
    t_sing, _ = best_time(lambda: kin.singularity_measures(q, c.values, kin.NOMINAL),
                          args.repeat)
    t_pj, _ = best_time(lambda: kin.param_jacobian(q, kin.NOMINAL), args.repeat)
    print(f'INFO kinematics at N = {ref}: forward {t_fk * 1e3:.0f} ms (of which singularity '
          f'classification {t_sing * 1e3:.0f} ms), param_jacobian {t_pj * 1e3:.0f} ms; the '
          f'default least_squares made {fd.nfev + fd.njev * prob.n_free} residual evaluations, '
          f'ours {ours.nfev} residual + {ours.njev} Jacobian evaluations')
    speedup = t_fd / t_ours
    pp = np.array([per_point[n] for n in sizes if n >= sizes[1]])
    linear = bool(np.all(np.abs(pp / per_point[ref] - 1) <= 0.35))
    ok_time = t_ours <= 1.0
    ok_speed = speedup >= 10.0
    print(f'RESULT speed: {ref} points in {t_ours:.3f} s (target <= 1 s): '
          f'{"ok" if ok_time else "MISSED"}')
    print('RESULT scaling: ' + ', '.join(f'{n // 1000}k {per_point[n] * 1e6:.2f}'
                                         for n in sizes)
          + f' us/point (judged from {sizes[1] // 1000}k, within +-35 % of {ref // 1000}k): '
          f'{"ok" if linear else "MISSED"}')
    print(f'RESULT vs scipy least_squares default finite differences: {speedup:.1f} x faster '
          f'(target >= 10 x): {"ok" if ok_speed else "MISSED"}')
    missed = [k for k, v in (('time', ok_time), ('scaling', linear), ('speedup', ok_speed))
              if not v]
    print('SUMMARY: ' + ('all speed targets met' if not missed
                         else f'missed: {", ".join(missed)}'))
    return 1 if missed else 0


if __name__ == '__main__':
    sys.exit(main())
