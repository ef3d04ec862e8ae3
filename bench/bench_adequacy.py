#!/usr/bin/env python3
"""Does the model-adequacy test earn its keep? (issue 11)

    source scripts/env.sh && python bench/bench_adequacy.py [--seed 7] [--sigma 1e-6]
        [--settle 2.0] [--seeds 5] [--no-false-alarms]

Per profile (``extended_errors``: asymmetric links and a rotated sensor frame;
``paper_realistic``: the paper's robot with backlash, eccentric encoders, pin play, thermal
growth and sensor drift; ``backlash only``: paper_realistic with every error but the backlash
off, ``plant_errors.Unmodelled.only``), one calibration each with ``home+lengths`` and
``extended`` (regression, 7 x 7 grid +-25 mm, 50 samples a point, displacement mode) on the
in-process rig (bench/sim_rig.py: the driver's controller over the simulated drives, the
interferometer model), and prints the held-out error after calibration (36 cell centres
measured through the driver after adoption, mean / max mm), the chi-square verdict
(chi2/dof, p) and the cause the residual pattern suggests (``residual_patterns``, share of the
residual variance) with the parameter set the verdict suggests.

Then the false-alarm check of the verdict inside the model: ``--seeds`` seeded calibrations of
``paper_experiment`` and ``nominal`` with home+lengths at the interferometer's default noise
(1e-5 m a sample) and at ``--sigma``: how many the chi-square test calls inadequate (expected
about seeds x 1e-3) and how many name a cause.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

from bench_table3 import calibrate

from fivebar_driver.sim.profiles import SimProfile, load_profile

MM = 1e3
#: The interferometer node's default noise per axis and sample (config/interferometer.yaml), m.
DEFAULT_SIGMA = 1e-5


def profiles() -> list[tuple[str, SimProfile]]:
    real = load_profile('paper_realistic')
    return [('extended_errors', load_profile('extended_errors')), ('paper_realistic', real),
            ('backlash only', dataclasses.replace(real, unmodelled=real.unmodelled.only(
                'backlash')))]


def verdict(result: dict) -> tuple[str, str]:
    """(chi-square verdict, suggested causes) of a run's result."""
    ad = result['identification'].get('adequacy')
    if ad is None:
        return 'not available', ''
    text = f'{"adequate" if ad["adequate"] else "INADEQUATE"} chi2/dof {ad["reduced"]:.3g} ' \
           f'p {ad["p_value"]:.2g}'
    causes = '; '.join(f'{c["name"]} {c["share"]:.1%}' for c in ad.get('causes') or ())
    if ad['suggested_param_set']:
        causes += f' -> try {ad["suggested_param_set"]}'
    return text, causes or '-'


def compare(args) -> None:
    print('held-out error after calibration (36 cell centres, mm), chi-square verdict, cause '
          'the residual pattern suggests (share of the residual variance)')
    print(f'{"profile":16} {"parameter set":13} {"mean":>8} {"max":>8}  {"verdict":38} cause')
    for label, profile in profiles():
        for pset in ('home+lengths', 'extended'):
            r = calibrate(profile, args, 'nlr', pset)
            after = r['verification']['after']
            text, causes = verdict(r)
            print(f'{label:16} {pset:13} {after["mean"] * MM:8.4f} {after["max"] * MM:8.4f}  '
                  f'{text:38} {causes}')


def false_alarms(args) -> None:
    print(f'\nfalse alarms inside the model: {args.seeds} seeds each, home+lengths')
    print(f'{"profile":16} {"sigma (m)":>10} {"inadequate":>11} {"cause named":>12} '
          f'{"chi2/dof (min..max)":>22}')
    for name in ('paper_experiment', 'nominal'):
        profile = load_profile(name)
        for sigma in (DEFAULT_SIGMA, args.sigma):
            bad = named = 0
            reduced = []
            for seed in range(1, args.seeds + 1):
                r = calibrate(profile, argparse.Namespace(**{**vars(args), 'sigma': sigma,
                                                             'seed': seed}), 'nlr', 'home+lengths')
                ad = r['identification']['adequacy']
                bad += not ad['adequate']
                named += bool(ad.get('causes'))
                reduced.append(ad['reduced'])
            print(f'{name:16} {sigma:10.0e} {bad:>5} of {args.seeds:<3} {named:>6} of '
                  f'{args.seeds:<3} {min(reduced):10.3f} .. {max(reduced):.3f}')


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--seed', type=int, default=7)
    p.add_argument('--sigma', type=float, default=1e-6,
                   help='interferometer noise per axis and sample, m (default 1 um: room air)')
    p.add_argument('--settle', type=float, default=2.0, help='settle time per point, s')
    p.add_argument('--seeds', type=int, default=5, help='seeds of the false-alarm check')
    p.add_argument('--no-false-alarms', action='store_true', help='skip the false-alarm check')
    args = p.parse_args(argv)
    print(f'sigma {args.sigma:g} m, settle {args.settle:g} s, seed {args.seed}; load average '
          f'{os.getloadavg()[0]:.2f}')
    t0 = time.monotonic()
    compare(args)
    if not args.no_false_alarms:
        false_alarms(args)
    print(f'\n{time.monotonic() - t0:.0f} s wall')
    return 0


if __name__ == '__main__':
    sys.exit(main())
