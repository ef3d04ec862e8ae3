#!/usr/bin/env python3
"""Accuracy benchmarks of the identification (issue 3 figures); exits 1 if a target is missed.

    source scripts/env.sh && python bench/bench_identification_accuracy.py [--quick] [--seed S]
        [--only efficiency coverage extended poses]

1. efficiency: regression RMSE / CRB <= 1.05 for every free parameter over 200 trials, both
   measurement models, home and home+lengths, on the paper's conditions where the fitted model
   is the true one (home: sigma 0.01 / 0.001 mm without dL; home+lengths: with and without dL).
   The CRB is sigma sqrt(diag((J^T J)^-1)) from the same Jacobian at the truth. A plain RMSE
   from 200 trials carries a sampling error of about 1 / sqrt(2 * 200) = 5 %, so even an exactly
   efficient estimator shows ratios scattered by +-5 % around 1, and the largest of the 48
   ratios lands near 1.1 by chance. The target is therefore judged on the control-variate
   estimate of the same RMSE over the same 200 trials: MSE_cv = mean(d^2) - mean(d_lin^2) +
   CRB^2, with d the estimate's error and d_lin = (J^T J)^-1 J^T n the error of the linearised
   efficient estimator for the same noise n (E[d_lin^2] = CRB^2 exactly), which cancels the
   sampling noise the two share and leaves that of the nonlinear excess (its standard error is
   printed). The plain ratios over 200 and over the 1000 coverage trials are printed too.
2. coverage: the 95 % intervals over 1000 trials (same configurations): pooled over all free
   parameters and cases within 94-96 %, each parameter within 92-98 %.
3. extended: a robot outside the paper's model (four different link lengths, the
   interferometer frame rotated by 5e-4 rad); held-out mean error (8-fold cross-validation)
   with the extended set <= 1.2 x the noise floor, with home+lengths >= 3 x. Noise floor: the
   expected mean error norm of one reading with isotropic Gaussian noise sigma per axis,
   sigma sqrt(pi / 2) (the mean error a perfect model leaves against the same readings).
4. poses: with D-optimal pose selection, 16 points reach the accuracy of the 64-point grid
   within 10 %. Accuracy: RMS over trials and over the 64 grid points of the true positioning
   error after the identified parameters are adopted (identification.position_errors), paper
   truth with dL, sigma 0.01 mm, displacement mode (the rig's interferometer), home+lengths;
   the 16 points are chosen from a 25 x 25 candidate grid over the same +-25 mm square, at the
   nominal model. Other configurations are printed for information (absolute mode cannot reach
   it: there every point carries about the same information, so 16 points give ~2 x the
   error of 64 whatever their choice).
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from fivebar_calibration.identification import identify, kfold, position_errors, select_poses
from fivebar_calibration.identification import model_fit as mf
from fivebar_calibration.identification.study import (
    crb,
    paper_grid,
    paper_truth,
    simulate_sweep,
    truth_vector,
)
from fivebar_interfaces_py.model import kinematics as kin

MODES = ('displacement', 'absolute')
# (sigma, with dL, param_set) where the fitted model is the true one
CONFIGS = [(s, dl, ps) for s in (0.01e-3, 0.001e-3) for dl, ps in
           ((False, 'home'), (False, 'home+lengths'), (True, 'home+lengths'))]
FOUR_LINKS = kin.FiveBarParams(math.radians(40.0), math.radians(140.0), 0.02502, 0.07012,
                               0.06991, 0.09988, 0.10015)
ROTATION = 5e-4


def _label(sigma, dl, ps, mode):
    return f'sigma {sigma * 1e3:g} mm{" +dL" if dl else ""}, {mode}, {ps}'


def monte_carlo(trials: int, seed: int):
    """Per configuration: errors (trials, p), interval hits, truth, CRB, linearised errors."""
    grid = paper_grid()
    out = {}
    for ci, (sigma, dl, ps) in enumerate(CONFIGS):
        true = paper_truth(dl)
        names = mf.free_names(ps)
        truth = truth_vector(true, names)
        for mi, mode in enumerate(MODES):
            rng = np.random.default_rng([seed, ci, mi])
            est, hit, lin, fails = [], [], [], 0
            clean = simulate_sweep(true, grid, mode=mode)
            prob = mf.make_problem(clean.dq, clean.meas, mode=mode, nominal=true, free=ps)
            jt = mf.jacobian(prob.x0, prob)
            lin_map = np.linalg.solve(jt.T @ jt, jt.T)     # d_lin = lin_map @ noise
            sw = None
            for _ in range(trials):
                sw = simulate_sweep(true, grid, mode=mode, noise=sigma, rng=rng)
                rep = identify(sw, param_set=ps)
                if not rep.success:
                    fails += 1
                    continue
                x = np.array([rep.methods['nlr'].estimates[n] for n in names])
                ci95 = np.array([rep.ci95[n] for n in names])
                est.append(x - truth)
                hit.append((ci95[:, 0] <= truth) & (truth <= ci95[:, 1]))
                lin.append(lin_map @ (sw.meas - clean.meas).ravel())
            out[(sigma, dl, ps, mode)] = (np.array(est), np.array(hit), truth,
                                          crb(true, sw, mode, names, sigma), names, fails,
                                          np.array(lin))
    return out


def _ratios(err, bound, lin=None):
    """Plain RMSE / CRB, or the control-variate estimate and its standard error."""
    if lin is None:
        return np.sqrt(np.mean(err ** 2, axis=0)) / bound, None
    d = err ** 2 - lin ** 2
    mse = d.mean(axis=0) + bound ** 2
    ratio = np.sqrt(np.maximum(mse, 0.0)) / bound
    se = d.std(axis=0, ddof=1) / np.sqrt(err.shape[0]) / (2 * bound ** 2)   # delta method
    return ratio, se


def _worst(res, use_lin):
    worst, allr = (0.0, '', 0.0), []
    for key, (err, _, _, bound, names, _, lin) in res.items():
        ratio, se = _ratios(err, bound, lin if use_lin else None)
        allr.append(ratio)
        j = int(np.argmax(ratio))
        if ratio[j] > worst[0]:
            worst = (float(ratio[j]), f'{_label(*key)} {names[j]}',
                     0.0 if se is None else float(se[j]))
    return worst, np.concatenate(allr)


def efficiency(trials: int, seed: int, more: dict | None = None) -> bool:
    t0 = time.perf_counter()
    res = monte_carlo(trials, seed)
    ok = all(v[5] == 0 for v in res.values())
    print(f'[efficiency] regression RMSE / CRB over {trials} trials (target <= 1.05); per '
          f'parameter: plain ratio (sampling error ~ +-{1 / math.sqrt(2 * trials):.3f}) / '
          'control-variate ratio (+- its standard error)')
    for key, (err, _, _, bound, names, fails, lin) in res.items():
        plain, _ = _ratios(err, bound)
        cv, se = _ratios(err, bound, lin)
        parts = ', '.join(f'{n} {a:.3f}/{b:.4f}+-{s:.0e}'
                          for n, a, b, s in zip(names, plain, cv, se, strict=True))
        print(f'  {_label(*key):45s} {parts}' + (f'  ({fails} failed)' if fails else ''))
    (wp, wpl, _), allp = _worst(res, False)
    (wc, wcl, wcs), allc = _worst(res, True)
    passed = ok and wc <= 1.05
    print(f'INFO efficiency (plain RMSE over {trials} trials): RMSE/CRB max {wp:.3f} ({wpl}), '
          f'median {np.median(allp):.3f} over {allp.size} parameters: '
          f'{"<= 1.05" if wp <= 1.05 else "above 1.05 (sampling noise, see docstring)"}')
    if more:
        (wm, wml, _), allm = _worst(more, False)
        n_more = next(iter(more.values()))[0].shape[0]
        print(f'INFO efficiency (plain RMSE over the {n_more} coverage trials): max {wm:.3f} '
              f'({wml}), median {np.median(allm):.3f}')
    print(f'RESULT efficiency: RMSE/CRB (control variate, {trials} trials) max {wc:.4f} +- '
          f'{wcs:.1e} ({wcl}), median {np.median(allc):.4f} over {allc.size} parameters: '
          f'{"ok" if passed else "MISSED"} (target <= 1.05) [{time.perf_counter() - t0:.0f} s]')
    return passed


def coverage(trials: int, seed: int, res: dict | None = None) -> bool:
    t0 = time.perf_counter()
    res = monte_carlo(trials, seed + 1000) if res is None else res
    hits = []
    worst_lo, worst_hi = (1.0, ''), (0.0, '')
    print(f'[coverage] 95 % interval coverage over {trials} trials (pooled 94-96 %, each '
          f'parameter 92-98 %)')
    for key, (_, hit, _, _, names, _, _) in res.items():
        c = hit.mean(axis=0)
        hits.append(hit.ravel())
        print(f'  {_label(*key):45s} '
              + ', '.join(f'{n} {v:.3f}' for n, v in zip(names, c, strict=True)))
        for n, v in zip(names, c, strict=True):
            if v < worst_lo[0]:
                worst_lo = (float(v), f'{_label(*key)} {n}')
            if v > worst_hi[0]:
                worst_hi = (float(v), f'{_label(*key)} {n}')
    pooled = float(np.concatenate(hits).mean())
    passed = 0.94 <= pooled <= 0.96 and worst_lo[0] >= 0.92 and worst_hi[0] <= 0.98
    print(f'RESULT coverage: pooled {pooled:.4f}, per parameter {worst_lo[0]:.3f} '
          f'({worst_lo[1]}) to {worst_hi[0]:.3f} ({worst_hi[1]}), {trials} trials: '
          f'{"ok" if passed else "MISSED"} [{time.perf_counter() - t0:.0f} s]')
    return passed


def extended(trials: int, seed: int) -> bool:
    t0 = time.perf_counter()
    sigma = 0.001e-3
    floor = sigma * math.sqrt(math.pi / 2)
    passed = True
    links = ', '.join(f'{v * 1e3:.2f}' for v in (FOUR_LINKS.e, FOUR_LINKS.l11, FOUR_LINKS.l12,
                                                  FOUR_LINKS.l21, FOUR_LINKS.l22))
    print(f'[extended] four different links (e, l11, l12, l21, l22 = {links} mm), frame '
          f'rotated {ROTATION:g} rad, sigma {sigma * 1e3:g} mm, noise floor '
          f'sigma*sqrt(pi/2) = {floor * 1e6:.3f} um; 8-fold held-out mean error, '
          f'{trials} sweeps')
    for mi, mode in enumerate(MODES):
        rng = np.random.default_rng([seed, 77, mi])
        means = {'extended': [], 'home+lengths': []}
        for _ in range(trials):
            sw = simulate_sweep(FOUR_LINKS, paper_grid(), mode=mode, noise=sigma, rng=rng,
                                rotation=ROTATION)
            for ps in means:
                v = kfold(sw, k=8, seed=int(rng.integers(1 << 31)), param_set=ps)
                if not v.success:
                    print(f'  {mode} {ps}: {v.message}')
                    passed = False
                    continue
                means[ps].append(v.test_after['mean'])
        ext = np.mean(means['extended']) / floor
        hl = np.mean(means['home+lengths']) / floor
        ok = ext <= 1.2 and hl >= 3.0
        passed &= ok
        print(f'RESULT extended ({mode}): held-out mean error extended {ext:.3f} x floor '
              f'(target <= 1.2), home+lengths {hl:.2f} x floor (target >= 3): '
              f'{"ok" if ok else "MISSED"}')
    print(f'  [{time.perf_counter() - t0:.0f} s]')
    return passed


def _position_rms(true, targets, mode, ps, sigma, trials, rng, grid):
    sq = []
    for _ in range(trials):
        sw = simulate_sweep(true, targets, mode=mode, noise=sigma, rng=rng)
        rep = identify(sw, param_set=ps)
        if not rep.success:
            raise RuntimeError(rep.message)
        sq.append(np.sum(position_errors(true, rep.params, grid) ** 2, axis=1))
    return float(np.sqrt(np.mean(sq)))


def poses(trials: int, seed: int) -> bool:
    t0 = time.perf_counter()
    sigma = 0.01e-3
    true = paper_truth(True)
    grid = paper_grid()
    cands = paper_grid(25, 0.025)
    passed = True
    print(f'[poses] 16 D-optimal points of a 25 x 25 candidate grid (+-25 mm) vs the 8 x 8 grid; '
          f'RMS true position error over the 64 grid points after calibration, {trials} trials, '
          f'sigma {sigma * 1e3:g} mm, paper truth with dL')
    for ci, (mode, ps, target) in enumerate((('displacement', 'home+lengths', True),
                                             ('displacement', 'home', False),
                                             ('absolute', 'home+lengths', False))):
        sel = select_poses(cands, 16, mode=mode, nominal=kin.NOMINAL, param_set=ps)
        rng = np.random.default_rng([seed, 99, ci])
        full = _position_rms(true, grid, mode, ps, sigma, trials, rng, grid)
        chosen = _position_rms(true, cands[sel.indices], mode, ps, sigma, trials, rng, grid)
        ratio = chosen / full
        tag = ('ok' if ratio <= 1.10 else 'MISSED') if target else 'information'
        if target:
            passed &= ratio <= 1.10
        print(f'RESULT poses ({mode}, {ps}): 16 chosen points {chosen * 1e6:.2f} um vs 64-point '
              f'grid {full * 1e6:.2f} um RMS: ratio {ratio:.3f} '
              f'({"target <= 1.10" if target else "no target"}): {tag}')
    print(f'  [{time.perf_counter() - t0:.0f} s]')
    return passed


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='few trials (smoke run, no figures)')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--only', nargs='+', choices=('efficiency', 'coverage', 'extended', 'poses'))
    args = ap.parse_args()
    n = (lambda full, quick: quick if args.quick else full)  # noqa: E731
    t0 = time.perf_counter()
    todo = args.only or ('efficiency', 'coverage', 'extended', 'poses')
    results = {}
    cov_runs = None
    if 'coverage' in todo:
        t = time.perf_counter()
        cov_runs = monte_carlo(n(1000, 20), args.seed + 1000)
        print(f'(coverage Monte Carlo: {time.perf_counter() - t:.0f} s)')
    if 'efficiency' in todo:
        results['efficiency'] = efficiency(n(200, 10), args.seed, cov_runs)
    if 'coverage' in todo:
        results['coverage'] = coverage(n(1000, 20), args.seed, cov_runs)
    if 'extended' in todo:
        results['extended'] = extended(n(20, 2), args.seed)
    if 'poses' in todo:
        results['poses'] = poses(n(500, 20), args.seed)
    missed = [k for k, v in results.items() if not v]
    print(f'SUMMARY: {len(results) - len(missed)}/{len(results)} targets met'
          + (f'; missed: {", ".join(missed)}' if missed else '')
          + f' [{time.perf_counter() - t0:.0f} s]')
    return 1 if missed else 0


if __name__ == '__main__':
    sys.exit(main())
