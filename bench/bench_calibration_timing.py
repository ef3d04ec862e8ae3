#!/usr/bin/env python3
"""Timing of a calibration sweep (issue 4 figures); exits 1 if a target is missed.

    source scripts/env.sh && python bench/bench_calibration_timing.py [--only real instant]

Driver, interferometer and calibration node run as separate processes (bench/calib_rig.py).

1. real: a 64-point sweep (8 x 8, +-25 mm, paper_experiment truth) at time_scale 1. Target: the
   sweep's wall time <= 1.05 x its physical budget. Budget = sum over the 64 legs (home -> first
   point -> ... -> last point) of the move time of the driver's synchronised trapezoid
   (fivebar_driver.control.trajectory, its max_velocity / max_acceleration) + settle_time +
   the sampling dwell samples_per_point / rate (the interferometer's sample rate), plus the
   sensor_latency the node waits per point (0 here). Wall time: from the first joint_command to the
   last CSV row (the node's timing.sweep_s); homing, identification and writing the report are not
   in it.
2. instant: the same sweep with instant moves (time_scale 1000: a move lasts one control
   cycle), settle_time 0, sensor_latency 0, 5 samples at 1 kHz. Target: orchestration overhead
   = (sweep wall time - budget) / 64 <= 10 ms per point, where the budget now is the scaled
   moves plus the dwell.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from calib_rig import rig

from fivebar_driver.control.trajectory import Trapezoid

VMAX, AMAX = 2.0, 20.0            # config/driver.yaml
GRID, HALF = 8, 0.025
LATENCY = 0.005                   # s: sensor_latency (see the module docstring)


def budget(result: dict, settle_wall: float, dwell: float, time_scale: float) -> dict:
    """Physical budget (s, wall) of the sweep from the recorded increments (exact arrivals)."""
    from fivebar_calibration.formats.sweep_csv import read_sweep
    sweep = read_sweep(result['files']['sweep_csv'])
    home = np.array(result['previous']['home_position'])
    path = np.vstack([home, home + sweep.dq])
    moves = sum(Trapezoid(a, b, VMAX, AMAX).duration for a, b in zip(path[:-1], path[1:],
                                                                      strict=True))
    n = sweep.n_points
    return {'n': n, 'move': moves / time_scale, 'settle': n * settle_wall, 'dwell': n * dwell,
            'total': moves / time_scale + n * (settle_wall + dwell)}


def run(time_scale: float, publish_rate: float, rate: float, samples: int, settle: float,
        latency: float, driver_extra: dict | None = None) -> tuple[dict, dict]:
    """``driver_extra``: more driver parameters (another backend, e.g. bench/bench_cia402.py)."""
    driver = {'sim_profile': 'paper_experiment', 'time_scale': time_scale,
              'publish_rate': publish_rate, 'max_velocity': VMAX, 'max_acceleration': AMAX,
              'sim_seed': 1, **(driver_extra or {})}
    interferometer = {'rate': rate, 'seed': 2, 'mode': 'displacement'}
    calibration = {'grid_size': GRID, 'half_width': HALF, 'samples_per_point': samples,
                   'settle_time': settle, 'sensor_latency': latency, 'verify': False,
                   'plots': False, 'point_timeout': 60.0, 'home_timeout': 300.0}
    with rig(driver, interferometer, calibration) as r:
        result = r.calibrate(timeout=900.0)
        b = budget(result, settle / time_scale + latency, samples / rate, time_scale)
    return result, b


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--only', nargs='*', choices=('real', 'instant'), default=None)
    args = p.parse_args(argv)
    which = args.only or ['real', 'instant']
    ok = True
    if 'real' in which:
        result, b = run(1.0, 500.0, 500.0, 50, 0.2, 0.0)
        wall = result['timing']['sweep_s']
        ratio = wall / b['total']
        print(f'real time (time_scale 1), {b["n"]} points: sweep wall {wall:.2f} s, budget '
              f'{b["total"]:.2f} s (moves {b["move"]:.2f} + settle {b["settle"]:.2f} + dwell '
              f'{b["dwell"]:.2f}); ratio {ratio:.3f} (target <= 1.05); overhead '
              f'{(wall - b["total"]) / b["n"] * 1e3:.1f} ms/point')
        ok &= ratio <= 1.05
    if 'instant' in which:
        result, b = run(1000.0, 1000.0, 1000.0, 5, 0.0, LATENCY)
        wall = result['timing']['sweep_s']
        per = (wall - b['total']) / b['n']
        pts = np.array(result['timing']['points'])
        print(f'  per point: command to arrival median {np.median(pts[:, 0]) * 1e3:.2f} ms, '
              f'arrival to reading median {np.median(pts[:, 1]) * 1e3:.2f} ms, between points '
              f'{(wall - pts.sum()) / b["n"] * 1e3:.2f} ms')
        print(f'instant moves (time_scale 1000), {b["n"]} points: sweep wall {wall:.3f} s, '
              f'budget {b["total"]:.3f} s (moves {b["move"]:.3f} + dwell {b["dwell"]:.3f}); '
              f'overhead {per * 1e3:.2f} ms/point (target <= 10 ms)')
        ok &= per <= 0.010
    print('PASS' if ok else 'FAIL')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
