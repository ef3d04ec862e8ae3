"""The calibration a driver runs on: identity, record, lease request and status keys (no rclpy).

The calibration node writes the geometry together with its record (``RECORD_PARAMS``: id, date,
robot, switch-to-index d0, calibrated region) and, to adopt on trial, ``calibration_lease`` in
one atomic set. A person's geometry write carries none of it: ``manual_additions`` adds what
makes it honest (``calibration_id`` 'manual', the records that no longer describe the geometry
cleared), in the same set, so the parameter services show what the driver runs on.
A record written alone while a homing's index slip stands (``index_slip.record_write``) may
not make the driver forget that slip: cleared, the calibration is dropped (``dropped``: the
nominal geometry, no record, in the same set). ``lease_duration`` says whether a set starts a
lease (``lease.CalibrationLease``);
``status_values`` gives the ``~/status`` keys of all this.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from fivebar_interfaces_py.contract import names
from fivebar_interfaces_py.model import kinematics

if TYPE_CHECKING:
    from fivebar_driver.control.controller import Controller

#: What a geometry write without ``calibration_id`` also sets (no lease unless it asks for
#: one: the parameter must not go on showing the last adoption's).
MANUAL = {names.P_CALIBRATION_ID: names.CALIBRATION_MANUAL, names.P_CALIBRATION_DATE: '',
          names.P_CALIBRATION_ROBOT_ID: '', names.P_CALIBRATION_SWITCH_TO_INDEX: [],
          names.P_CALIBRATED_REGION: [], names.P_CALIBRATION_LEASE: 0.0}
#: The record of nominal values (no calibration file, or one refused): none.
NO_RECORD = {**MANUAL, names.P_CALIBRATION_ID: ''}


def changes_geometry(changes: Mapping[str, Any]) -> bool:
    return any(n in changes for n in names.GEOMETRY_PARAMS)


def manual_additions(changes: Mapping[str, Any]) -> dict[str, Any]:
    """Values to add to a set that writes geometry without a ``calibration_id`` ({} else).

    Keys the set gives itself are kept as given.
    """
    if not changes_geometry(changes) or names.P_CALIBRATION_ID in changes:
        return {}
    return {k: v for k, v in MANUAL.items() if k not in changes}


def record_only(changes: Mapping[str, Any]) -> bool:
    """A set that writes ``calibration_switch_to_index`` without the geometry it describes."""
    return names.P_CALIBRATION_SWITCH_TO_INDEX in changes and not changes_geometry(changes)


def dropped(changes: Mapping[str, Any], nominal: Mapping[str, Any]) -> dict[str, Any]:
    """Values to add to a set that drops the calibration (``index_slip.record_write`` DROP):
    the ``nominal`` geometry and no record (calibration_id ''); keys the set gives are kept."""
    return {k: v for k, v in {**nominal, **NO_RECORD}.items() if k not in changes}


def start_additions(start: Mapping[str, Any], nominal: Mapping[str, Any]) -> dict[str, Any]:
    """Values to set at start when the start values (``-p``, ``--params-file``) hold a geometry
    other than ``nominal`` without a ``calibration_id``: 'manual' and no record, as a write of
    that geometry at run time (``manual_additions``); {} else. A calibration.yaml loaded as
    ``--params-file`` and cut short has no id (it is written last): never a calibration."""
    if start.get(names.P_CALIBRATION_ID):
        return {}
    return dict(MANUAL) if not_nominal(start, nominal) else {}


def not_nominal(values: Mapping[str, Any], nominal: Mapping[str, Any]) -> list[str]:
    """The geometry parameters of ``values`` that differ from ``nominal``."""
    return [n for n in names.GEOMETRY_PARAMS if n in values and not np.array_equal(
        np.asarray(values[n], dtype=float), np.asarray(nominal[n], dtype=float))]


def lease_duration(changes: Mapping[str, Any]) -> float:
    """Seconds of the lease this set asks for: > 0 only for a geometry set carrying a lease."""
    lease = changes.get(names.P_CALIBRATION_LEASE, 0.0)
    if not changes_geometry(changes) or isinstance(lease, bool) or \
            not isinstance(lease, (int, float)):
        return 0.0
    return max(float(lease), 0.0)


def record_of(value: Any) -> np.ndarray | None:
    """The switch record d0 (rad) of a ``calibration_switch_to_index`` value; None if empty."""
    v = np.asarray(list(value) if value is not None else [], dtype=float)
    return v if v.size else None


def region_state(region: Any, xy: np.ndarray | None) -> str:
    """Is the believed end point ``xy`` (m, None = unknown) inside ``calibrated_region``?"""
    box = np.asarray(list(region), dtype=float)
    if box.size != 4 or xy is None or not np.all(np.isfinite(xy)):
        return names.FLAG_UNKNOWN
    inside = box[0] <= xy[0] <= box[1] and box[2] <= xy[1] <= box[3]
    return names.FLAG_TRUE if inside else names.FLAG_FALSE


def believed_end_point(c: Controller) -> np.ndarray | None:
    """The end point the driver believes (corrected_pose), m; None unhomed or unreachable."""
    if c.state == names.STATE_UNHOMED:
        return None
    fk = kinematics.forward(c.believed(), c.model, classify=False)   # reach only
    return fk.values if bool(np.all(fk.ok)) else None


def status_values(c: Controller, value: Any, lease_text: str) -> dict[str, Any]:
    """The ``~/status`` keys of the calibration; ``value(name)`` reads a driver parameter."""
    slip = c.slip
    checked = bool(np.all(slip.checked)) and c.switch_record is not None
    region = value(names.P_CALIBRATED_REGION)
    d_home = c.switch_to_index - slip.periods * c.index_spacing
    return {
        names.DRIVER_KEY_ROBOT_ID: value(names.P_ROBOT_ID),
        names.DRIVER_KEY_CALIBRATION_ID: value(names.P_CALIBRATION_ID),
        names.DRIVER_KEY_CALIBRATION_DATE: value(names.P_CALIBRATION_DATE),
        names.DRIVER_KEY_CALIBRATION_LEASE: lease_text,
        names.DRIVER_KEY_INDEX_SLIP: [int(n) for n in slip.periods],
        names.DRIVER_KEY_SWITCH_DRIFT: [float(x) for x in slip.drift] if checked else '',
        names.DRIVER_KEY_SWITCH_TO_HOME_INDEX: [float(x) for x in d_home],
        names.DRIVER_KEY_CALIBRATED_REGION: [float(x) for x in region],
        names.DRIVER_KEY_IN_CALIBRATED_REGION: region_state(region, believed_end_point(c)),
    }
