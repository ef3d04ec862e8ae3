"""The registries: every parameter set and method usable end to end, from one entry each."""

import numpy as np
import pytest
from ident_helpers import paper_grid

from fivebar_calibration.cli import identify as identify_cli
from fivebar_calibration.cli import study as study_cli
from fivebar_calibration.identification import (
    DEFAULT_METHOD,
    DEFAULT_PARAM_SET,
    METHODS,
    PARAM_SETS,
    ParamSet,
    identify,
    methods,
)
from fivebar_calibration.identification import model_fit as mf
from fivebar_calibration.identification import param_sets as ps
from fivebar_calibration.identification.study import simulate_sweep
from fivebar_calibration.output import report
from fivebar_interfaces_py.contract import names
from fivebar_interfaces_py.model.kinematics import NOMINAL

#: A step off nominal for each unit of free parameter: big enough to see, small enough to stay
#: in the working mode.
STEP = {'rad': 0.02, 'm': 40e-6}
DRIVER = (names.P_HOME_POSITION, names.P_LINK_LENGTHS, names.P_LINK_LENGTHS_EXTENDED)


def _truth(pset: ParamSet):
    """A robot that differs from nominal in exactly the set's free parameters, and its values."""
    prob = mf.make_problem(np.zeros((1, 2)), np.zeros((1, 2)), mode='absolute', nominal=NOMINAL,
                           free=pset.name)
    signs = np.where(np.arange(prob.n_free) % 2, -1.0, 1.0)
    x = prob.x0 + signs * [STEP[p.unit] for p in pset.parameters]
    params, rotation = prob.params(x)
    return params, rotation, dict(zip(pset.free, x, strict=True))


def _result_dict(rep) -> dict:
    return {'param_set': rep.param_set, 'method': 'nlr', 'identified': {
        'values': rep.values(), 'ci95': {k: list(v) for k, v in rep.ci95.items()}}}


@pytest.mark.parametrize('mode', ['displacement', 'absolute'])
@pytest.mark.parametrize('name', list(PARAM_SETS))
def test_every_set_fits_maps_to_the_driver_and_displays(name, mode):
    pset = PARAM_SETS[name]
    true, rotation, want = _truth(pset)
    sw = simulate_sweep(true, paper_grid(), mode=mode, rotation=rotation)
    rep = identify(sw, param_set=name)
    assert rep.success, rep.message
    assert rep.identified_set == name
    # values: by parameter name, SI, exactly the truth (noise-free data)
    got = rep.values()
    assert list(got) == list(pset.free)
    assert np.allclose([got[n] for n in pset.free], [want[n] for n in pset.free], rtol=0,
                       atol=1e-9)
    # the driver's parameters adopt the identified model
    drv = rep.driver_parameters()
    assert tuple(drv) == DRIVER and drv == pset.driver_parameters(rep.params)
    assert np.allclose(drv[names.P_HOME_POSITION], true.home, atol=1e-9)
    assert np.allclose(drv[names.P_LINK_LENGTHS], true.link_lengths, atol=1e-9)
    ext = drv[names.P_LINK_LENGTHS_EXTENDED]
    if pset.per_link:
        assert np.allclose(ext, [true.e, true.l11, true.l12, true.l21, true.l22], atol=1e-9)
        assert np.array_equal(rep.link_lengths_extended, ext)
    else:
        assert ext == [] and rep.link_lengths_extended is None
    assert (rep.frame_rotation is not None) == pset.frees_rotation
    # display: every value shown in its unit for people, in the report and the CLI tables
    rows = {r[0]: r for r in report.parameter_rows(_result_dict(rep))[1:]}
    assert list(rows) == list(pset.free)
    for p in pset.parameters:
        assert rows[p.name][3] == p.shown == ('rad' if p.unit == 'rad' else 'mm')
        assert float(rows[p.name][1]) == pytest.approx(got[p.name] * p.scale, abs=2e-6)
        assert study_cli._value(p.name, got[p.name]) == f'{got[p.name] * p.scale:.6f}'
    text = identify_cli.human(rep, 'x.csv')
    assert all(f'  {n:9s} ' in text for n in pset.free)
    d = rep.to_dict()
    assert d['values'] == pytest.approx(got) and d['identified_set'] == name


def test_registry_is_consistent():
    assert DEFAULT_PARAM_SET == ps.DEFAULT == 'home+lengths' and ps.DEFAULT in PARAM_SETS
    assert ps.NAMES == tuple(PARAM_SETS)
    for name, s in PARAM_SETS.items():
        assert s.name == name and s.description
        assert len(set(s.free)) == len(s.free) and set(s.free) <= set(ps.PARAMETERS)
        assert mf.free_names(name) == s.free     # the fit takes its free names from here
        assert ps.named(s.free) == name
        if s.smaller:
            assert len(PARAM_SETS[s.smaller].free) < len(s.free)
        if s.larger:
            assert len(PARAM_SETS[s.larger].free) > len(s.free)
    for p in ps.PARAMETERS.values():
        assert set(p.slots) <= set(ps.FULL_NAMES) and p.unit in ('rad', 'm')
    with pytest.raises(ValueError, match='param_set must be one of home, home'):
        ps.get('all')
    assert ps.named(('theta10',)) is None


def test_methods_registry():
    assert DEFAULT_METHOD in METHODS and set(methods.RUNS) == set(METHODS)
    assert all(set(r) <= set(methods.SINGLE) for r in methods.RUNS.values())
    assert methods.ITERATIVE_SET in PARAM_SETS
    with pytest.raises(ValueError, match='method must be one of nlr, iterative, both'):
        methods.check('kalman')
    sw = simulate_sweep(_truth(PARAM_SETS['home'])[0], paper_grid(), mode='absolute')
    for m in METHODS:
        rep = identify(sw, method=m, param_set='home')
        assert rep.success and set(rep.methods) == set(methods.RUNS[m]), (m, rep.message)
        assert rep.preferred == methods.RUNS[m][0]


def test_a_new_set_is_one_entry(monkeypatch):
    # what adding a set takes: one ParamSet in PARAM_SETS; identify, the report and the driver
    # mapping follow with no other change
    new = ParamSet('home+e', ('theta10', 'theta20', 'e'), 'home and the motor half distance',
                   smaller='home', larger='extended')
    monkeypatch.setitem(ps.PARAM_SETS, new.name, new)
    true, rotation, want = _truth(new)
    rep = identify(simulate_sweep(true, paper_grid(), mode='absolute'), param_set='home+e')
    assert rep.success, rep.message
    assert rep.values() == pytest.approx(want, abs=1e-9)
    assert rep.driver_parameters()[names.P_LINK_LENGTHS][0] == pytest.approx(true.e, abs=1e-9)
    rows = report.parameter_rows(_result_dict(rep))
    assert [r[0] for r in rows[1:]] == ['theta10', 'theta20', 'e'] and rows[3][3] == 'mm'


def test_refused_reports_adopt_nothing():
    sw = simulate_sweep(NOMINAL, paper_grid()[:3], mode='absolute', noise=1e-5,
                        rng=np.random.default_rng(0))
    rep = identify(sw, param_set='extended')
    assert not rep.success
    assert rep.values() == {} and rep.driver_parameters() == {} and rep.identified_set is None
