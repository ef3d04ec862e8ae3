"""The interferometer node's parameters: declarations and the check of a write (no rclpy).

``INTERFEROMETER_PARAMS`` are every backend's, ``SIM_SENSOR_PARAMS`` the simulated
interferometer's (declared only for that backend, ``nodes.backends``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from fivebar_driver.control.params import as_vector
from fivebar_interfaces_py.contract import names
from fivebar_interfaces_py.contract.param_spec import ParamSpec
from fivebar_interfaces_py.model import measurement

INTERFEROMETER_PARAMS = (
    ParamSpec(names.P_MODE, measurement.DISPLACEMENT,
              'displacement (since the last ~/zero) or absolute (base-frame positions)',
              choices=measurement.MODES),
    ParamSpec(names.P_RATE, 100.0, 'sample rate of measured_position', 'Hz', (0.1, 2000.0)),
    # a calibration waits for diagnostics newer than its last reading (no beam break unseen):
    # up to one period, twice a run
    ParamSpec(names.P_DIAGNOSTICS_PERIOD, 1.0,
              'period of /diagnostics (also published on every change)', 's', (0.05, 10.0),
              read_only=True),
    # the driver's slowest publish_rate is 1 Hz, and a driver restarted under load can take
    # seconds to be matched again; keep it below the calibration's service_timeout (default
    # 5 s), which waits for this answer
    ParamSpec(names.P_ZERO_TIMEOUT, 4.0,
              'how long ~/zero waits for a position stamped after the request before it fails',
              's', (0.1, 60.0), read_only=True),
)

#: Parameters of the simulated interferometer (backend 'sim'), declared only for that backend.
SIM_SENSOR_PARAMS = (
    ParamSpec(names.P_NOISE_SIGMA, [1e-5, 1e-5],
              'Gaussian noise standard deviation per axis (x, y)', 'm', length=(2,)),
    ParamSpec(names.P_RESOLUTION, 1e-9, 'reading resolution (quantisation step)', 'm',
              (0.0, 1e-3)),
    ParamSpec(names.P_MISALIGNMENT, 0.0,
              "beam-axis misalignment: rotation of the beams vs the base frame, added to the "
              "sim_profile's frame_rotation", 'rad', (-0.1, 0.1)),
    ParamSpec(names.P_BEAM_INTERRUPTED, False,
              'fault injection: beam blocked; no samples, diagnostics ERROR until ~/zero'),
    ParamSpec(names.P_SEED, -1, 'seed of the noise; -1 = fresh entropy', read_only=True),
    ParamSpec(names.P_SIM_PROFILE, '',
              'simulation profile whose frame_rotation the beams see; empty = none',
              read_only=True),
)


def check_interferometer_write(changes: Mapping[str, Any]) -> str | None:
    if names.P_MODE in changes and changes[names.P_MODE] not in measurement.MODES:
        return (f'mode must be one of {", ".join(measurement.MODES)}, '
                f'got {changes[names.P_MODE]!r}')
    if names.P_NOISE_SIGMA in changes:
        v, reason = as_vector(names.P_NOISE_SIGMA, changes[names.P_NOISE_SIGMA], 2)
        if v is None:
            return reason
        if np.any(v < 0):
            return 'noise_sigma must be >= 0 (m)'
    return None
