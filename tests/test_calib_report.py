"""The report for people (Table III analogue) and the plots: pure, from a result dictionary."""

import numpy as np
import pytest
from ident_helpers import paper_truth, sweep

from fivebar_calibration.identification import reading_residuals
from fivebar_calibration.output import plots, report
from fivebar_interfaces_py.model import kinematics as kin
from fivebar_interfaces_py.model import measurement

TRUE = kin.FiveBarParams.from_lengths((0.734212, 2.420469), (0.024889896, 0.069854834,
                                                             0.099864719))


def result_dict():
    return {
        'success': True, 'message': 'calibrated', 'driver': '/fivebar_driver', 'points': 49,
        'plan': 'grid 7x7 +-25 mm', 'mode': 'displacement', 'method': 'nlr',
        'param_set': 'home+lengths',
        'nominal': {'home_position': kin.NOMINAL.home.tolist(),
                    'link_lengths': kin.NOMINAL.link_lengths.tolist()},
        'identified': {'home_position': [0.734212, 2.420469],
                       'link_lengths': [0.024889896, 0.069854834, 0.099864719],
                       'values': {'theta10': 0.734212, 'theta20': 2.420469, 'e': 0.024889896,
                                  'l1': 0.069854834, 'l2': 0.099864719},
                       'ci95': {'theta10': [0.7341, 0.7343], 'e': [0.02487, 0.02491]}},
        'sweep_errors': {'before': {'mean': 0.95e-3, 'max': 1.82e-3, 'variance': 0.1664e-6,
                                    'rms': 1.0e-3},
                         'after': {'mean': 4e-6, 'max': 9e-6, 'variance': 4e-12, 'rms': 5e-6}},
        'verification': {'points': 9, 'before': {'mean': 1e-3, 'max': 1.5e-3},
                         'after': {'mean': 5e-6, 'max': 8e-6}, 'noise_floor': 4.2e-6,
                         'ratio_to_floor': 1.19},
        'adopted': True, 'files': {'calibration_yaml': '/x/calibration.yaml'},
        'provenance': {'date': '2025-01-01T00:00:00+00:00', 'git_commit': 'abc',
                       'config_hash': '0123', 'noise_sigma_estimate': [1e-5, 1e-5]},
    }


def test_error_stats_match_table_three_conventions():
    s = report.error_stats([1.0, 2.0, 3.0])
    assert s == {'mean': 2.0, 'max': 3.0, 'variance': 1.0, 'rms': pytest.approx(2.160247),
                 'n': 3}
    assert report.error_stats([2.0])['variance'] == 0.0
    assert np.isnan(report.error_stats([])['mean'])


def test_table_text_shows_mm_and_the_intervals():
    text = report.table_text(result_dict())
    assert 'Table III analogue' in text
    assert '0.9500' in text and '1.8200' in text and '0.166400' in text   # mm, mm^2
    assert '0.0040' in text                                            # after mean, mm
    assert '24.889896' in text and '[24.870000, 24.910000]' in text     # e in mm with CI
    assert '[0.734100, 0.734300]' in text
    assert 'after / floor = 1.19' in text and '4.20 µm' in text
    assert 'FAILED' not in text
    failed = dict(result_dict(), success=False, message='driver refused homing: moving')
    assert 'FAILED: driver refused homing: moving' in report.table_text(failed)


def test_markdown_carries_provenance_and_plots():
    md = report.markdown(result_dict(), {'Error maps': 'error_map.png'})
    assert '- git_commit: abc' in md and '- config_hash: 0123' in md
    assert '10.000, 10.000 µm per axis' in md
    assert '![Error maps](error_map.png)' in md
    assert '| before (nominal) |' in md


def test_prediction_errors_vanish_for_the_true_model_and_not_for_nominal():
    rng = np.random.default_rng(0)
    dq = rng.uniform(-0.1, 0.1, (20, 2))
    for mode in measurement.MODES:
        meas = report.predicted_readings(dq, TRUE, mode)
        assert np.allclose(report.prediction_errors(dq, meas, TRUE, mode), 0.0, atol=1e-15)
        assert np.linalg.norm(report.prediction_errors(dq, meas, kin.NOMINAL, mode),
                              axis=1).mean() > 1e-4
    zero = kin.home_point(TRUE)
    c = kin.forward(TRUE.home + dq, TRUE).values
    m = measurement.to_measurement_frame(c, 'displacement', zero, 0.01)
    assert np.allclose(report.measured_positions(m, 'displacement', zero, 0.01), c, atol=1e-15)


@pytest.mark.parametrize('mode', measurement.MODES)
def test_prediction_errors_and_reading_residuals_are_opposite_quantities(mode):
    # believed - measured (report) against measured - model (identification): one sign each
    sw = sweep(mode, noise=1e-5, true=paper_truth(True), zero_dq=(0.01, -0.02))
    err = report.prediction_errors(sw.dq, sw.meas, kin.NOMINAL, mode, sw.zero_dq, 2e-4)
    res = reading_residuals(sw, kin.NOMINAL, 2e-4)
    assert np.abs(err).max() > 1e-4 and np.array_equal(err, -res)


def test_parameter_rows_show_each_parameter_in_its_registry_unit():
    res = result_dict()
    res['identified']['values'].update(rotation=3e-4, l11=0.07001)
    rows = {r[0]: r for r in report.parameter_rows(res)[1:]}
    assert rows['theta10'][1:] == ['0.734212', '[0.734100, 0.734300]', 'rad']
    assert rows['e'][1:] == ['24.889896', '[24.870000, 24.910000]', 'mm']
    assert rows['rotation'][1:] == ['0.000300', '-', 'rad']
    assert rows['l11'][1] == '70.010000' and rows['l11'][3] == 'mm'


def test_plots_write_pngs(tmp_path):
    pts = kin.grid(4, 0.02)
    before = np.linspace(0, 1e-3, 16)
    vec = np.column_stack([before, -before])
    for path in (plots.error_maps(tmp_path / 'map.png', pts, before, before / 100),
                 plots.error_maps(tmp_path / 'scatter.png', pts[:5], before[:5], before[:5]),
                 plots.convergence(tmp_path / 'conv.png', [1e-3, 1e-4, 1e-5], 5e-7),
                 plots.residual_vectors(tmp_path / 'res.png', pts, vec, vec / 50)):
        assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert not list(tmp_path.glob('.*'))


def test_method_both_gives_a_row_per_method_and_marks_the_adopted_one():
    res = result_dict()
    res['method'] = 'both'
    res['identification'] = {'preferred_method': 'nlr', 'methods': {
        'nlr': {'free_parameters': ['theta10', 'theta20', 'e', 'l1', 'l2'],
                'home_position': [0.734212, 2.420469],
                'after': {'mean': 4e-6, 'max': 9e-6, 'variance': 4e-12, 'rms': 5e-6}},
        'iterative': {'free_parameters': ['theta10', 'theta20'],
                      'home_position': [0.7349, 2.4197],
                      'after': {'mean': 55e-6, 'max': 104e-6, 'variance': 8e-10,
                                'rms': 62e-6}}}}
    rows = report.table_rows(res)
    labels = [r[0] for r in rows[1:]]
    assert labels == ['before (nominal)', 'after (nlr, home+lengths, adopted)',
                      'after (iterative, home)']
    assert rows[3][2] == '0.0550' and rows[3][1] == '0.734900, 2.419700'
