"""Simulation profiles: the true robot behind the simulated rig (pure Python, no rclpy).

A profile is a YAML file (SI units) holding what the plant knows and the calibration side must
find out: the true joint angles of the home index pulses, the true link lengths (three as in the
paper, or one per link), the rotation of the interferometer frame and where the home switches
sit. Profiles are found by name in ``<prefix>/share/fivebar_driver/config/sim_profiles/`` for each
prefix of ``AMENT_PREFIX_PATH`` (what ament_index's ``get_package_share_directory`` does; it is
not installed here), then in the source tree's ``config/sim_profiles/`` next to this package
(a --symlink-install or an uninstalled checkout), or by path.

Keys (all optional except ``true_home_position``)::

    description: text
    true_home_position: [theta10, theta20]          # rad, physical angles of the home indices
    true_link_lengths: [e, l1, l2]                  # m, paper model (default nominal)
    true_link_lengths_extended: [e, l11, l12, l21, l22]  # m, one per link (overrides the above)
    frame_rotation: 0.0                             # rad, interferometer frame vs base frame
    switch_offset: [0.0490874, 0.0490874]           # rad, switch edge this far before the index
    start_position: [a, b]                          # rad, true joint angles at power-on
    switch_drift: [0.0, 0.0]                        # rad, switch edges moved since calibration
    switch_drift_per_homing: [0.0, 0.0]             # rad, further edge movement every homing
    unmodelled: {backlash: [b1, b2], ...}           # errors outside the model (plant_errors)
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from fivebar_driver.share import SOURCE_ROOT, share_directories
from fivebar_driver.sim import plant_errors
from fivebar_interfaces_py.model.kinematics import NOMINAL, FiveBarParams

#: Half an index spacing (64 per revolution): the switch as far from any index as it can be.
DEFAULT_SWITCH_OFFSET = math.pi / 64
#: Power-on position below the switch, so that homing first drives toward it.
DEFAULT_START_BELOW_SWITCH = 0.1
KEYS = ('description', 'true_home_position', 'true_link_lengths', 'true_link_lengths_extended',
        'frame_rotation', 'switch_offset', 'start_position', plant_errors.KEY,
        'switch_drift', 'switch_drift_per_homing')


class ProfileError(ValueError):
    """A profile that cannot be found or read; the message is one line."""


@dataclass(frozen=True)
class SimProfile:
    name: str
    truth: FiveBarParams            # home = true angles of the home index pulses
    frame_rotation: float = 0.0     # rad
    switch_offset: tuple[float, float] = (DEFAULT_SWITCH_OFFSET, DEFAULT_SWITCH_OFFSET)
    start_position: tuple[float, float] | None = None
    description: str = ''
    path: str = ''
    unmodelled: plant_errors.Unmodelled = plant_errors.Unmodelled()   # all off
    #: rad: how far each switch edge has moved since the day the profile's calibration was made
    #: (+ = later in the positive homing direction, i.e. toward +phi)
    switch_drift: tuple[float, float] = (0.0, 0.0)
    #: rad per homing: a switch creeping during a run (homing k sees drift + k * this)
    switch_drift_per_homing: tuple[float, float] = (0.0, 0.0)

    @property
    def switch_angles(self) -> np.ndarray:
        """Physical angles of the two switch edges at power-on (with switch_drift), rad."""
        return self.truth.home - np.asarray(self.switch_offset) + np.asarray(self.switch_drift)

    def switch_angles_at(self, homing: int) -> np.ndarray:
        """The switch edges at the ``homing``-th homing since power-on (0 = the first), rad."""
        return self.switch_angles + int(homing) * np.asarray(self.switch_drift_per_homing)

    @property
    def start(self) -> np.ndarray:
        """True joint angles at power-on, rad."""
        if self.start_position is not None:
            return np.asarray(self.start_position, dtype=float)
        return self.switch_angles - DEFAULT_START_BELOW_SWITCH


def profile_directories() -> list[Path]:
    dirs = [d / 'config' / 'sim_profiles' for d in share_directories()]
    dirs.append(SOURCE_ROOT / 'config' / 'sim_profiles')   # a source checkout
    return [d for d in dirs if d.is_dir()]


def available_profiles() -> list[str]:
    return sorted({p.stem for d in profile_directories() for p in d.glob('*.yaml')})


def find_profile(name_or_path: str) -> Path:
    """Path of a profile given by name (``paper_simulation``) or by path (``x/y.yaml``)."""
    text = str(name_or_path).strip()
    if not text:
        raise ProfileError('no simulation profile given')
    if os.sep in text or text.endswith(('.yaml', '.yml')):
        path = Path(text).expanduser()
        if not path.is_file():
            raise ProfileError(f'simulation profile file {text} not found')
        return path
    for d in profile_directories():
        path = d / f'{text}.yaml'
        if path.is_file():
            return path
    known = ', '.join(available_profiles()) or 'none installed'
    raise ProfileError(f'unknown simulation profile {text!r} (known: {known})')


def _vector(data: dict, key: str, n: int, default: Sequence[float] | None = None) -> np.ndarray:
    value = data.get(key, default)
    if value is None:
        raise ProfileError(f'{key} is missing')
    if not isinstance(value, (list, tuple)) or len(value) != n or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
        raise ProfileError(f'{key} must be a list of {n} numbers')
    v = np.array(value, dtype=float)
    if not np.all(np.isfinite(v)):
        raise ProfileError(f'{key} must be finite')
    return v


def parse_profile(data: Any, name: str = 'profile', path: str = '') -> SimProfile:
    """Build a profile from parsed YAML; ProfileError with a one-line reason if it is wrong."""
    if not isinstance(data, dict):
        raise ProfileError('a simulation profile must be a YAML mapping')
    unknown = sorted(set(data) - set(KEYS))
    if unknown:
        raise ProfileError(f'unknown keys {", ".join(map(str, unknown))}')
    home = _vector(data, 'true_home_position', 2)
    if 'true_link_lengths_extended' in data:
        e, l11, l12, l21, l22 = _vector(data, 'true_link_lengths_extended', 5)
    else:
        e, l1, l2 = _vector(data, 'true_link_lengths', 3, NOMINAL.link_lengths.tolist())
        l11, l12, l21, l22 = l1, l1, l2, l2
    truth = FiveBarParams(float(home[0]), float(home[1]), float(e), float(l11), float(l12),
                          float(l21), float(l22))
    reason = truth.validate()
    if reason:
        raise ProfileError(reason)
    rotation = data.get('frame_rotation', 0.0)
    if isinstance(rotation, bool) or not isinstance(rotation, (int, float)) \
            or not math.isfinite(rotation):
        raise ProfileError('frame_rotation must be a finite number (rad)')
    offset = _vector(data, 'switch_offset', 2, (DEFAULT_SWITCH_OFFSET, DEFAULT_SWITCH_OFFSET))
    start = _vector(data, 'start_position', 2) if 'start_position' in data else None
    drift = _vector(data, 'switch_drift', 2, (0.0, 0.0))
    creep = _vector(data, 'switch_drift_per_homing', 2, (0.0, 0.0))
    try:
        unmodelled = plant_errors.parse(data.get(plant_errors.KEY))
    except plant_errors.PlantErrorsError as exc:
        raise ProfileError(str(exc)) from None
    return SimProfile(
        name=name, truth=truth, frame_rotation=float(rotation),
        switch_offset=(float(offset[0]), float(offset[1])),
        start_position=None if start is None else (float(start[0]), float(start[1])),
        description=str(data.get('description', '')), path=path, unmodelled=unmodelled,
        switch_drift=(float(drift[0]), float(drift[1])),
        switch_drift_per_homing=(float(creep[0]), float(creep[1])))


def load_profile(name_or_path: str) -> SimProfile:
    """Find and read a profile; ProfileError with a one-line reason on any problem."""
    path = find_profile(name_or_path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ProfileError(f'cannot read simulation profile {path}: {first}') from None
    try:
        return parse_profile(data, path.stem, str(path))
    except ProfileError as exc:
        raise ProfileError(f'simulation profile {path}: {exc}') from None
