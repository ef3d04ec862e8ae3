#!/usr/bin/env python3
"""What sweep practice recovers against errors outside the model (issue 11, second bullet).

    source scripts/env.sh && python bench/bench_sweep_practice.py [--profile paper_realistic]
        [--seed 7] [--sigma 1e-6] [--settle 2.0] [--passes 3] [--skip options,alone,reversal]

Calibrates the profile's robot as the paper did (7 x 7 grid over +-25 mm around home, 50 samples
a point, displacement interferometer zeroed at home, regression with lengths: ``nlr``,
``home+lengths``) through bench/sim_rig.py (the driver's controller over the simulated drives
with the profile's unmodelled errors, the interferometer model with its sensor errors, the real
procedure), in simulated time with ``--settle`` s of settling at every point. Three tables:

* options: every sweep option on the whole profile (what each changes: sweep and held-out
  error after calibration, identified home and lengths against the truth, reversal error,
  drift, pass-to-pass spread, simulated run length);
* alone: each unmodelled error alone (``plant_errors.Unmodelled.only``), held-out error after
  calibration (mean / max) with direct approach, unidirectional approach, passes + drift
  removal, and both together;
* reversal: the reversal error a bidirectional sweep measures per error alone, against the
  hand expectation: backlash b gives |J(q) (b d)| at each point (J = dC/dq at the true angles,
  d the approach direction), pin clearance c gives 2c (the pin trails C by c along its last
  direction of travel), the others none.

The held-out points are 36 cell centres measured through the driver after adoption, approached
as the sweep points were; with drift removal they are drift-corrected between reference visits
as the sweep is. Nothing is tuned: the figures are what comes out. Prints markdown.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time

import numpy as np
from bench_table3 import _value
from sim_rig import SimRig, run_procedure

from fivebar_calibration import settings as cfg
from fivebar_calibration.formats.sweep_csv import read_sweep
from fivebar_driver.sim import plant_errors
from fivebar_driver.sim.profiles import SimProfile, load_profile
from fivebar_interfaces_py.model import kinematics

MM, UM = 1e3, 1e6
#: The procedure's progress and log callbacks: silent (the tables are the output).
#: The paper's sweep (REFERENCE.md Table III): regression with lengths.
PAPER = dict(grid_size=7, half_width=0.025, samples_per_point=50, verify_points=49,
             method='nlr', param_set='home+lengths', plots=False, record_bag=False,
             calibration_lease=3600.0)   # simulated s: a verification with pre-travel is long


@dataclasses.dataclass
class Outcome:
    """One calibration's figures (SI) and what it cost."""

    result: dict
    measurements: int   # the run's total: sweep readings, reference visits, held-out arrivals
    dq: dict            # plan index -> joint increments (rad) of the point, from the sweep CSV
    sim_s: float
    wall_s: float

    def stat(self, which: str, key: str) -> float:
        part = self.result['sweep_errors' if which == 'sweep' else 'verification']['after']
        return float(part[key])

    @property
    def practice(self) -> dict:
        return self.result.get('sweep_practice') or {}


def calibrate(profile: SimProfile, args, **practice) -> Outcome:
    """One run of the procedure on a fresh rig with the sweep options ``practice``."""
    rig, t0 = SimRig(profile, sigma=args.sigma, seed=args.seed), time.monotonic()
    with tempfile.TemporaryDirectory(prefix='fivebar-practice-') as out:
        s = cfg.Settings(**PAPER, settle_time=args.settle, output_dir=out, **practice)
        run, final = run_procedure(rig, s, '/bench_sweep_practice')
        sweep = read_sweep(final['files']['sweep_csv']) if final.get('success') else None
    if sweep is None:
        raise SystemExit(f'calibration failed ({practice}): {final["message"]}')
    dq = dict(zip(sweep.index.tolist(), sweep.dq, strict=True))
    return Outcome(final, run.total, dq, rig.time, time.monotonic() - t0)


#: The sweep options shown on the whole profile: (label, settings).
def option_rows(args) -> list[tuple[str, dict]]:
    p = args.passes
    return [
        ('direct (default)', {}),
        ('unidirectional, pre_travel 5e-3 rad', {'approach': 'unidirectional'}),
        ('unidirectional, pre_travel 1e-4 rad (< backlash)',
         {'approach': 'unidirectional', 'pre_travel': 1e-4}),
        ('unidirectional, approach_direction -1, -1',
         {'approach': 'unidirectional', 'approach_direction': (-1.0, -1.0)}),
        ('bidirectional', {'approach': 'bidirectional'}),
        (f'passes {p}', {'passes': p}),
        (f'passes {p} + drift removal (reference: home)', {'passes': p, 'drift_correction': True}),
        (f'passes {p} + drift removal (reference: grid corner)',
         {'passes': p, 'drift_correction': True, 'drift_reference': 'corner'}),
        (f'unidirectional + passes {p} + drift removal',
         {'approach': 'unidirectional', 'passes': p, 'drift_correction': True}),
    ]


def _corner(profile: SimProfile) -> tuple[float, float]:
    c = kinematics.home_point(kinematics.NOMINAL)
    return float(c[0] + 0.025), float(c[1] + 0.025)


def options(profile: SimProfile, args) -> None:
    truth = profile.truth
    print(f'\n### Sweep options on `{profile.name}` (all its errors), regression + lengths\n')
    print('| options | measurements | simulated s | sweep mean | sweep max | held-out mean | '
          'held-out max | home error (µrad) | length error max (µm) | reversal mean / max (µm)'
          ' | drift total (µm) | pass spread rms (µm) |')
    print('|' + '---|' * 12)
    for label, practice in option_rows(args):
        if practice.get('drift_reference') == 'corner':
            practice = {**practice, 'drift_reference': _corner(profile)}
        o = calibrate(profile, args, **practice)
        ident = o.result['identified']
        home_err = np.abs(np.subtract(ident['home_position'], truth.home)).max() * UM
        len_err = np.abs(np.subtract(ident['link_lengths'], truth.link_lengths)).max() * UM
        rev = o.practice.get('reversal')
        drift = o.practice.get('drift')
        spread = o.practice.get('repeatability')
        print(f'| {label} | {o.measurements} | {o.sim_s:.0f} | '
              f'{o.stat("sweep", "mean") * MM:.4f} | {o.stat("sweep", "max") * MM:.4f} | '
              f'{o.stat("held", "mean") * MM:.4f} | {o.stat("held", "max") * MM:.4f} | '
              f'{home_err:.1f} | {len_err:.1f} | '
              + (f'{rev["mean"] * UM:.2f} / {rev["max"] * UM:.2f}' if rev else '') + ' | '
              + (f'{np.linalg.norm(drift["total"]) * UM:.3f}' if drift else '') + ' | '
              + (f'{spread["rms"] * UM:.3f}' if spread else '') + ' |')
    print('\nerrors in mm (sweep: the 49 calibration points; held-out: 36 cell centres after '
          'adoption); home / length error: identified minus the truth')


def alone(profile: SimProfile, args) -> None:
    p = args.passes
    configs = (('direct', {}), ('unidirectional', {'approach': 'unidirectional'}),
               (f'passes {p} + drift', {'passes': p, 'drift_correction': True}),
               (f'unidirectional + passes {p} + drift',
                {'approach': 'unidirectional', 'passes': p, 'drift_correction': True}))
    print(f'\n### Each unmodelled error of `{profile.name}` alone: held-out error after '
          'calibration, mean / max (mm)\n')
    print('| error | value | ' + ' | '.join(c for c, _ in configs) + ' |')
    print('|' + '---|' * (2 + len(configs)))
    for name, value, u in _cases(profile):
        cells = []
        for _, practice in configs:
            o = calibrate(dataclasses.replace(profile, unmodelled=u), args, **practice)
            cells.append(f'{o.stat("held", "mean") * MM:.4f} / {o.stat("held", "max") * MM:.4f}')
        print(f'| {name} | {value} | ' + ' | '.join(cells) + ' |')


def _cases(profile: SimProfile) -> list[tuple[str, str, plant_errors.Unmodelled]]:
    errors = profile.unmodelled
    out = [('none (noise only)', '', plant_errors.Unmodelled())]
    out += [(name, _value(errors, name), errors.only(name)) for name in plant_errors.SINGLE_ERRORS]
    return out + [('all', '', errors)]


def expected_reversal(profile: SimProfile, name: str, dq: dict, points: list,
                      direction=(1.0, 1.0)) -> np.ndarray | None:
    """The hand expectation of the reversal error (m) at ``points`` for error ``name`` alone."""
    u, truth = profile.unmodelled, profile.truth
    if name == 'backlash':
        q = truth.home[None, :] + np.array([dq[k] for k in points])
        jac = kinematics.jacobian(q, truth)
        return np.linalg.norm(jac @ (np.asarray(u.backlash) * np.asarray(direction)), axis=1)
    if name == 'pin_clearance':
        return np.full(len(points), 2.0 * u.pin_clearance)
    if name == 'all':
        return None
    # eccentricity (the servo holds the same encoder reading from both sides), thermal growth
    # and sensor drift (the two arrivals are seconds apart), the beam's cosine: none
    return np.zeros(len(points))


def reversal(profile: SimProfile, args) -> None:
    print(f'\n### Reversal error a bidirectional sweep measures on `{profile.name}` (µm)\n')
    print('| error | value | measured mean | measured max | expected mean | expected max | '
          'max \\|measured - expected\\| | expectation |')
    print('|' + '---|' * 8)
    for name, value, u in _cases(profile):
        o = calibrate(dataclasses.replace(profile, unmodelled=u), args, approach='bidirectional')
        rev = o.practice['reversal']
        got = np.asarray(rev['errors'])
        want = expected_reversal(profile, name, o.dq, rev['points'])
        how = {'backlash': 'b·\\|J(q)·d\\| per point', 'pin_clearance': '2c',
               'all': 'not derived (the errors combine)'}.get(name, '0 (+ noise)')
        exp = (f'{want.mean() * UM:.2f} | {want.max() * UM:.2f} | '
               f'{np.abs(got - want).max() * UM:.2f}') if want is not None else ' | | '
        print(f'| {name} | {value} | {rev["mean"] * UM:.2f} | {rev["max"] * UM:.2f} | {exp} | '
              f'{how} |')
    print('\nnoise: each reading averages 50 samples of 1 µm per axis, so a reversal (the '
          'norm of a difference of two readings) carries about 0.2 µm of noise')


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    for flag, kind, default, text in (
            ('--profile', str, 'paper_realistic', 'sim profile'),
            ('--seed', int, 7, 'seed of the plant and the sensor noise'),
            ('--sigma', float, 1e-6, 'interferometer noise per axis and sample, m'),
            ('--settle', float, 2.0, 'settle time per point, s'),
            ('--passes', int, 3, 'passes of the repeated sweeps'),
            ('--skip', str, '', 'comma-separated tables to skip: options, alone, reversal')):
        p.add_argument(flag, type=kind, default=default, help=f'{text} (default {default!r})')
    args = p.parse_args(argv)
    profile = load_profile(args.profile)
    skip = {s.strip() for s in args.skip.split(',') if s.strip()}
    print(f'profile {profile.name}: {profile.description}; sigma {args.sigma:g} m, settle '
          f'{args.settle:g} s, seed {args.seed}; load average at start '
          f'{", ".join(f"{v:.2f}" for v in os.getloadavg())}')
    t0 = time.monotonic()
    for table, fn in (('options', options), ('alone', alone), ('reversal', reversal)):
        if table not in skip:
            fn(profile, args)
    print(f'\n{time.monotonic() - t0:.0f} s wall; load average at end '
          f'{", ".join(f"{v:.2f}" for v in os.getloadavg())}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
