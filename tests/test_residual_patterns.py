"""The residual-pattern analysis (identification.residual_patterns) and the chi-square verdict
it refines: each pattern found on synthetic readings built from a hand-made cause, nothing found
on pure noise, and the verdict's suggestion on a paper_realistic-like and an inside-the-model
case (issue 11, "the model-adequacy test earns its keep")."""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
from ident_helpers import FOUR_LINKS, paper_grid, paper_truth, simulate_sweep

from fivebar_calibration.cli import identify as identify_cli
from fivebar_calibration.identification import identify
from fivebar_calibration.identification.analysis import residual_patterns as rp
from fivebar_calibration.run import record as run_record
from fivebar_calibration.sweep.plan import serpentine
from fivebar_interfaces_py.model import kinematics as kin

TRUE = paper_truth(True)
#: 8 x 8 grid +-25 mm in boustrophedon order, as the calibration node sweeps it.
GRID = serpentine(paper_grid(), 8)
NOISE = 1e-6            # m per sample
SAMPLES = 50


def noisy(seed: int, true=TRUE, **kw):
    return simulate_sweep(true, GRID, mode='displacement', noise=NOISE, n_samples=SAMPLES,
                          rng=np.random.default_rng(seed), **kw)


def joint_field(sw, dq_error: np.ndarray) -> np.ndarray:
    """The reading change (N, 2) m when each joint stands dq_error (N, 2) rad off (the zero
    point, at home, has none): J(q) dq_error, hand-derived from the true robot."""
    q = TRUE.home + sw.dq
    return np.einsum('nij,nj->ni', kin.jacobian(q, TRUE), dq_error)


def analysed(sw, param_set='home+lengths'):
    rep = identify(sw, param_set=param_set)
    assert rep.success, rep.message
    return rep, rp.for_sweep(sw, rep.params, param_set, rotation=rep.frame_rotation or 0.0)


def first(an: rp.Analysis) -> rp.Cause:
    assert an.available, an.message
    assert an.detected, an.message
    return an.detected[0]


def cause_of(sw, name: str, remedy: str, rel: float = 0.2, **estimates) -> rp.Cause:
    """The first cause the analysis of a home+lengths fit names: ``name``, with ``remedy``
    and the estimates given (within ``rel``)."""
    c = first(analysed(sw)[1])
    assert c.name == name and c.remedy == remedy
    assert {k: c.estimates[k] for k in estimates} == pytest.approx(estimates, rel=rel)
    return c


def test_motion_directions_follow_the_last_move_of_each_joint():
    dq = np.array([[0.1, 0.0], [0.2, 0.0], [0.2, -0.1], [0.1, -0.1]])
    d = rp.motion_directions(dq, np.zeros(2))
    assert d.tolist() == [[1, 0], [1, 0], [1, -1], [-1, -1]]


def test_backlash_is_direction_dependent():
    sw = noisy(1)
    b = 2.909e-4   # rad, paper_realistic's: the link lags b/2 behind the side it came from
    sw = dataclasses.replace(
        sw, meas=sw.meas + (joint_field(sw, -0.5 * b * rp.motion_directions(sw.dq, sw.zero_dq))))
    c = cause_of(sw, rp.DIRECTION, 'unidirectional_approach', b1=b, b2=b)
    assert c.share > 0.9 and [x.name for x in analysed(sw)[1].detected] == [rp.DIRECTION]


def test_pin_clearance_is_direction_dependent():
    sw = noisy(2)
    clear = 5e-6   # m: C trails by c along the direction it last moved in
    move = np.diff(np.vstack([kin.home_point(kin.NOMINAL), sw.targets]), axis=0)
    sw = dataclasses.replace(
        sw, meas=sw.meas + (-clear * move / np.linalg.norm(move, axis=1, keepdims=True)))
    # part of the pin's field looks like a home / length change: the estimate is low
    cause_of(sw, rp.DIRECTION, 'unidirectional_approach', rel=0.3, c=clear)


def test_encoder_eccentricity_is_once_per_revolution():
    sw = noisy(3)
    e, phase = 3e-4, np.array([0.7, 2.1])   # rad: reading = angle + e sin(angle + phase)
    q = TRUE.home + sw.dq
    sw = dataclasses.replace(
        sw, meas=sw.meas + (joint_field(sw, -e * (np.sin(q + phase) - np.sin(TRUE.home + phase)))))
    cause_of(sw, rp.REVOLUTION, 'encoder', e1=e, e2=e)


def test_sensor_drift_grows_with_the_order_of_measurement():
    sw = noisy(4)
    rate = 2e-7   # m per point measured, both beams: 13 um over the sweep
    sw = dataclasses.replace(
        sw, meas=sw.meas + (rate * np.arange(sw.n_points)[:, None]))
    cause_of(sw, rp.TIME, 'drift_removal', drift_x=rate, drift_y=rate)


def test_a_scale_error_of_one_beam_grows_with_the_distance_from_the_zero():
    sw = noisy(5)
    meas = sw.meas.copy()
    meas[:, 0] *= 1.0 - 2e-4   # beam x reads 200 ppm short (5 um at 25 mm)
    sw = dataclasses.replace(sw, meas=meas)
    c = cause_of(sw, rp.SCALE, 'beam_alignment')
    # a common scale is a length scale the fit absorbs: what shows is the difference
    assert c.estimates['scale_x'] - c.estimates['scale_y'] == pytest.approx(-2e-4, rel=0.2)


def test_asymmetric_links_and_a_rotated_frame_are_what_extended_frees():
    sw = simulate_sweep(FOUR_LINKS, GRID, mode='displacement', noise=NOISE, n_samples=SAMPLES,
                        rotation=2e-4, rng=np.random.default_rng(6))
    cause_of(sw, rp.LARGER, 'param_set', rel=0.3, rotation=2e-4)
    _, ext = analysed(sw, 'extended')   # nothing is left for a pattern once extended is fitted
    assert ext.available and not ext.detected


@pytest.mark.parametrize('mode', ['displacement', 'absolute'])
def test_pure_noise_names_no_cause(mode):
    alarms = []
    for seed in range(20):
        sw = simulate_sweep(TRUE, GRID, mode=mode, noise=NOISE, n_samples=SAMPLES,
                            rng=np.random.default_rng(100 + seed))
        _, an = analysed(sw)
        assert an.available, an.message
        alarms += [(seed, c.name) for c in an.detected]
    # each test fires with probability ALPHA (1e-3) on noise: 20 seeds x 5 patterns
    assert len(alarms) <= 1, alarms


def test_too_few_points_leave_the_analysis_unavailable():
    sw = noisy(7).subset(np.arange(10))
    _, an = analysed(sw)
    assert not an.available and 'too few degrees of freedom' in an.message


# -- the chi-square verdict -----------------------------------------------------------------------

def paper_realistic_like(seed: int):
    """Backlash 1 arc-min and 5 um pin play on the paper's robot, 1 um noise."""
    sw = noisy(seed)
    sw = dataclasses.replace(
        sw, meas=sw.meas + joint_field(
            sw, -0.5 * 2.909e-4 * rp.motion_directions(sw.dq, sw.zero_dq)))
    move = np.diff(np.vstack([kin.home_point(kin.NOMINAL), sw.targets]), axis=0)
    sw = dataclasses.replace(
        sw, meas=sw.meas + (-5e-6 * move / np.linalg.norm(move, axis=1, keepdims=True)))
    return sw


def test_the_verdict_flags_backlash_and_does_not_suggest_a_larger_set():
    rep = identify(paper_realistic_like(8), param_set='home+lengths')
    ad = rep.adequacy
    assert not ad.adequate and ad.p_value < 1e-3 and ad.reduced > 100
    assert ad.suggested_param_set is None   # more lengths do not model backlash
    assert [c['name'] for c in ad.causes] == [rp.DIRECTION]
    assert 'direction-dependent' in ad.text and 'param_set' not in ad.text
    assert rep.to_dict()['adequacy']['causes'][0]['remedy'] == 'unidirectional_approach'
    node = run_record.adequacy_warning(rep)
    assert node.startswith('model inadequate') and '-p approach:=unidirectional' in node
    assert 'param_set:=' not in node
    cli = identify_cli.advice(rep)
    assert len(cli) == 1 and 'approach:=unidirectional' in cli[0] and '--params' not in cli[0]


def test_the_verdict_still_suggests_extended_for_what_extended_frees():
    sw = simulate_sweep(FOUR_LINKS, GRID, mode='displacement', noise=NOISE, n_samples=SAMPLES,
                        rotation=2e-4, rng=np.random.default_rng(9))
    rep = identify(sw, param_set='home+lengths')
    assert not rep.adequacy.adequate and rep.adequacy.suggested_param_set == 'extended'
    assert run_record.adequacy_warning(rep).endswith('try -p param_set:=extended')


def test_the_verdict_inside_the_model_is_adequate():
    verdicts = [identify(noisy(200 + seed), param_set='home+lengths').adequacy
                for seed in range(10)]
    inadequate = [v.text for v in verdicts if not v.adequate]
    assert len(inadequate) <= 1, inadequate   # alpha 1e-3: one in a thousand
    assert all(v.causes == [] and v.suggested_param_set is None for v in verdicts if v.adequate)
    reduced = np.median([v.reduced for v in verdicts])
    assert 0.7 < reduced < 1.3


def test_a_verdict_without_an_analysis_keeps_the_larger_set_one_that_found_nothing_does_not():
    from fivebar_calibration.identification.analysis import statistics as st
    test = st.chi2_test(np.full(100, 5.0), 5)
    ad = st.Adequacy.from_test(test, 'extended', None)
    assert not ad.adequate and ad.suggested_param_set == 'extended' and ad.causes == []
    # the analysis tested the larger set and it explained nothing: no guess
    ad = st.Adequacy.from_test(test, 'extended', SimpleNamespace(detected=[], available=True))
    assert ad.suggested_param_set is None and 'the cause is unknown' in ad.text
    ad = st.Adequacy.from_test(test, 'extended', rp.Analysis(False, message='too few points'))
    assert ad.suggested_param_set is None and 'cannot be told: too few points' in ad.text
