#!/usr/bin/env python3
"""Accuracy of a calibration on the rig (issue 4 figure); exits 1 if the target is missed.

    source scripts/env.sh && python bench/bench_calibration_accuracy.py [--time-scale 50]

Driver (truth: paper_experiment = Table III "regression + lengths"), interferometer (sigma
0.01 mm per axis, displacement mode, zeroed at home) and calibration node as separate processes
(bench/calib_rig.py): an 8 x 8 grid over +-25 mm (64 points), 50 samples per point, home+lengths
by regression, then 49 held-out points (the centres of the grid's cells) measured through the
driver's target_pose before and after adoption.

Target: held-out mean error after calibration <= 1.2 x the noise floor of that measurement.
Error at a held-out point: |believed position - measured position|, the believed one the
driver's forward kinematics of its joint angles with the adopted parameters (corrected_pose),
the measured one the reading taken from the zero point (home) with the same model
(calibration_node._verification). Noise floor: the expected mean norm of the noise of one
averaged reading, mean over the points of sqrt(pi / 2) * s / sqrt(n), s the RMS over x and y of
the samples' standard deviation and n the samples averaged (sampling.noise_floor): the mean
error a perfect model would leave against the same readings.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from calib_rig import rig

TRUE_HOME = np.array([0.734212, 2.420469])
TRUE_LENGTHS = np.array([0.024889896, 0.069854834, 0.099864719])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--time-scale', type=float, default=50.0)
    p.add_argument('--seed', type=int, default=7)
    args = p.parse_args(argv)
    driver = {'sim_profile': 'paper_experiment', 'time_scale': args.time_scale,
              'publish_rate': 500.0, 'sim_seed': args.seed}
    interferometer = {'rate': 1000.0, 'seed': args.seed, 'mode': 'displacement',
                      'noise_sigma': [1e-5, 1e-5]}
    calibration = {'grid_size': 8, 'half_width': 0.025, 'samples_per_point': 50,
                   'verify_points': 49, 'param_set': 'home+lengths', 'method': 'nlr',
                   'plots': False}
    with rig(driver, interferometer, calibration) as r:
        result = r.calibrate(timeout=1200.0)
    ident = result['identified']
    ver = result['verification']
    sweep = result['sweep_errors']
    home_err = np.abs(np.array(ident['home_position']) - TRUE_HOME)
    len_err = np.abs(np.array(ident['link_lengths']) - TRUE_LENGTHS)
    ratio = ver['after']['mean'] / ver['noise_floor']
    print(f'sweep (64 points): before mean {sweep["before"]["mean"] * 1e3:.4f} mm, max '
          f'{sweep["before"]["max"] * 1e3:.4f} mm; after mean {sweep["after"]["mean"] * 1e6:.2f} '
          f'um, max {sweep["after"]["max"] * 1e6:.2f} um')
    print(f'identified home {ident["home_position"][0]:.6f}, {ident["home_position"][1]:.6f} rad '
          f'(|error| {home_err.max():.2e} rad), lengths '
          + ', '.join(f'{v * 1e3:.4f}' for v in ident['link_lengths'])
          + f' mm (|error| {len_err.max() * 1e6:.1f} um)')
    print(f'held-out ({ver["points"]} points): before mean {ver["before"]["mean"] * 1e3:.4f} mm, '
          f'max {ver["before"]["max"] * 1e3:.4f} mm; after mean {ver["after"]["mean"] * 1e6:.2f} '
          f'um, max {ver["after"]["max"] * 1e6:.2f} um')
    print(f'noise floor {ver["noise_floor"] * 1e6:.2f} um; after / floor = {ratio:.3f} '
          '(target <= 1.2)')
    ok = ratio <= 1.2
    print('PASS' if ok else 'FAIL')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
