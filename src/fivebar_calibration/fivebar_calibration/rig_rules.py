"""The rules of the rig's wire contract, as the calibration reads them (pure: no rclpy).

What the driver's parameters and ``~/status`` and the sensor's diagnostics mean for a run
(docs/CONTRACT.md): the rig description from the parameters, the geometry the status shows,
and the two faults that stop a sweep (the sensor lost or changed its zero; someone else wrote
the driver's geometry). ``ros_rig.RosRig`` applies them to what arrives over ROS,
``tests/fake_rig.py`` to its own state, so both ports judge alike.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from fivebar_calibration.rig_port import BeamBreakError, RigInfo, RunError
from fivebar_interfaces_py import kinematics, names
from fivebar_interfaces_py.kinematics import FiveBarParams

GEOMETRY_NAMES = (names.P_HOME_POSITION, names.P_LINK_LENGTHS, names.P_LINK_LENGTHS_EXTENDED)
#: The driver parameters a run reads before it moves.
DRIVER_PARAMS = (*GEOMETRY_NAMES, names.P_NOMINAL_HOME, names.P_NOMINAL_LENGTHS,
                 names.P_JOINT_LOWER, names.P_JOINT_UPPER, names.P_SINGULARITY_MARGIN,
                 names.P_COUNTS_PER_REV, names.P_TIME_SCALE, names.P_MAX_VELOCITY,
                 names.P_MAX_ACCELERATION, names.P_PUBLISH_RATE)
#: The sensor parameters a run reads before it moves.
SENSOR_PARAMS = (names.P_MODE, names.P_RATE)
#: The driver's geometry parameters and the ~/status keys that show them.
STATUS_GEOMETRY = {names.P_HOME_POSITION: names.DRIVER_KEY_HOME_POSITION,
                   names.P_LINK_LENGTHS: names.DRIVER_KEY_LINK_LENGTHS,
                   names.P_LINK_LENGTHS_EXTENDED: names.DRIVER_KEY_LINK_LENGTHS_EXTENDED}


def rig_info(driver: str, sensor: str, d: Mapping[str, Any], i: Mapping[str, Any],
             noise_sigma: list[float] | None) -> RigInfo:
    """The rig as its parameters describe it (``d`` the driver's, ``i`` the sensor's)."""
    nominal = FiveBarParams.from_lengths(
        d.get(names.P_NOMINAL_HOME, kinematics.NOMINAL.home),
        d.get(names.P_NOMINAL_LENGTHS, kinematics.NOMINAL.link_lengths))
    home = np.array(d[names.P_HOME_POSITION], dtype=float)
    lengths = np.array(d[names.P_LINK_LENGTHS], dtype=float)
    ext = np.array(d.get(names.P_LINK_LENGTHS_EXTENDED, []), dtype=float)
    model = FiveBarParams.from_parameters(home, lengths, ext)
    cpr = d.get(names.P_COUNTS_PER_REV)
    return RigInfo(
        driver, sensor, home, lengths, ext, nominal, model, str(i.get(names.P_MODE)),
        margin=float(d.get(names.P_SINGULARITY_MARGIN, 0.0)),
        lower=d.get(names.P_JOINT_LOWER), upper=d.get(names.P_JOINT_UPPER),
        step=2.0 * math.pi / cpr if cpr else 0.0,
        time_scale=float(d.get(names.P_TIME_SCALE, 1.0)),
        max_velocity=d.get(names.P_MAX_VELOCITY),
        max_acceleration=d.get(names.P_MAX_ACCELERATION), rate=i.get(names.P_RATE),
        noise_sigma=noise_sigma, publish_rate=d.get(names.P_PUBLISH_RATE))


def noise_sigma(values: Mapping[str, str] | None) -> list[float] | None:
    """The sensor's stated noise per axis (m) from its diagnostics values, if it states it."""
    try:
        return [float(x) for x in (values or {})[names.DIAG_NOISE_SIGMA].split(',')]
    except (KeyError, ValueError):
        return None


def status_geometry(values: Mapping[str, str]) -> dict[str, list[float]] | None:
    """The geometry as the driver's ~/status shows it, or None if it does not."""
    try:
        return {n: [float(x) for x in values[key].split(',') if x.strip()]
                for n, key in STATUS_GEOMETRY.items()}
    except (KeyError, ValueError):
        return None


def geometry(values: Mapping[str, Any]) -> dict[str, list[float]]:
    """The three geometry parameters of ``values`` as lists of floats ([] when absent)."""
    return {n: [float(v) for v in values.get(n, [])] for n in GEOMETRY_NAMES}


def sensor_fault(error: bool, values: Mapping[str, str], epoch: str | None,
                 label: str) -> BeamBreakError | None:
    """The sensor lost its zero (beam interrupted, diagnostics ERROR) or was zeroed again by
    someone else since the run's zero ``epoch``; None when its readings still count."""
    beam = values.get(names.DIAG_BEAM, names.BEAM_OK)
    if beam != names.BEAM_OK or error:
        return BeamBreakError(f'interferometer beam interrupted at {label} ({beam or "error"}): '
                              'readings after a break cannot be related to those before; '
                              'calibration stopped')
    now = values.get(names.DIAG_ZERO_EPOCH)
    if epoch is not None and now != epoch:
        return BeamBreakError(f'interferometer re-zeroed during the sweep at {label} '
                              f'(zero_epoch {epoch} -> {now}): readings would mix two zeros; '
                              'calibration stopped')
    return None


def geometry_fault(expected: Mapping[str, list[float]] | None,
                   shown: Mapping[str, list[float]] | None, driver: str,
                   label: str) -> RunError | None:
    """The driver shows other geometry than the run expects (another client wrote it)."""
    if expected is None or shown is None or all(shown[n] == expected.get(n, []) for n in shown):
        return None
    changed = ', '.join(f'{n} = {shown[n]}' for n in shown if shown[n] != expected.get(n, []))
    return RunError(f'the parameters of {driver} changed during the run at {label} '
                    f'({changed}; another client wrote them): the joint increments would mix '
                    'two models; calibration stopped')
