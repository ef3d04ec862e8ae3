"""Sweep practice against unmodelled errors (issue 11), in-process against the fake rig:
unidirectional approach (every arrival from one side), bidirectional reversal error, repeated
passes with the drift of a reference point removed, and the defaults leaving a sweep as it was.

``PracticeRig`` wraps tests/fake_rig.py's ``FakeRig`` with the two errors the practice is for:
joint backlash (the output lags the command by b/2 on the side the joint last moved from; the
homing leaves it on the negative side) and a sensor drift linear in the sensor's own clock,
which advances by a move's duration at every move.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from fake_rig import PAPER_EXPERIMENT, STEP, FakeRig
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from fivebar_calibration import settings as cfg
from fivebar_calibration.cli import identify as identify_cli
from fivebar_calibration.formats import bag_read
from fivebar_calibration.formats.bag_write import BagRecorder
from fivebar_calibration.formats.sweep_csv import read_sweep
from fivebar_calibration.identification import facade
from fivebar_calibration.output import persist
from fivebar_calibration.run.procedure import Procedure
from fivebar_calibration.run.progress import Run
from fivebar_calibration.states import DONE, FAILED
from fivebar_calibration.sweep import plan as sp
from fivebar_calibration.sweep.record import COLUMNS, PRACTICE_COLUMNS
from fivebar_interfaces_py.contract import names
from fivebar_interfaces_py.model import kinematics


class PracticeRig(FakeRig):
    """A FakeRig with backlash b (rad per joint), a sensor drift (m/s of the sensor clock) and
    a log of the joints commanded and of the side each joint last moved from at every
    sample."""

    def __init__(self, backlash=(0.0, 0.0), drift=(0.0, 0.0), move_time: float = 1.0,
                 **kw) -> None:
        super().__init__(**kw)
        self.backlash = np.asarray(backlash, dtype=float)
        self.drift = np.asarray(drift, dtype=float)
        self.move_time = move_time
        self.side = -np.ones(2)
        self.commands: list[tuple[str, np.ndarray]] = []
        self.sides: list[np.ndarray] = []
        self.clocks: list[int] = []   # the sensor clock (ns) at the zero and at each sample

    def home(self) -> str:
        answer = super().home()
        self.side = -np.ones(2)
        return answer

    def move(self, joints, pose, expected, tol, deadline, label) -> np.ndarray:
        before = self.dq.copy()
        q = super().move(joints, pose, expected, tol, deadline, label)
        step = self.dq - before
        self.side = np.where(step != 0.0, np.sign(step), self.side)
        self.commands.append((label, q.copy()))
        self.clock_ns += int(self.move_time * 1e9)
        return q

    def output_angles(self) -> np.ndarray:
        home = self.true_home() if hasattr(self, 'true_home') else self.truth.home
        return home + self.dq - 0.5 * self.backlash * self.side

    def true_point(self) -> np.ndarray:
        p = kinematics.forward(self.output_angles(), self.truth).values
        return p + self.drift * (self.clock_ns * 1e-9)

    def zero(self):
        self.clocks.append(self.clock_ns)
        return super().zero()

    def sample(self, spec, deadline, label):
        self.sides.append(self.side.copy())
        self.clocks.append(self.clock_ns)
        return super().sample(spec, deadline, label)


def settings(tmp_path, **kw) -> cfg.Settings:
    base = dict(grid_size=4, samples_per_point=10, verify_points=4, output_dir=str(tmp_path),
                plots=False, settle_time=0.0)
    base.update(kw)
    return cfg.Settings(**base)


def calibrate(rig: FakeRig, s: cfg.Settings):
    run = Run(s, persist.utc_stamp(), persist.iso_now())
    measured: list[str] = []

    def progress(r, state, message, throttle):
        if '(measurement' in message:
            measured.append(message)
    Procedure(rig, run, node='/fivebar_calibration', progress=progress).run_all()
    return run, run.outcome, measured


def csv_of(run: Run):
    return run.run_dir / persist.SWEEP_FILE


# -- defaults ---------------------------------------------------------------------------------
def test_the_default_practice_is_the_plan_itself():
    plan = sp.make_plan(sp.PlanSpec(grid_size=3))
    home = kinematics.NOMINAL.home
    visits = sp.schedule(plan, home, cfg.Settings().practice())
    assert not cfg.Settings().practice().active
    assert [v.index for v in visits] == list(range(plan.size))
    assert all(v.pre is None and v.direction == 0 and not v.reference for v in visits)
    assert np.array_equal(np.vstack([v.joints for v in visits]), plan.joint_targets(home))


def test_a_default_run_writes_the_old_columns_and_measures_each_point_once(tmp_path):
    rig = PracticeRig()
    run, result, measured = calibrate(rig, settings(tmp_path))
    assert result['state'] == DONE, result['message']
    header = [ln for ln in csv_of(run).read_text().splitlines() if not ln.startswith('#')][0]
    assert tuple(header.split(',')) == COLUMNS
    assert 'sweep_practice' not in result
    assert not any('pre-travel' in label for label, _ in rig.commands)
    assert run.point == run.total == 16 + 2 * 4 == len(measured)


def test_the_practice_parameters_are_refused_with_one_line():
    assert 'one of direct' in cfg.check(names.P_CAL_APPROACH, 'sideways')
    assert cfg.check(names.P_CAL_PRE_TRAVEL, 0.0).startswith('pre_travel must be in')
    assert '+1 or -1' in cfg.check(names.P_CAL_APPROACH_DIRECTION, [1.0, 0.5])
    assert 'needs 2 values' in cfg.check(names.P_CAL_APPROACH_DIRECTION, [1.0])
    assert cfg.check(names.P_CAL_PASSES, 0).startswith('passes must be in [1, 100]')
    assert '0 or 2 values' in cfg.check(names.P_CAL_DRIFT_REFERENCE, [0.1])
    assert cfg.check(names.P_CAL_APPROACH_DIRECTION, [-1, 1]) is None


# -- unidirectional approach -------------------------------------------------------------------
def test_unidirectional_approach_makes_every_arrival_come_from_one_side(tmp_path):
    direction = np.array([1.0, -1.0])
    pre = 0.01
    rig = PracticeRig(backlash=(2e-4, 2e-4))
    run, result, measured = calibrate(rig, settings(
        tmp_path, approach='unidirectional', approach_direction=tuple(direction),
        pre_travel=pre))
    assert result['state'] == DONE, result['message']
    # every measured command follows its pre-travel move to target - pre * direction
    finals = [i for i, (label, _) in enumerate(rig.commands) if 'pre-travel' not in label]
    assert len(finals) == 1 + 16 + 2 * 4   # home before zeroing, the sweep, held-out twice
    for i in finals:
        label, q = rig.commands[i]
        prev_label, prev_q = rig.commands[i - 1]
        assert prev_label.startswith(label) and prev_label.endswith('(pre-travel)'), prev_label
        assert np.allclose(prev_q, q - pre * direction, atol=STEP)
    # so at every reading (the zero check included) each joint last moved along its direction
    assert len(rig.sides) == 1 + 16 + 8
    assert all(np.array_equal(side, direction) for side in rig.sides)
    assert run.point == run.total == len(measured)
    assert result['timing']['budget_per_point'] > 0


def test_a_pre_travel_outside_the_joint_limits_is_refused_before_motion(tmp_path):
    plan = sp.make_plan(sp.PlanSpec(grid_size=4))
    highest = float(plan.joint_targets(kinematics.NOMINAL.home)[:, 0].max())

    class Tight(PracticeRig):   # every point inside the limits, a pre-travel of 0.05 not
        def describe_robot(self, waits):
            info = super().describe_robot(waits)
            info.upper = [highest + 0.02, 3.6416]
            return info
    rig = Tight()
    _, result, _ = calibrate(rig, settings(tmp_path, approach='unidirectional',
                                           approach_direction=(-1.0, 1.0), pre_travel=0.05))
    assert result['state'] == FAILED and 'pre-travel position' in result['message']
    assert 'home' not in rig.log and not rig.commands


# -- bidirectional: the reversal error -----------------------------------------------------------
@pytest.mark.parametrize('b', [0.0, 1e-3])
def test_bidirectional_reports_the_reversal_error_of_the_backlash(tmp_path, b):
    direction = np.array([1.0, 1.0])
    rig = PracticeRig(backlash=(b, b), sigma=1e-7)
    run, result, measured = calibrate(rig, settings(tmp_path, approach='bidirectional',
                                                    approach_direction=tuple(direction)))
    assert result['state'] == DONE, result['message']
    rev = result['sweep_practice']['reversal']
    assert rev['points'] == list(range(16))
    # hand-derived: arriving along +d the output sits at q - b/2 d, against it at q + b/2 d,
    # so the two readings differ by J(q) (b d) to first order (J: dC/dq at the true angles)
    sweep = read_sweep(csv_of(run))
    q_true = PAPER_EXPERIMENT.home + sweep.dq
    jac = kinematics.jacobian(q_true, PAPER_EXPERIMENT)
    expected = np.linalg.norm(jac @ (b * direction), axis=1)
    noise = 4 * 1e-7 / np.sqrt(10)
    assert np.allclose(rev['errors'], expected, rtol=0.01, atol=noise)
    assert rev['mean'] == pytest.approx(np.mean(rev['errors']))
    assert rev['max'] == pytest.approx(np.max(rev['errors']))
    if b:
        assert rev['mean'] > 50e-6   # the backlash is seen, far above the noise
    # every point measured from both sides: 2 readings each, and as many held-out arrivals
    # the fit takes the readings arriving along the direction (the side the zero was taken on)
    raw = np.array([[float(f) for f in ln.split(',')] for ln in csv_of(run).read_text()
                    .splitlines() if ln[:1].isdigit()])
    along = raw[raw[:, len(COLUMNS) + 1] == 1]
    assert sweep.n_points == 16 and raw.shape[0] == 32
    assert np.array_equal(sweep.meas, along[:, 5:7])
    assert run.point == run.total == 2 * 16 + 2 * 2 * 4
    assert len(measured) == 2 * 16 + 2 * 4   # a held-out point's progress line covers both
    assert len(result['verification']['errors_after']) == 8


# -- repeated passes, drift removed ------------------------------------------------------------
DRIFT = np.array([1.5e-6, -1.0e-6])   # m/s of the sensor clock


def drift_run(tmp_path, **kw):
    rig = PracticeRig(drift=DRIFT, sigma=1e-7)
    s = settings(tmp_path, passes=2, drift_correction=True, **kw)
    run, result, measured = calibrate(rig, s)
    assert result['state'] == DONE, result['message']
    return rig, run, result, measured


def test_a_linear_drift_is_estimated_and_its_removal_recovers_the_home(tmp_path):
    _, run, result, measured = drift_run(tmp_path)
    drift = result['sweep_practice']['drift']
    assert drift['visits'] == 3 and drift['removed']
    assert np.allclose(drift['rate'], DRIFT, rtol=0.02)
    assert drift['since'] == 'the zero'   # the home point is where the sensor was zeroed
    moved = np.subtract(drift['total'], drift['readings'][0])
    assert np.allclose(moved, DRIFT * drift['span'], rtol=0.02, atol=1e-7)
    assert np.linalg.norm(drift['total']) > 30e-6   # a drift the fit would feel
    truth = PAPER_EXPERIMENT.home
    corrected = np.asarray(result['identified']['home_position'])
    raw = facade.identify(read_sweep(csv_of(run), keep_drift=True), param_set='home+lengths',
                          mode='displacement', nominal=run.described.nominal).home_position
    err_corrected = np.max(np.abs(corrected - truth))
    err_raw = np.max(np.abs(np.asarray(raw) - truth))
    assert err_corrected < 5e-6, err_corrected
    assert err_raw > 20 * err_corrected and err_raw > 5e-5, (err_raw, err_corrected)
    assert not any(w.startswith('model inadequate') for w in result['warnings'])
    # two passes and three reference visits, each counted in the progress totals, and a
    # reference visit before and after each of the two verifications
    assert run.point == run.total == 2 * 16 + 3 + 2 * (1 + 4 + 1) == len(measured)
    lines = [ln for ln in csv_of(run).read_text().splitlines() if not ln.startswith('#')]
    assert tuple(lines[0].split(',')) == COLUMNS + PRACTICE_COLUMNS and len(lines) == 1 + 35
    assert '# passes: 2' in csv_of(run).read_text()


def test_identify_re_runs_the_fit_from_the_practice_csv(tmp_path, capsys):
    _, run, result, _ = drift_run(tmp_path, approach='unidirectional')
    assert identify_cli.main(['--input', str(csv_of(run)), '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert np.allclose(out['home_position'], result['identified']['home_position'], rtol=0,
                       atol=1e-12)
    assert out['sweep_practice']['drift']['rate'] == result['sweep_practice']['drift']['rate']
    assert identify_cli.main(['--input', str(csv_of(run)), '--keep-drift']) == 0
    text = capsys.readouterr().out
    assert 'kept (--keep-drift)' in text and 'pass-to-pass spread' in text


def test_a_practice_csv_with_a_bad_direction_is_refused_with_one_line(tmp_path):
    _, run, _, _ = drift_run(tmp_path)
    path = csv_of(run)
    lines = path.read_text().splitlines()
    i = next(k for k, ln in enumerate(lines) if ln and ln[0].isdigit())
    fields = lines[i].split(',')
    fields[COLUMNS.__len__() + 1] = '2'
    lines[i] = ','.join(fields)
    path.write_text('\n'.join(lines) + '\n')
    assert identify_cli.main(['--input', str(path)]) == 2


def test_the_held_out_readings_are_drift_corrected_between_reference_visits(tmp_path):
    rig, run, result, _ = drift_run(tmp_path)
    labels = [label for label, _ in rig.commands]
    # each verification (old parameters, then the adopted ones) between two reference visits
    for phase in ('verify_before', 'verifying'):
        assert result['verification_drift'][phase]['removed']
    assert labels.count('reference visit before the held-out points') == 2
    assert labels.count('reference visit after the held-out points') == 2
    held = [i for i, label in enumerate(labels) if label.startswith('held-out point')]
    befores = [i for i, label in enumerate(labels) if label ==
               'reference visit before the held-out points']
    afters = [i for i, label in enumerate(labels) if label ==
              'reference visit after the held-out points']
    assert befores[0] < held[0] and afters[0] < held[4] and befores[1] < held[4] < afters[1]
    assert held[-1] < afters[1]
    # the reference point is visited at the same joint increments before and after adoption
    home_after = np.asarray(result['identified']['home_position'])
    q_refs = [q for label, q in rig.commands if label.startswith('reference visit') and
              not label.endswith('(pre-travel)')]
    dq = [q - run.described.home for q in q_refs[:-2]] + [q - home_after for q in q_refs[-2:]]
    assert np.allclose(dq, 0.0, atol=STEP)
    # hand-derived: the sensor drifts linearly, so the drift interpolated between the visits
    # at the last held-out reading is DRIFT times the sensor time since the zero (the samples
    # of a reading are 1 us apart: its time is its first sample's plus 5.5 us)
    t_zero, t_last = rig.clocks[0] * 1e-9, rig.clocks[-2] * 1e-9 + 5.5e-6
    removed = result['verification_drift']['verifying']['at_readings_max']
    assert removed == pytest.approx(np.linalg.norm(DRIFT) * (t_last - t_zero), rel=0.01)
    # far larger than what is left: the held-out error after calibration sits at the fit's
    # noise floor (about 1e-7 m), not at the drift since the zero
    after = result['verification']['after']
    assert removed > 30e-6 and after['max'] < 3e-6, (after, removed)


def test_a_direct_sweep_reaches_the_zero_and_its_reference_visits_from_one_side(tmp_path):
    # backlash, no drift: a reference reached straight from the last sweep point would carry
    # a backlash that changes from visit to visit (b |J d| ~ 20 um here), taken for drift
    rig = PracticeRig(backlash=(3e-4, 3e-4), sigma=1e-7)
    _, result, _ = calibrate(rig, settings(tmp_path, passes=2, drift_correction=True))
    assert result['state'] == DONE, result['message']
    labels = [label for label, _ in rig.commands]
    assert labels[:2] == ['home (pre-travel)', 'home']   # the zero, along +direction
    refs = [i for i, label in enumerate(labels) if label.startswith('reference visit') and
            not label.endswith('(pre-travel)')]
    assert len(refs) == 3 + 2 * 2 and all(labels[i - 1].endswith('(pre-travel)') for i in refs)
    sweep_points = [label for label in labels if label.startswith('point ')]
    assert not any(label.endswith('(pre-travel)') for label in sweep_points)   # still direct
    drift = result['sweep_practice']['drift']
    assert np.max(np.abs(drift['readings'])) < 1e-6, drift['readings']   # no false drift


def test_without_drift_correction_the_held_out_readings_are_as_measured(tmp_path):
    rig = PracticeRig(drift=DRIFT, sigma=1e-7)
    _, result, _ = calibrate(rig, settings(tmp_path, passes=2))
    assert result['state'] == DONE, result['message']
    assert 'verification_drift' not in result
    assert not any(label.startswith('reference visit') for label, _ in rig.commands)
    assert result['verification']['after']['mean'] > 20e-6   # the drift is left in them


# -- a practice run's bag ---------------------------------------------------------------------
def _rewrite_meta(src, dst, edit) -> None:
    """Copy the bag ``src`` to ``dst`` (rosbags), its sweep_meta record changed by ``edit``."""
    store = get_typestore(Stores.ROS2_JAZZY)
    w = Writer(dst, version=8, storage_plugin=StoragePlugin.MCAP)
    w.open()
    conns: dict = {}
    with Reader(src) as r:
        for c, t, raw in r.messages():
            if c.topic not in conns:
                conns[c.topic] = w.add_connection(c.topic, c.msgtype, typestore=store)
            if c.topic.endswith('/sweep_meta'):
                record = edit(json.loads(store.deserialize_cdr(raw, c.msgtype).data))
                raw = store.serialize_cdr(store.types[c.msgtype](json.dumps(record)), c.msgtype)
            w.write(conns[c.topic], t, raw)
    w.close()


@pytest.fixture(scope='module')
def practice_bag(tmp_path_factory):
    """A recorded run with every practice at once: bidirectional, 2 passes, drift removal,
    on a rig with backlash and drift; (run, result)."""
    tmp = tmp_path_factory.mktemp('practicebag')
    rig = PracticeRig(backlash=(3e-4, 3e-4), drift=DRIFT, sigma=1e-7)
    run = Run(settings(tmp, approach='bidirectional', passes=2, drift_correction=True,
                       record_bag=True), persist.utc_stamp(), persist.iso_now())
    Procedure(rig, run, node='/fivebar_calibration', recorder=BagRecorder()).run_all()
    result = run.outcome
    assert result['state'] == DONE, result['message']
    return run, result


def test_a_practice_runs_bag_reads_back_as_its_csv(practice_bag):
    run, result = practice_bag
    from_bag = bag_read.read_bag(result['files']['bag'])
    from_csv = read_sweep(csv_of(run))
    # every reading of the sweep (2 passes x 16 points x 2 directions, 3 reference visits)
    # told apart from the record: the same combined rows, to the last bit
    for key in ('index', 'targets', 'dq', 'meas', 'std', 'n_samples'):
        assert np.array_equal(getattr(from_bag, key), getattr(from_csv, key)), key
    assert from_bag.practice == from_csv.practice
    assert from_bag.practice['readings'] == 64 and from_bag.practice['reference_visits'] == 3
    assert from_bag.practice['drift']['removed'] and from_bag.practice['reversal']['mean'] > 0
    # the four reference visits around the two verifications are not sweep measurements
    assert any('4 joint command(s) after the sweep' in n for n in from_bag.meta['bag_notes'])
    # and identify from the bag gives the node's estimate
    rep = facade.identify(from_bag, param_set='home+lengths', mode='displacement',
                          nominal=run.described.nominal)
    assert np.allclose(rep.home_position, result['identified']['home_position'], rtol=0,
                       atol=1e-12)


def test_a_practice_bag_without_its_measurement_list_is_refused_with_one_line(practice_bag,
                                                                              tmp_path):
    _, result = practice_bag
    bag = tmp_path / 'old'
    _rewrite_meta(result['files']['bag'], bag,
                  lambda m: {k: v for k, v in m.items() if k not in ('visits',
                                                                     'reference_target')})
    with pytest.raises(bag_read.BagFileError) as err:
        bag_read.read_bag(bag)
    text = str(err.value)
    assert '\n' not in text and 'sweep-practice run (approach bidirectional, passes 2)' in text
    assert 'its sweep.csv is the record' in text
    bad = tmp_path / 'bad'
    _rewrite_meta(result['files']['bag'], bad, lambda m: {**m, 'visits': [[99, 1, 1, 0]]})
    with pytest.raises(bag_read.BagFileError, match='malformed.*point 99'):
        bag_read.read_bag(bad)
