#!/usr/bin/env python3
"""What recording a run as a rosbag2 costs (issue 12); exits 1 if the target is missed.

    source scripts/env.sh && python bench/bench_recording.py [--pairs 3]

Driver, interferometer and calibration node run as separate processes (bench/calib_rig.py),
the sweep as bench/bench_calibration_timing.py's: 64 points (8 x 8, +-25 mm,
paper_experiment), 50 samples per point at 500 Hz, settle 0.2 s, here at time_scale 10. The
same rig calibrates ``--pairs`` times with ``record_bag`` true and false in turn (the
parameter is set between runs, so both see the same processes and machine load). Wall time:
the node's ``timing.sweep_s`` (first joint_command to the last CSV row), which holds every
recorder call of the sweep (commands, arrivals, 50 raw samples per point, progress, one chunk
flush per point); the node also reports the time its thread spent in the recorder
(``timing.sweep_recording_s``). Target: the median over the pairs of (sweep with the bag /
the sweep without it that follows) <= 1.05.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import yaml
from bench_calibration_timing import AMAX, GRID, HALF, VMAX
from calib_rig import rig

from fivebar_interfaces_py.contract import names

TIME_SCALE, RATE, SAMPLES, SETTLE = 10.0, 500.0, 50, 0.2
TARGET = 1.05


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--pairs', type=int, default=3, help='runs with and without the bag each')
    args = p.parse_args(argv)
    driver = {'sim_profile': 'paper_experiment', 'time_scale': TIME_SCALE,
              'publish_rate': 500.0, 'max_velocity': VMAX, 'max_acceleration': AMAX,
              'sim_seed': 1}
    interferometer = {'rate': RATE, 'seed': 2, 'mode': 'displacement'}
    calibration = {'grid_size': GRID, 'half_width': HALF, 'samples_per_point': SAMPLES,
                   'settle_time': SETTLE, 'sensor_latency': 0.0, 'verify': False,
                   'plots': False, 'point_timeout': 60.0, 'home_timeout': 300.0}
    walls: dict[bool, list[float]] = {True: [], False: []}
    messages: list[int] = []
    inside: list[float] = []
    with rig(driver, interferometer, calibration) as r:
        for k in range(2 * args.pairs):
            record = k % 2 == 0
            answer = r.ros.set_parameters(r.node, {names.P_CAL_RECORD_BAG: record})[0]
            if not answer.successful:
                raise SystemExit(f'record_bag not set: {answer.reason}')
            result = r.calibrate(timeout=900.0)
            bag = result['files'].get('bag')
            if record != bool(bag):
                raise SystemExit(f'record_bag {record} but files: {result["files"]}')
            timing = result['timing']
            if bag:
                meta = yaml.safe_load((Path(bag) / 'metadata.yaml').read_text())
                messages.append(meta['rosbag2_bagfile_information']['message_count'])
                inside.append(timing['sweep_recording_s'] / timing['sweep_s'])
            walls[record].append(timing['sweep_s'])
            print(f'  run {k + 1}: record_bag {str(record).lower():5s} sweep wall '
                  f'{walls[record][-1]:.3f} s ({result["points"]} points), in the recorder '
                  f'{timing["sweep_recording_s"]:.3f} s', flush=True)
    on, off = statistics.median(walls[True]), statistics.median(walls[False])
    pairs = statistics.median(a / b for a, b in zip(walls[True], walls[False], strict=True))
    print(f'time_scale {TIME_SCALE:g}, {GRID * GRID} points, {SAMPLES} samples per point at '
          f'{RATE:g} Hz, {statistics.median(messages):.0f} messages per bag:')
    print(f'  sweep wall median {on:.3f} s with the bag, {off:.3f} s without: ratio '
          f"{on / off:.4f}; median of the pairs' ratios {pairs:.4f} (target <= {TARGET})")
    print(f'  time in the recorder: median {statistics.median(inside) * 100:.2f} % of the '
          'sweep wall time')
    ok = pairs <= TARGET
    print('PASS' if ok else 'FAIL')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
