"""Identifiability: SVD of the scaled Jacobian, refusals naming the parameter and the fix."""

import dataclasses

import numpy as np
import pytest
from ident_helpers import paper_grid, paper_truth, sweep

from fivebar_calibration.identification import (
    IdentificationError,
    assess,
    build_problem,
    identify,
    param_sets,
)
from fivebar_interfaces_py.model.kinematics import NOMINAL


def test_lengths_from_three_points_are_refused():
    sw = sweep('absolute', noise=1e-5).subset([0, 27, 63])
    rep = identify(sw, param_set='home+lengths')
    assert not rep.success
    assert 'too few points' in rep.message and 'home+lengths' in rep.message
    assert 'at least 5 points' in rep.message and 'parameter set home' in rep.message
    assert '--params' not in rep.message      # each interface names its own flag
    assert rep.identifiability.suggested_param_set == 'home'
    assert '\n' not in rep.message
    # nothing to adopt: the nominal model comes back
    assert rep.params == NOMINAL and rep.methods == {}
    # the home alone is fine from the same three points
    assert identify(sw, param_set='home').success


def test_extended_refused_in_displacement_mode_on_a_small_grid():
    # +-7 mm: displacement readings are too short to separate the extended set at 10 um noise
    targets = paper_grid(8, 0.007)
    sw = sweep('displacement', noise=1e-5, targets=targets)
    rep = identify(sw, param_set='extended')
    assert not rep.success
    assert rep.message.startswith('refused: ')
    assert 'not identifiable' in rep.message
    assert rep.identifiability.weakest in rep.message
    assert 'wider grid' in rep.message and 'parameter set home+lengths' in rep.message
    assert rep.identifiability.suggested_param_set == 'home+lengths'
    # home+lengths from the same points is identifiable and succeeds
    ok = identify(sw, param_set='home+lengths')
    assert ok.success, ok.message


def test_extended_identifiable_on_the_paper_grid():
    sw = sweep('displacement', noise=1e-5)
    info = assess(build_problem(sw, 'extended', 'displacement', NOMINAL)[0], param_set='extended')
    assert info.identifiable, info.message
    assert info.condition_number < 1e3
    assert set(info.least_observable) == set(param_sets.get('extended').free)
    assert info.predicted_std is not None


def test_structural_degeneracy_names_the_combination():
    # every reading at the same pose: the lengths cannot be told apart from the home
    sw = sweep('absolute', noise=1e-5)
    sw = dataclasses.replace(sw, dq=np.broadcast_to(sw.dq[10], sw.dq.shape))
    prob = build_problem(sw, 'home+lengths', 'absolute', NOMINAL)[0]
    info = assess(prob, param_set='home+lengths')
    assert not info.identifiable
    assert 'condition number' in info.message
    assert info.weakest in info.message
    assert info.condition_number > 1e8


def test_parameter_without_effect_is_named():
    # the zero point is the only point: all displacements vanish whatever the parameters
    sw = sweep('displacement', noise=1e-5).subset([0, 1, 2])
    sw = dataclasses.replace(sw, dq=np.zeros_like(sw.dq))
    prob = build_problem(sw, 'home', 'displacement', NOMINAL)[0]
    info = assess(prob, param_set='home')
    assert not info.identifiable
    assert 'do not depend on it' in info.message


def test_condition_number_and_direction_reported():
    sw = sweep('displacement', noise=1e-5)
    rep = identify(sw, param_set='home+lengths')
    assert rep.success
    info = rep.identifiability
    assert len(info.singular_values) == 5
    assert info.condition_number == pytest.approx(info.singular_values[0]
                                                  / info.singular_values[-1])
    v = np.array(list(info.least_observable.values()))
    assert v @ v == pytest.approx(1.0)
    assert rep.to_dict()['condition_number'] == pytest.approx(info.condition_number)


def test_raise_on_refusal():
    sw = sweep('absolute', noise=1e-5).subset([0, 27, 63])
    with pytest.raises(IdentificationError) as exc:
        identify(sw, param_set='home+lengths', raise_on_refusal=True)
    assert isinstance(exc.value, ValueError)
    assert exc.value.report is not None and not exc.value.report.success
    assert 'too few points' in str(exc.value)


def test_unknown_mode_is_a_refusal_and_bad_names_are_value_errors():
    sw = sweep('absolute')
    sw = sw.with_meta(mode=None)
    rep = identify(sw)
    assert not rep.success and 'mode unknown' in rep.message
    with pytest.raises(ValueError, match='method must be'):
        identify(sw, method='kalman')
    with pytest.raises(ValueError, match='param_set must be'):
        identify(sw, param_set='all')


def test_predicted_std_before_the_fit_uses_the_noise():
    sw = sweep('absolute', noise=1e-5, true=paper_truth(True))
    prob = build_problem(sw, 'home+lengths', 'absolute', NOMINAL)[0]
    info = assess(prob)
    assert info.std_source.startswith('the readings')
    # the Cramer-Rao figures of REFERENCE.md scale: absolute home+lengths home ~3e-4 rad
    assert 2e-4 < info.predicted_std['theta10'] < 4e-4
