"""The diagnosis of an inadequate fit names what the data support, with its evidence, or says
it cannot tell: the larger parameter set the nested F tests pick (with the values it would
find), a single reading gone wrong (an outlier test on the studentized residuals), a sweep
read in the wrong measurement mode; each on seeded synthetic readings of a known truth, and as
the identify command and the calibration node phrase it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from fake_rig import PAPER_EXPERIMENT, FakeRig
from ident_helpers import paper_grid, run_main, simulate_sweep

from fivebar_calibration import settings as cfg
from fivebar_calibration.cli import identify as identify_cli
from fivebar_calibration.formats.sweep_csv import write_sweep
from fivebar_calibration.identification import identify
from fivebar_calibration.identification.analysis import residual_patterns as rp
from fivebar_calibration.output import persist
from fivebar_calibration.run import record as run_record
from fivebar_calibration.run.procedure import Procedure
from fivebar_calibration.run.progress import Run
from fivebar_calibration.states import DONE
from fivebar_calibration.sweep.plan import serpentine
from fivebar_interfaces_py.model import kinematics as kin

#: 7 x 7 grid +-25 mm in the node's boustrophedon order, 10 um per sample, 10 samples a point:
#: the default run's conditions.
GRID = serpentine(paper_grid(7), 7)
NOISE, SAMPLES = 1e-5, 10
#: config/sim_profiles/extended_errors.yaml: four links of their own and a rotated frame.
EXTENDED_ERRORS = kin.FiveBarParams(0.6981317007977318, 2.443460952792061, 0.02497, 0.07005,
                                    0.06996, 0.09995, 0.10004)
ROTATION = 2e-4


def readings(true, seed: int, mode: str = 'displacement', rotation: float = 0.0,
             noise: float = NOISE):
    return simulate_sweep(true, GRID, mode=mode, noise=noise, n_samples=SAMPLES,
                          rotation=rotation, rng=np.random.default_rng(seed))


def larger(rep) -> dict:
    causes = {c['name']: c for c in rep.adequacy.causes}
    assert rp.LARGER in causes, rep.adequacy.text
    return causes[rp.LARGER]


@pytest.mark.parametrize('seed', [1, 2])
def test_symmetric_length_errors_on_a_home_fit_name_home_plus_lengths_not_a_rotation(seed):
    # the paper's experiment: its lengths off the nominal ones, both legs alike, no rotation
    rep = identify(readings(PAPER_EXPERIMENT, seed), param_set='home')
    ad = rep.adequacy
    assert not ad.adequate and ad.suggested_param_set == 'home+lengths'
    c = larger(rep)
    assert c['param_set'] == 'home+lengths' and 'home+lengths' in c['cause']
    assert 'rotat' not in ad.text and 'asymmetric' not in ad.text
    # the nested tests: home+lengths explains it, extended adds nothing significant
    steps = {s['param_set']: s for s in c['steps']}
    assert steps['home+lengths']['significant'] and steps['home+lengths']['p_value'] < 1e-10
    assert not steps['extended']['significant']
    # the values home+lengths would find: the truth within 4 standard deviations
    assert set(c['estimates']) == {'e', 'l1', 'l2'}
    for name, truth in zip(('e', 'l1', 'l2'), PAPER_EXPERIMENT.link_lengths, strict=True):
        assert abs(c['estimates'][name] - truth) < 4 * c['uncertainty'][name], name
    assert rep.to_dict()['adequacy']['causes'][0]['param_set'] == 'home+lengths'
    assert identify_cli.advice(rep)[0].endswith('try --params home+lengths')


@pytest.mark.parametrize('noise', [NOISE, NOISE / 10])
def test_the_rotation_printed_is_what_the_extended_fit_finds_with_its_uncertainty(noise):
    sw = readings(EXTENDED_ERRORS, 3, rotation=ROTATION, noise=noise)
    rep = identify(sw, param_set='home+lengths')
    c = larger(rep)
    assert c['param_set'] == 'extended' and rep.adequacy.suggested_param_set == 'extended'
    est, sd = c['estimates']['rotation'], c['uncertainty']['rotation']
    fitted = identify(sw, param_set='extended').frame_rotation
    # one Gauss-Newton step of the extended model from the fit: the extended fit's value, and
    # the truth within its uncertainty (at 10 um a sample the rotation is barely determined
    # by 49 points: the uncertainty printed says so)
    assert abs(est - fitted) < 0.1 * sd, (est, fitted, sd)
    assert abs(est - ROTATION) < 4 * sd
    if noise < NOISE:
        assert sd < 0.3 * ROTATION
    assert f'rotation {est:.2g}'[:12] in rep.adequacy.text and ' ± ' in rep.adequacy.text
    # the per-link lengths too: l11 - l12 as the truth has it
    assert c['estimates']['l11'] - c['estimates']['l12'] == pytest.approx(
        EXTENDED_ERRORS.l11 - EXTENDED_ERRORS.l12, abs=4 * np.hypot(c['uncertainty']['l11'],
                                                                    c['uncertainty']['l12']))


def test_a_home_fit_of_asymmetric_links_and_a_rotated_frame_names_extended():
    rep = identify(readings(EXTENDED_ERRORS, 4, rotation=ROTATION), param_set='home')
    c = larger(rep)
    assert [s['significant'] for s in c['steps']] == [True, True]
    assert c['param_set'] == 'extended' and rep.adequacy.suggested_param_set == 'extended'


@pytest.mark.parametrize('shift', [1e-3, 1e-4])
def test_one_point_shifted_is_named_as_an_outlier_not_a_larger_set(shift):
    sw = readings(PAPER_EXPERIMENT, 5)
    row = 20
    meas = sw.meas.copy()
    meas[row] += [shift * 0.6, -shift * 0.8]
    sw = dataclasses.replace(sw, meas=meas)
    rep = identify(sw, param_set='home+lengths')
    ad = rep.adequacy
    assert not ad.adequate and ad.suggested_param_set is None
    assert [c['name'] for c in ad.causes] == [rp.OUTLIER], ad.text
    c = ad.causes[0]
    assert c['points'] == [int(sw.index[row])] and c['share'] > 0.8
    assert c['estimates'][f'point {sw.index[row]}'] == pytest.approx(shift, rel=0.05)
    cli = identify_cli.advice(rep)
    assert len(cli) == 1 and '--robust' in cli[0] and '--params' not in cli[0]
    node = run_record.adequacy_warning(rep)
    assert '-p robust:=true' in node and 'param_set:=' not in node
    # the robust fit it suggests finds what a fit without the point finds
    robust = identify(sw, param_set='home+lengths', robust=True).link_lengths
    without = identify(sw.subset(np.flatnonzero(np.arange(sw.n_points) != row)),
                       param_set='home+lengths')
    sd = np.array([without.methods['nlr'].std[n] for n in ('e', 'l1', 'l2')])
    assert np.all(np.abs(robust - without.link_lengths) < 2 * sd)


def test_two_points_off_are_both_named():
    sw = readings(PAPER_EXPERIMENT, 6)
    meas = sw.meas.copy()
    meas[7] += [3e-4, 0.0]
    meas[33] += [0.0, -2e-4]
    sw = dataclasses.replace(sw, meas=meas)
    ad = identify(sw, param_set='home+lengths').adequacy
    assert [c['name'] for c in ad.causes] == [rp.OUTLIER]
    assert sorted(ad.causes[0]['points']) == [7, 33]


def test_noise_larger_than_stated_is_no_pattern_and_no_set_is_suggested_on_a_guess():
    # the readings scatter three times what their std column says: the chi-square test
    # rejects, no pattern explains it, so the cause is unknown
    sw = readings(PAPER_EXPERIMENT, 7, noise=3 * NOISE)
    sw = dataclasses.replace(sw, std=sw.std / 3.0)
    rep = identify(sw, param_set='home+lengths')
    ad = rep.adequacy
    assert not ad.adequate and ad.causes == [] and ad.suggested_param_set is None
    assert 'the cause is unknown' in ad.text
    assert not any('--params' in line for line in identify_cli.advice(rep))


@pytest.mark.parametrize('measured, declared', [('displacement', 'absolute'),
                                                ('absolute', 'displacement')])
def test_a_sweep_in_the_wrong_mode_says_so_and_suggests_no_parameter_set(tmp_path, measured,
                                                                         declared):
    sw = readings(PAPER_EXPERIMENT, 8, mode=measured)
    sw = sw.with_meta(mode=declared)   # the file's "# mode:" line is wrong
    rep = identify(sw)
    assert rep.suggested_mode == measured and rep.to_dict()['suggested_mode'] == measured
    assert not rep.success and 'the readings look like' in rep.message
    assert rep.adequacy is None or rep.adequacy.suggested_param_set is None
    path = tmp_path / 'wrong_mode.csv'
    write_sweep(path, sw)
    p = run_main(identify_cli.main, '--input', str(path))
    assert p.returncode == 1
    assert f'try --mode {measured}' in p.stderr and '--params' not in p.stderr
    # with the mode it suggests, the same file calibrates
    ok = run_main(identify_cli.main, '--input', str(path), '--mode', measured)
    assert ok.returncode == 0 and 'look like' not in ok.stdout + ok.stderr


def test_the_right_mode_is_never_called_wrong():
    for mode in ('displacement', 'absolute'):
        for true in (PAPER_EXPERIMENT, EXTENDED_ERRORS):
            rep = identify(readings(true, 9, mode=mode), param_set='home+lengths')
            assert rep.suggested_mode is None, rep.warnings


def test_the_node_names_home_plus_lengths_for_a_home_fit_on_the_paper_experiment(tmp_path):
    rig = FakeRig(sigma=NOISE)
    s = cfg.Settings(grid_size=6, samples_per_point=10, verify_points=4,
                     output_dir=str(tmp_path), plots=False, settle_time=0.0, param_set='home')
    run = Run(s, persist.utc_stamp(), persist.iso_now())
    Procedure(rig, run, node='/fivebar_calibration').run_all()
    result = run.outcome
    assert result['state'] == DONE, result['message']
    warn = [w for w in result['warnings'] if w.startswith('model inadequate')]
    assert len(warn) == 1 and warn[0].endswith('try -p param_set:=home+lengths')
    assert 'what parameter set home+lengths frees' in warn[0] and 'rotation' not in warn[0]
