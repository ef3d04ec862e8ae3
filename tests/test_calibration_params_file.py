"""A calibration.yaml given as ``--params-file`` (no one checks its end line there) is never
taken, cut short, for a calibration: its ``calibration_id`` is written last and quoted, and a
geometry given at start without an id is 'manual', as a run-time write of it would be.

Pure: every truncation of a calibration.yaml, parsed as the parameters file loader does; then
one DriverNode in this process started with such start values (conftest.make_driver).
"""

from __future__ import annotations

import pytest
import yaml

from fivebar_calibration.output import persist
from fivebar_driver.control import calibration_record, params
from fivebar_interfaces_py.contract import names

B = params.GeometryBounds()
NOMINAL = {names.P_HOME_POSITION: list(B.nominal_home),
           names.P_LINK_LENGTHS: list(B.nominal_lengths), names.P_LINK_LENGTHS_EXTENDED: []}
DEFAULTS = {**NOMINAL, **calibration_record.NO_RECORD}
RECORD = {names.P_CALIBRATION_ID: '3f2a9c8b1d0e', names.P_CALIBRATION_DATE: '2025-01-31T12:00:00Z',
          names.P_CALIBRATION_ROBOT_ID: 'r1', names.P_CALIBRATION_SWITCH_TO_INDEX: [0.0201, 0.049],
          names.P_CALIBRATED_REGION: [-0.025, 0.025, 0.084, 0.137]}
TEXT = persist.calibration_yaml('/fivebar_driver', [0.6981317, 2.443461],
                                [0.02497, 0.07003, 0.09997], extra=RECORD,
                                comment={'date': RECORD[names.P_CALIBRATION_DATE]})


def start_values(text: str) -> dict | None:
    """What a driver started with ``--params-file`` of ``text`` runs on (None: the file does
    not parse, and the driver does not start)."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        return None
    section = (data or {}).get('fivebar_driver') if isinstance(data, dict) else None
    given = (section or {}).get('ros__parameters') if isinstance(section, dict) else None
    given = given if isinstance(given, dict) else {}
    values = {**DEFAULTS, **{k: v for k, v in given.items() if k in DEFAULTS}}
    return {**values, **calibration_record.start_additions(values, NOMINAL)}


def test_the_header_names_the_checked_way_to_load_it():
    head = TEXT.splitlines()[0]
    assert 'calibration_file:=' in head and '--params-file format' not in TEXT


def test_every_truncation_is_the_whole_calibration_manual_or_nominal():
    full = start_values(TEXT)
    assert full[names.P_CALIBRATION_ID] == RECORD[names.P_CALIBRATION_ID]
    seen = set()
    for cut in range(len(TEXT)):
        values = start_values(TEXT[:cut])
        if values is None:
            seen.add('refused')
            continue
        cal_id = values[names.P_CALIBRATION_ID]
        if cal_id == RECORD[names.P_CALIBRATION_ID]:
            assert values == full, cut     # the id certifies all of it
            seen.add('whole')
        elif cal_id == names.CALIBRATION_MANUAL:
            assert {n: values[n] for n in names.RECORD_PARAMS if n != names.P_CALIBRATION_ID} == \
                {n: calibration_record.MANUAL[n] for n in names.RECORD_PARAMS
                 if n != names.P_CALIBRATION_ID}, cut
            seen.add('manual')
        else:
            assert cal_id == '' and not calibration_record.not_nominal(values, NOMINAL), \
                (cut, TEXT[:cut])
            seen.add('nominal')
    assert seen == {'refused', 'whole', 'manual', 'nominal'}


@pytest.mark.parametrize('given, cal_id', [
    ({names.P_HOME_POSITION: [0.70, 2.44]}, names.CALIBRATION_MANUAL),
    ({names.P_HOME_POSITION: [0.70, 2.44],
      names.P_CALIBRATION_SWITCH_TO_INDEX: [0.02, 0.05]}, names.CALIBRATION_MANUAL),
    ({names.P_HOME_POSITION: list(B.nominal_home)}, ''),
    ({names.P_HOME_POSITION: [0.70, 2.44], **RECORD}, RECORD[names.P_CALIBRATION_ID]),
])
def test_a_driver_started_on_a_geometry_without_an_id_runs_it_as_manual(make_driver, given,
                                                                         cal_id):
    node = make_driver(**given)
    assert node.value(names.P_HOME_POSITION) == given[names.P_HOME_POSITION]
    assert node.value(names.P_CALIBRATION_ID) == cal_id
    status = node.calibration.status_values()
    assert status[names.DRIVER_KEY_CALIBRATION_ID] == cal_id
    if cal_id == names.CALIBRATION_MANUAL:   # a record without its id is none
        assert node.value(names.P_CALIBRATION_SWITCH_TO_INDEX) == []
        assert node.controller.switch_record is None
