"""The CiA 402 rules as plain functions (no bus): the state machine both ways, the homing bits,
the homing methods of the simulated drive, and the unit conversion at the seam."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fivebar_driver.control import motor
from fivebar_driver.hardware.cia402 import protocol as p402
from fivebar_driver.sim.cia402_drive import DriveHoming

S = p402.State


@pytest.mark.parametrize('state', list(S))
def test_each_state_decodes_from_its_statusword_whatever_the_other_bits(state):
    extra = p402.SW_VOLTAGE_ENABLED | p402.SW_REMOTE | p402.SW_TARGET_REACHED | \
        p402.SW_HOMING_ATTAINED
    assert p402.decode_state(state.bits) is state
    assert p402.decode_state(state.bits | (extra & ~0x6F)) is state


@pytest.mark.parametrize('state, cw, new', [
    (S.SWITCH_ON_DISABLED, p402.CW_SHUTDOWN, S.READY_TO_SWITCH_ON),            # 2
    (S.READY_TO_SWITCH_ON, p402.CW_SWITCH_ON, S.SWITCHED_ON),                  # 3
    (S.SWITCHED_ON, p402.CW_ENABLE_OPERATION, S.OPERATION_ENABLED),            # 4
    (S.OPERATION_ENABLED, p402.CW_SWITCH_ON, S.SWITCHED_ON),                   # 5
    (S.SWITCHED_ON, p402.CW_SHUTDOWN, S.READY_TO_SWITCH_ON),                   # 6
    (S.READY_TO_SWITCH_ON, p402.CW_DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED),     # 7
    (S.READY_TO_SWITCH_ON, p402.CW_QUICK_STOP, S.SWITCH_ON_DISABLED),          # 7
    (S.OPERATION_ENABLED, p402.CW_SHUTDOWN, S.READY_TO_SWITCH_ON),             # 8
    (S.OPERATION_ENABLED, p402.CW_DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED),      # 9
    (S.SWITCHED_ON, p402.CW_DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED),            # 10
    (S.OPERATION_ENABLED, p402.CW_QUICK_STOP, S.QUICK_STOP_ACTIVE),            # 11
    (S.QUICK_STOP_ACTIVE, p402.CW_DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED),      # 12
    (S.QUICK_STOP_ACTIVE, p402.CW_ENABLE_OPERATION, S.OPERATION_ENABLED),      # 16
    (S.FAULT, p402.CW_FAULT_RESET, S.SWITCH_ON_DISABLED),                      # 15
    # no transition
    (S.SWITCH_ON_DISABLED, p402.CW_ENABLE_OPERATION, S.SWITCH_ON_DISABLED),
    (S.FAULT, p402.CW_ENABLE_OPERATION, S.FAULT),
    (S.QUICK_STOP_ACTIVE, p402.CW_QUICK_STOP, S.QUICK_STOP_ACTIVE),
    (S.OPERATION_ENABLED, p402.CW_ENABLE_OPERATION | p402.CW_HOMING_START, S.OPERATION_ENABLED),
    (S.NOT_READY_TO_SWITCH_ON, p402.CW_SHUTDOWN, S.NOT_READY_TO_SWITCH_ON),
])
def test_device_transitions_follow_the_cia402_table(state, cw, new):
    assert p402.device_transition(state, cw) is new


def test_a_fault_resets_only_on_a_rising_edge_of_bit_7():
    assert p402.device_transition(S.FAULT, p402.CW_FAULT_RESET, p402.CW_FAULT_RESET) is S.FAULT
    assert p402.device_transition(S.FAULT, p402.CW_FAULT_RESET, 0) is S.SWITCH_ON_DISABLED


@pytest.mark.parametrize('start', [S.SWITCH_ON_DISABLED, S.READY_TO_SWITCH_ON, S.SWITCHED_ON,
                                   S.QUICK_STOP_ACTIVE, S.FAULT, S.OPERATION_ENABLED])
def test_the_master_walk_reaches_operation_enabled_from_every_state(start):
    """What Cia402Backend does by SDO: the TOWARDS_ENABLED controlword until enabled."""
    state, last, path = start, -1, [start]
    while state is not S.OPERATION_ENABLED:
        cw = p402.TOWARDS_ENABLED[state]
        if cw == p402.CW_FAULT_RESET and last == cw:
            state = p402.device_transition(state, p402.CW_DISABLE_VOLTAGE, last)
            last = p402.CW_DISABLE_VOLTAGE
        state, last = p402.device_transition(state, cw, last), cw
        path.append(state)
        assert len(path) <= 6, path
    assert p402.TOWARDS_ENABLED[S.NOT_READY_TO_SWITCH_ON] is None   # the drive moves on alone


@pytest.mark.parametrize('bits, status', [
    (0, 'in progress'), (p402.SW_TARGET_REACHED, 'interrupted'),
    (p402.SW_HOMING_ATTAINED, 'attained'),
    (p402.SW_HOMING_ATTAINED | p402.SW_TARGET_REACHED, 'completed'),
    (p402.SW_HOMING_ERROR, 'error'), (p402.SW_HOMING_ERROR | p402.SW_TARGET_REACHED, 'error'),
])
def test_homing_status_from_bits_10_12_13(bits, status):
    assert p402.homing_status(bits | S.OPERATION_ENABLED.bits) == status


# -- the simulated drive's homing methods ---------------------------------------------------------

SPACING = 2 * math.pi / 64
ENCODER = motor.with_index_at(motor.EncoderSpec(2 ** 22, 64), 0.7342)
SWITCH = motor.HomeSwitch(0.7342 - math.pi / 64, 0.001)   # half a spacing below the index


def _home(method: int, phi: float, seed: int = 3, switch=SWITCH) -> DriveHoming:
    h = DriveHoming(p402.HOMING_METHODS[method], phi, switch, ENCODER, (0.5, 0.25),
                    np.random.default_rng(seed))
    for _ in range(10000):
        h.step(0.01)
        if h.done or h.error:
            break
    return h


@pytest.mark.parametrize('method, landing', [(3, -1), (4, 0), (5, 0), (6, -1)])
@pytest.mark.parametrize('start', [-0.1, +0.1])          # below the switch edge, on the switch
def test_each_method_lands_on_its_index_from_either_side(method, landing, start):
    """4 and 5 end on the first index above the switch edge (the paper's home, 0.7342 here),
    3 and 6 on the first one below it; the drive reports the distance it measured."""
    h = _home(method, SWITCH.angle + start)
    assert h.done and not h.error
    k = round((h.phi - ENCODER.index_phase) / SPACING)
    assert h.phi == pytest.approx(ENCODER.index_phase + k * SPACING, abs=1e-12)
    assert h.phi == pytest.approx(0.7342 + landing * SPACING, abs=1e-9)
    expected = 0.7342 - SWITCH.angle if landing == 0 else SWITCH.angle - (0.7342 - SPACING)
    assert h.seq.switch_to_index == pytest.approx(expected, abs=6 * SWITCH.sigma)


def test_method_4_is_the_sequence_of_the_simulated_motors():
    h = _home(4, 0.5, seed=11)
    seq = motor.HomingSequence(0.5, SWITCH, ENCODER, 0.5, np.random.default_rng(11))
    while not seq.done:
        seq.step(0.01)
    assert h.phi == seq.phi and h.seq.switch_to_index == seq.switch_to_index


@pytest.mark.parametrize('method', [3, 4])
def test_a_switch_that_never_triggers_ends_in_a_homing_error(method):
    h = _home(method, 0.5, switch=motor.HomeSwitch(math.inf, 0.0))
    assert h.error and not h.done and h.travel > 2 * math.pi


# -- units ----------------------------------------------------------------------------------------

DIRECT = p402.PositionUnits.from_objects((2 ** 22, 1))
MILLIDEGREES = p402.PositionUnits.from_objects((2 ** 20, 1), (4, 1), (360_000, 1))


@given(st.floats(-50.0, 50.0, allow_nan=False))
def test_rad_to_units_and_back_within_half_a_unit(q):
    for units in (DIRECT, MILLIDEGREES):
        u = units.to_units(q)
        assert abs(float(units.to_rad(u)) - q) <= 0.5 * units.angle + 1e-12
        assert int(units.to_units(units.to_rad(u))) == int(u)


@given(st.integers(-2 ** 30, 2 ** 30))
def test_units_to_driver_counts(u):
    assert int(DIRECT.to_counts(u, 2 ** 22)) == u
    # 1/1000 deg per unit, 2^22 increments per revolution (2^20 x gear 4)
    assert MILLIDEGREES.increments_per_revolution == 2 ** 22
    assert int(MILLIDEGREES.to_counts(u, 2 ** 22)) == round(u * 2 ** 22 / 360_000)


def test_bad_factor_objects_are_refused():
    with pytest.raises(ValueError, match='0x6091 must hold two positive numbers, got 0, 1'):
        p402.PositionUnits.from_objects((2 ** 22, 1), (0, 1))
