"""``write_home_offset`` (issue 12): the cia402 backend writes the adopted home_position to the
drives as their home offset 0x607C (counts, fivebar_calibration's convention) and stores it
(0x1010); the drives' own homing then reports the calibrated angle, and the driver's joint
angles stay what they were without it. Simulated drives on python-can's virtual bus, in this
process (the backend alone, and the driver node in-process).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rosutil import wait_until
from test_cia402_bus import PROFILE, STEP, Bus, one_line
from test_cia402_driver import DRIVER, InProcess

from fivebar_calibration.output import exports
from fivebar_driver.hardware.backend import BackendError
from fivebar_driver.hardware.cia402 import protocol as p402
from fivebar_interfaces_py.contract import names

CPR = 2 ** 22
#: a calibrated home: the profile's true one (where the index the homing finds is mounted)
HOME = tuple(float(a) for a in PROFILE.truth.home)
OTHER = (HOME[0] + 1e-3, HOME[1] - 2e-3)
REFUSED = ('motor_2 (node 2): SDO write save of 0x1010 sub 1 refused: Code 0x08000020, Data '
           'cannot be transferred or stored to the application; 0x607C set back to ')


@pytest.fixture
def bus():
    made: list[Bus] = []

    def make(home=HOME, **kw) -> Bus:
        b = Bus(start=False, **kw)
        made.append(b)
        b.backend.home_position = home
        b.start()
        return b
    yield make
    for b in made:
        b.close()


def offsets(b: Bus) -> list[int]:
    return [d.value(p402.HOME_OFFSET) for d in b.drives]


def test_the_driver_and_the_calibration_give_the_same_counts():
    rng = np.random.default_rng(5)
    for cpr in (4096, 10000, CPR):
        for angle in [*rng.uniform(-2 * math.pi, 2 * math.pi, 300), 0.0, *HOME]:
            assert p402.home_offset_counts(angle, cpr) == exports.home_offset_counts(angle, cpr)
    with pytest.raises(ValueError, match='INTEGER32'):
        p402.home_offset_counts(1e6, CPR)


def test_the_home_offset_round_trips_and_the_drives_homing_gives_the_calibrated_angle(bus):
    b = bus(write_home_offset=True)
    want = exports.cia402_home_offsets(HOME, CPR)
    assert offsets(b) == want
    assert [d.stored_value(p402.HOME_OFFSET) for d in b.drives] == want   # stored (0x1010)
    assert [a.read(p402.HOME_OFFSET) for a in b.backend.axes] == want     # SDO upload
    b.home()
    for d, c in zip(b.drives, want, strict=True):
        assert d.position == c                          # position actual = 0x607C at the index
        assert abs(d.position * STEP - d.phi) <= STEP   # = the true (calibrated) angle
    assert list(b.backend.read(0.0).counts) == [0, 0]   # the driver still counts from home

    b.backend.adopt_home(OTHER)                         # the calibration's write, homed
    want = exports.cia402_home_offsets(OTHER, CPR)
    assert offsets(b) == want and [d.stored_value(p402.HOME_OFFSET) for d in b.drives] == want
    assert list(b.backend.read(0.0).counts) == [0, 0]   # effective from the next homing
    b.home()
    assert [d.position for d in b.drives] == want


def test_joint_states_are_the_same_with_and_without_writing_the_home_offset(bus):
    plain, written = bus(), bus(write_home_offset=True)
    assert offsets(plain) == [0, 0] and offsets(written) != [0, 0]

    def same() -> None:
        a, b = plain.controller, written.controller
        assert np.array_equal(a.believed(), b.believed())
        assert np.array_equal(a.reading.counts, b.reading.counts)
    for b in (plain, written):
        b.home()
    same()
    assert [d.position for d in plain.drives] == [0, 0]
    for q in ([0.9, 2.2], [0.7, 2.5]):
        for b in (plain, written):
            b.move(q)
        same()
        assert np.allclose(plain.rig.true_angles(), written.rig.true_angles(), atol=STEP)
    written.backend.adopt_home(OTHER)
    for b in (plain, written):
        b.home()
        b.move([0.9, 2.2])
    same()


def test_a_drive_that_refuses_the_store_refuses_the_adoption_and_nothing_changes(bus):
    b = bus(write_home_offset=True)
    b.home()
    before = offsets(b)
    b.drives[1].refuse_store = True
    with pytest.raises(BackendError) as exc:
        b.backend.adopt_home(OTHER)
    assert one_line(str(exc.value)) == f'{REFUSED}{before[1]}'
    assert offsets(b) == before                        # motor_1's write was undone too
    assert [d.stored_value(p402.HOME_OFFSET) for d in b.drives] == before
    assert b.backend.home_position == HOME and b.backend.fault == ''
    b.home()
    assert [d.position for d in b.drives] == before


def test_a_refused_store_at_start_is_one_line():
    b = Bus(start=False, write_home_offset=True)
    try:
        b.drives[0].refuse_store = True
        b.backend.home_position = HOME
        with pytest.raises(BackendError) as exc:
            b.start()
        assert one_line(str(exc.value)).startswith(
            'motor_1 (node 1): SDO write save of 0x1010 sub 1 refused: Code 0x08000020')
        assert b.drives[0].value(p402.HOME_OFFSET) == 0
    finally:
        b.close()


# -- the driver node -----------------------------------------------------------------------------

@pytest.fixture
def node_rig(ros_domain):
    r = InProcess(ros_domain, {names.P_WRITE_HOME_OFFSET: True})
    yield r
    r.close()


def test_the_driver_writes_each_adopted_home_position_and_refuses_a_refused_store(node_rig):
    r = node_rig
    drives = r.driver.hardware.simulation.drives
    home = r.driver.controller.model.home
    assert offsets_of(drives) == exports.cia402_home_offsets(home, CPR)   # at start
    params = AsyncParameterClient(r.client, DRIVER)
    wait_until(params.services_are_ready, 20, 'the parameter services')

    def write(value) -> object:
        future = params.set_parameters_atomically(
            [Parameter(names.P_HOME_POSITION, value=list(value))])
        wait_until(future.done, 20, 'the parameter write')
        return future.result().result

    new = (float(home[0]) + 0.01, float(home[1]) - 0.01)
    assert write(new).successful
    assert offsets_of(drives) == exports.cia402_home_offsets(new, CPR)
    assert r.call(names.HOME).success
    q = r.driver.controller.believed()
    assert np.allclose(q, new, atol=1e-9)               # believed: the adopted home, as before
    assert np.allclose([d.position * STEP for d in drives], new, atol=STEP)

    drives[0].refuse_store = True
    before = offsets_of(drives)
    result = write((new[0] + 0.01, new[1]))
    assert not result.successful
    assert one_line(result.reason).startswith(
        'home_position not adopted: motor_1 (node 1): SDO write save of 0x1010 sub 1 refused')
    assert offsets_of(drives) == before
    assert np.allclose(r.driver.controller.model.home, new)


def offsets_of(drives) -> list[int]:
    return [d.value(p402.HOME_OFFSET) for d in drives]
