"""The Monte Carlo study: a small run of the core and of the CLI."""

import json

import numpy as np
from ident_helpers import run_main

from fivebar_calibration.cli import study as study_cli
from fivebar_calibration.identification.study import CASES, run_study, simulate_sweep


def test_small_study_noise_free_and_noisy():
    res = run_study(trials=3, cases=('0', '0.01'), param_sets=('home', 'home+lengths'))
    rows = {(r.case, r.mode, r.method, r.param_set, r.name): r for r in res.rows}
    assert len(rows) == len(res.rows) == 2 * 2 * (2 + 2 + 5)
    for (case, mode, method, ps, _), r in rows.items():
        assert r.n_ok == 3, (case, mode, method, ps, res.failures)
        if case == '0':
            assert r.max_abs_error < 1e-9 and r.ratio is None
        else:
            assert r.crb > 0 and r.ratio is not None and 0 <= r.coverage <= 1
    # CRB from the same Jacobian reproduces REFERENCE.md: home, sigma 0.01 mm
    assert np.isclose(rows[('0.01', 'absolute', 'nlr', 'home', 'theta10')].crb, 1.83e-5,
                      rtol=0.01)
    assert np.isclose(rows[('0.01', 'displacement', 'nlr', 'home', 'theta10')].crb, 1.07e-4,
                      rtol=0.01)
    hl = {n: rows[('0.01', 'displacement', 'nlr', 'home+lengths', n)].crb
          for n in ('theta10', 'e', 'l1', 'l2')}
    assert np.isclose(hl['theta10'], 2.61e-4, rtol=0.01)
    assert np.allclose([hl['e'], hl['l1'], hl['l2']], [0.036e-3, 0.0048e-3, 0.039e-3],
                       rtol=0.02)
    json.dumps(res.to_dict(), allow_nan=False)


def test_deterministic_for_a_seed():
    a = run_study(trials=2, cases=('0.01+dL',), modes=('absolute',), seed=5)
    b = run_study(trials=2, cases=('0.01+dL',), modes=('absolute',), seed=5)
    assert [r.mean for r in a.rows] == [r.mean for r in b.rows]


def test_simulated_std_column():
    from fivebar_interfaces_py.model import kinematics as kin
    sw = simulate_sweep(kin.NOMINAL, kin.grid(3, 0.01), mode='absolute', noise=1e-5,
                        n_samples=50, rng=np.random.default_rng(0))
    assert np.all(sw.n_samples == 50)
    assert 0.5e-5 < np.mean(sw.std) < 1.5e-5
    assert np.allclose(sw.reading_sigma(), np.maximum(sw.std, 0) / np.sqrt(50))


def test_cli_json_and_errors():
    p = run_main(study_cli.main, '--trials', '2', '--cases', '0.001', '--json')
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d['trials'] == 2 and len(d['rows']) == 2 * 2 * 2
    p = run_main(study_cli.main, '--trials', '1', '--cases', '0.01')
    assert p.returncode == 0 and 'RMSE/CRB' in p.stdout
    bad = run_main(study_cli.main, '--cases', 'loud')
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert 'Traceback' not in bad.stderr
    assert set(CASES) == {'0', '0.01', '0.001', '0+dL', '0.01+dL', '0.001+dL'}
