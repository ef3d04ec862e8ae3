"""The driver's calibration file (``calibration_file``): read and checked whole (no rclpy).

The file is a parameters YAML in ``--params-file`` format::

    fivebar_driver:            # or /** or the node's full name, e.g. /robot1/fivebar_driver
      ros__parameters:
        home_position: [0.7, 2.44]           # rad
        link_lengths: [0.02497, 0.07003, 0.09997]   # m (e, l1, l2)
        link_lengths_extended: []            # m (e, l11, l12, l21, l22), optional
        calibration_id: ...                  # optional record (RECORD_PARAMS): id, date, robot,
        calibration_robot_id: robot1         #   switch-to-index d0 (rad), calibrated_region (m)

A file whose ``calibration_robot_id`` names another robot than the driver's non-empty
``robot_id`` is refused whole, like any other bad file. ``load_calibration_file`` checks all of
it before anything is adopted: the file is loaded whole or not at all. A file that carries the
``names.CALIBRATION_FILE_COMPLETE`` line (every file the calibration writes) must also end with
``names.CALIBRATION_FILE_END``: one cut short is refused even where what is left still parses.
"""

from __future__ import annotations

import datetime
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from fivebar_driver.control.params import (
    DEFAULT_INDEX_PERIOD,
    GeometryBounds,
    check_calibration_write,
    check_geometry,
    foreign_robot,
)
from fivebar_interfaces_py.contract import names


class CalibrationFileError(ValueError):
    """A calibration file that cannot be adopted; the message is one line."""


def section_names(node_name: str, namespace: str = '/') -> list[str]:
    """Keys of a params file that address this node, lowest precedence first."""
    ns = namespace.rstrip('/')
    full = f'{ns}/{node_name}'
    return ['/**', node_name, '/' + node_name, full.lstrip('/'), full]


def _record_values(found: Mapping[str, Any], robot_id: str, index_period: float
                   ) -> dict[str, Any]:
    """The record keys of a file, checked (a YAML timestamp is taken as its ISO text)."""
    record = {}
    for n in names.RECORD_PARAMS:
        if n in found:
            v = found[n]
            record[n] = v.isoformat() if isinstance(v, (datetime.date, datetime.datetime)) else v
    reason = foreign_robot(record.get(names.P_CALIBRATION_ROBOT_ID, ''), robot_id) \
        or check_calibration_write(record, '', index_period)
    if reason:
        raise CalibrationFileError(reason)
    return {n: [float(x) for x in v] if isinstance(v, list) else v for n, v in record.items()}


def parse_calibration(data: Any, sections: Sequence[str],
                      bounds: GeometryBounds, current: Mapping[str, Any], robot_id: str = '',
                      index_period: float = DEFAULT_INDEX_PERIOD) -> dict[str, Any]:
    """Geometry and record values of a parsed calibration file, all checked (the record made
    on another robot than a non-empty ``robot_id`` too); CalibrationFileError if not."""
    if not isinstance(data, dict):
        raise CalibrationFileError('not a parameters file (expected a YAML mapping)')
    found: dict[str, Any] = {}
    matched = False
    for key in dict.fromkeys(sections):
        if key in data:
            matched = True
            section = data[key]
            params = section.get('ros__parameters') if isinstance(section, dict) else None
            if not isinstance(params, dict):
                raise CalibrationFileError(f'section {key!r} has no ros__parameters mapping')
            found.update({k: v for k, v in params.items()
                          if k in names.GEOMETRY_PARAMS or k in names.RECORD_PARAMS})
    if not matched:
        raise CalibrationFileError(
            f'no section for this node ({" or ".join(sorted(set(sections[1:3])))} or /**)')
    if not any(n in found for n in names.GEOMETRY_PARAMS):
        raise CalibrationFileError(f'no {", ".join(names.GEOMETRY_PARAMS)} in ros__parameters')
    record = _record_values(found, robot_id, index_period)
    values = {n: found.get(n, current[n]) for n in names.GEOMETRY_PARAMS}
    reason = check_geometry(values, bounds)
    if reason:
        raise CalibrationFileError(reason)
    geometry = {n: [float(x) for x in found[n]] for n in names.GEOMETRY_PARAMS if n in found}
    return {**geometry, **record}


def load_calibration_file(path: str, sections: Sequence[str], bounds: GeometryBounds,
                          current: Mapping[str, Any], robot_id: str = '',
                          index_period: float = DEFAULT_INDEX_PERIOD) -> dict[str, Any]:
    """Read and check a calibration file; CalibrationFileError with a one-line reason."""
    try:
        text = Path(path).expanduser().read_text()
    except OSError as exc:
        raise CalibrationFileError(f'cannot read {path}: {exc.strerror or exc}') from None
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    if names.CALIBRATION_FILE_COMPLETE in lines and lines[-1] != names.CALIBRATION_FILE_END:
        raise CalibrationFileError(f'{path} is truncated: it was written complete only with the '
                                   f'last line {names.CALIBRATION_FILE_END!r}, which is missing')
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark is not None else ''
        problem = getattr(exc, 'problem', None) or 'invalid YAML'
        raise CalibrationFileError(f'{path} is not valid YAML{where}: {problem}') from None
    except ValueError as exc:   # PyYAML lets int() errors through (an integer of 5000 digits)
        raise CalibrationFileError(f'{path} is not valid YAML: {exc}'.splitlines()[0]) \
            from None
    try:
        return parse_calibration(data, sections, bounds, current, robot_id, index_period)
    except CalibrationFileError as exc:
        raise CalibrationFileError(f'{path}: {exc}') from None
