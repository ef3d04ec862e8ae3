#!/usr/bin/env python3
"""The paper's Table III against a simulated robot with errors outside the model (issue 11).

    source scripts/env.sh && python bench/bench_table3.py [--profile paper_realistic]
        [--seed 7] [--sigma 1e-6] [--settle 2.0] [--approach direct] [--no-alone]

Calibrates the profile's robot as the paper did: a 7 x 7 grid over +-25 mm around home, 50
samples a point, displacement interferometer zeroed at home; iterative (home), regression
(home) and regression with lengths (home+lengths). Every run goes through the real pieces in
this process (bench/sim_rig.py: the driver's Controller over the simulated drives with the
profile's unmodelled errors, the interferometer model with its sensor errors, the calibration
procedure), in simulated time with ``--settle`` s of settling at every point, so drift and
thermal growth act over a run of realistic length (about 4.5 simulated minutes).

Prints, beside the paper's Table III (REFERENCE.md), mean / max / variance of the error at the
49 sweep points (what the paper reports: |model prediction - measurement| at the points it
calibrated on) before and after, and the same after calibration at the 36 held-out points
(cell centres, measured through the driver's own model after adoption). Then each unmodelled
error alone (``plant_errors.Unmodelled.only``), regression with lengths: its effect on the
held-out error after calibration. Nothing is tuned here: the figures are what comes out.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time

from sim_rig import SimRig, run_procedure

from fivebar_calibration import settings as cfg
from fivebar_driver.sim import plant_errors
from fivebar_driver.sim.profiles import SimProfile, load_profile

MM = 1e3
#: REFERENCE.md Table III: (home rad, mean mm, max mm, variance mm^2).
PAPER = {'before': ((0.785398, 2.356194), 0.993722, 1.6614, 0.1664),
         'iterative': ((0.730353, 2.418533), 0.1066, 0.2809, 0.0070),
         'regression': ((0.736476, 2.418244), 0.084440, 0.2918, 0.005101),
         'regression + lengths': ((0.734212, 2.420469), 0.0561, 0.3032, 0.0051)}
#: The paper's three fits: (row, method, parameter set).
FITS = (('iterative', 'iterative', 'home'), ('regression', 'nlr', 'home'),
        ('regression + lengths', 'nlr', 'home+lengths'))


def calibrate(profile: SimProfile, args, method: str, param_set: str) -> dict:
    """One run of the procedure on a fresh rig; its final result."""
    rig = SimRig(profile, sigma=args.sigma, seed=args.seed)
    with tempfile.TemporaryDirectory(prefix='fivebar-table3-') as out:
        s = cfg.Settings(grid_size=7, half_width=0.025, samples_per_point=50, verify_points=49,
                         settle_time=args.settle, method=method, param_set=param_set,
                         output_dir=out, plots=False, record_bag=False,
                         approach=args.approach)
        _, result = run_procedure(rig, s, '/bench_table3')
    if not result.get('success'):
        raise SystemExit(f'calibration failed ({method}, {param_set}): {result["message"]}')
    result['sim_seconds'] = rig.time
    return result


def _stats(s: dict) -> str:
    return f'{s["mean"] * MM:9.4f} {s["max"] * MM:9.4f} {s["variance"] * MM * MM:11.6f}'


def _paper(row: str) -> str:
    _, mean, mx, var = PAPER[row]
    return f'{mean:9.4f} {mx:9.4f} {var:11.6f}'


def table(profile: SimProfile, args) -> None:
    print(f'Table III: paper vs {profile.name} (sweep = the 49 calibration points, as the paper; '
          'held-out = 36 cell centres)')
    head = f'{"":9} {"mean":>9} {"max":>9} {"variance":>11}'
    print(f'{"model":22} {"home theta1, theta2 (rad)":26} | paper {head} | sweep {head} | '
          f'held-out {head}')
    first = None
    for row, method, param_set in FITS:
        t0 = time.monotonic()
        r = calibrate(profile, args, method, param_set)
        if first is None:
            first = r
            print(f'{"before":22} {"0.785398, 2.356194":26} | paper {"":9} {_paper("before")} '
                  f'| sweep {"":9} {_stats(r["sweep_errors"]["before"])} | held-out {"":9} '
                  f'{_stats(r["verification"]["before"])}')
        home = r['identified']['home_position']
        print(f'{row:22} {home[0]:.6f}, {home[1]:.6f}{"":8} | paper {"":9} {_paper(row)} | '
              f'sweep {"":9} {_stats(r["sweep_errors"]["after"])} | held-out {"":9} '
              f'{_stats(r["verification"]["after"])}   ({time.monotonic() - t0:.1f} s wall, '
              f'{r["sim_seconds"]:.0f} s simulated)')
        if param_set == 'home+lengths':
            lengths = r['identified']['link_lengths']
            print(f'{"":22} lengths e, l1, l2 = ' + ', '.join(f'{v * MM:.6f}' for v in lengths)
                  + " mm (paper 24.889896, 69.854834, 99.864719; truth = the paper's values)")
    print('mean, max in mm; variance of the error norms in mm^2')


def alone(profile: SimProfile, args) -> None:
    print(f'\neach unmodelled error of {profile.name} alone, regression + lengths, held-out '
          'error after calibration (mm; noise floor = the same rig with no error)')
    print(f'{"error":24} {"value":>26} {"mean":>9} {"max":>9} {"variance":>11}')
    errors = profile.unmodelled
    cases = [('none (noise only)', '', plant_errors.Unmodelled())]
    cases += [(name, _value(errors, name), errors.only(name))
              for name in plant_errors.SINGLE_ERRORS]
    cases.append(('all', '', errors))
    for name, value, u in cases:
        r = calibrate(dataclasses.replace(profile, unmodelled=u), args, 'nlr', 'home+lengths')
        print(f'{name:24} {value:>26} {_stats(r["verification"]["after"])}')


def _value(errors: plant_errors.Unmodelled, name: str) -> str:
    v = getattr(errors, name)
    text = ', '.join(f'{x:.3g}' for x in v) if isinstance(v, tuple) else f'{v:.3g}'
    return f'{text} {plant_errors.UNITS[name]}'


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--profile', default='paper_realistic')
    p.add_argument('--seed', type=int, default=7)
    p.add_argument('--sigma', type=float, default=1e-6,
                   help='interferometer noise per axis and sample, m (default 1 um: room air)')
    p.add_argument('--settle', type=float, default=2.0, help='settle time per point, s')
    p.add_argument('--approach', default='direct', choices=('direct', 'unidirectional'),
                   help="the sweep's approach (the calibration node's approach parameter)")
    p.add_argument('--no-alone', action='store_true', help='skip the errors-alone table')
    args = p.parse_args(argv)
    profile = load_profile(args.profile)
    print(f'profile {profile.name}: {profile.description}; sigma {args.sigma:g} m, settle '
          f'{args.settle:g} s, seed {args.seed}; load average {os.getloadavg()[0]:.2f}')
    t0 = time.monotonic()
    table(profile, args)
    if not args.no_alone:
        alone(profile, args)
    print(f'\n{time.monotonic() - t0:.0f} s wall')
    return 0


if __name__ == '__main__':
    sys.exit(main())
