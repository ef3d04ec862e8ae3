"""Homing repeatability in-process against the fake rig: a repeatable switch and one that
drifts across an index pulse give different verdicts, and the figures agree with the fake's
truth (the true joint angles at every homing's home)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from fake_rig import PERIOD, FakeHoming, FakeRig

from fivebar_calibration import settings as cfg
from fivebar_calibration.output import persist
from fivebar_calibration.run.progress import Run
from fivebar_calibration.run.repeatability import REPEATING, Repeatability
from fivebar_calibration.states import CANCELLED, DONE, FAILED, PREPARING
from fivebar_interfaces_py.model import kinematics

N = 8


def settings(tmp_path, **kw) -> cfg.Settings:
    base = dict(samples_per_point=100, output_dir=str(tmp_path), settle_time=0.0,
                repeat_count=N, repeat_excursion=0.05, repeat_tolerance=1e-5)
    base.update(kw)
    return cfg.Settings(**base)


def repeat(rig: FakeRig, s: cfg.Settings, on_homing: dict | None = None):
    """Run one repeatability run; ``on_homing``: {k: action(run)} at the k-th homing's
    progress (0-based). (run, result, states seen)."""
    run = Run(s, persist.utc_stamp(), persist.iso_now())
    seen: list[str] = []

    def progress(r, state, message, throttle):
        assert message
        seen.append(state)
        if state == REPEATING and on_homing:
            action = on_homing.get(seen.count(REPEATING) - 1)
            if action:
                action(r)
    Repeatability(rig, run, node='/fivebar_calibration', progress=progress).run_all()
    return run, run.outcome, seen


def truth_positions(rig: FakeRig) -> np.ndarray:
    """Where the end point truly was at each home, relative to the first (m)."""
    p = kinematics.forward(np.array(rig.true_homes), rig.truth).values
    return p - p[0]


def figures_match_the_truth(rig: FakeRig, rep: dict, mode: str) -> None:
    truth = truth_positions(rig)
    measured = np.array(rep['readings'])
    if mode == 'absolute':
        measured = measured - measured[0]
    assert np.allclose(measured, truth, atol=5e-6)   # averaged noise ~1 µm per axis
    dev = truth - truth.mean(axis=0)
    assert rep['spread']['max_m'] == pytest.approx(np.linalg.norm(dev, axis=1).max(), abs=5e-6)
    assert rep['spread']['std_m'] == pytest.approx(np.hypot(*truth.std(axis=0, ddof=1)),
                                                   abs=5e-6)
    assert np.allclose(rep['switch_to_index'], rig.switch_history, atol=1e-12)
    d = np.array(rig.switch_history)
    assert np.allclose(rep['index_margin'], np.minimum(d % PERIOD, PERIOD - d % PERIOD))


@pytest.mark.parametrize('mode', ['displacement', 'absolute'])
def test_a_switch_with_trigger_noise_mid_period_homes_repeatably(tmp_path, mode):
    rig = FakeRig(mode=mode, homing=FakeHoming((PERIOD / 2, PERIOD / 2), sigma=2e-3))
    run, result, seen = repeat(rig, settings(tmp_path, mode=mode))
    assert result['state'] == DONE and result['success'], result['message']
    rep = result['repeatability']
    assert rep['repeatable'] and result['message'].startswith('homing repeatable')
    assert rep['homings'] == N and rig.homings == N and rig.log.count('zero') == 1
    assert np.all(np.array(rep['index_jumps']) == 0)
    figures_match_the_truth(rig, rep, mode)
    assert rep['spread']['max_m'] < 1e-5
    # trigger noise moved the switch-to-index by ~sigma, never the home
    assert np.std(np.array(rep['switch_to_index'])[:, 0]) > 5e-4
    assert seen[0] == PREPARING and seen.count(REPEATING) == N and seen[-1] == DONE
    # the excursion came before every homing after the first
    assert [e for e in rig.log if e.startswith('move')] == [
        f'move the excursion before homing {k + 1} of {N}' for k in range(1, N)]
    report = json.loads((run.run_dir / persist.REPORT_JSON).read_text())
    assert report['repeatability']['repeatable']
    assert 'homing repeatability' in (run.run_dir / persist.REPORT_MD).read_text()


def test_a_switch_drifting_across_an_index_is_not_repeatable_and_says_where(tmp_path):
    # motor_1's switch starts 0.025 rad before its index and drifts 0.01 rad later a homing:
    # from the 4th homing on it triggers after that index and homing lands one index later
    rig = FakeRig(homing=FakeHoming((0.025, PERIOD / 2), sigma=0.0, drift=(0.01, 0.0)))
    run, result, _ = repeat(rig, settings(tmp_path))
    assert result['state'] == DONE and result['success'], result['message']
    rep = result['repeatability']
    assert not rep['repeatable'] and 'NOT repeatable' in result['message']
    shifts = np.rint((np.array(rig.true_homes) - rig.truth.home) / PERIOD).astype(int)
    assert shifts[:, 0].tolist() == [0, 0, 0] + [1] * (N - 3) and not shifts[:, 1].any()
    assert rep['index_jumps'] == shifts.tolist()
    figures_match_the_truth(rig, rep, 'displacement')
    assert rep['spread']['max_m'] > 1e-3     # an index period is millimetres at the end point
    # per joint through the Jacobian: a linear view of a 5.6 deg jump, within 15 %
    true_std = np.std(np.array(rig.true_homes), axis=0, ddof=1)
    assert rep['joints']['std_rad'][0] == pytest.approx(true_std[0], rel=0.15)
    assert rep['joints']['std_rad'][1] < 0.2 * true_std[0]
    # the switch-to-index shrinks with the drift, then jumps by a period
    d = np.array(rep['switch_to_index'])[:, 0]
    assert np.allclose(d[:3], 0.025 - 0.01 * np.arange(3))
    assert np.allclose(d[3:], PERIOD + 0.025 - 0.01 * np.arange(3, N))
    assert min(rep['index_margin_min']) == pytest.approx(0.005, abs=1e-9)


def test_cancel_during_the_homings_stops_the_robot_and_keeps_what_was_measured(tmp_path):
    rig = FakeRig(homing=FakeHoming((PERIOD / 2, PERIOD / 2)))
    run, result, seen = repeat(rig, settings(tmp_path),
                               on_homing={3: lambda r: r.request_cancel()})
    assert result['state'] == CANCELLED and not result['success']
    assert 'after 3 of' in result['message'] and result['interrupted_in'] == REPEATING
    assert rig.homings == 3 and rig.log[-1] == 'stop'
    assert result['repeatability']['homings'] == 3
    assert (run.run_dir / persist.REPORT_MD).exists()


def test_an_excursion_past_the_joint_limits_is_refused_before_anything_moves(tmp_path):
    rig = FakeRig()
    described = rig.describe_robot
    rig.describe_robot = lambda waits: dataclasses.replace(described(waits), lower=[0.7, 2.2])
    run, result, _ = repeat(rig, settings(tmp_path, repeat_excursion=0.1))
    assert result['state'] == FAILED and 'joint limits' in result['message']
    assert not run.answer[0] and 'repeat_excursion' in run.answer[1]
    assert rig.homings == 0 and not rig.log


def test_a_refused_homing_fails_the_run_with_the_driver_reason(tmp_path):
    from fake_rig import refuse
    rig = FakeRig().on('home', 2, refuse('driver refused homing: index-slip risk on motor_1'))
    _, result, _ = repeat(rig, settings(tmp_path))
    assert result['state'] == FAILED and 'index-slip risk' in result['message']
    assert result['repeatability']['homings'] == 2 and math.isfinite(
        result['repeatability']['spread']['max_m'])


# -- served by the node (in-process, over the fake rig) ------------------------------------------
from test_calibration_node_fake import node  # noqa: E402,F401  (the node fixture)


def _wait_result(n, count: int) -> dict:
    with n.got:
        assert n.got.wait_for(lambda: len(n.results) > count, 30.0), 'no ~/result'
        result = n.results[-1]
    assert n.wait_idle(10.0)
    return result


def test_the_node_serves_repeatability_and_publishes_it_on_result(node):  # noqa: F811
    import threading

    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger

    from fivebar_interfaces_py.contract import names
    for r in node.set_parameters([Parameter(names.P_CAL_REPEAT_COUNT, value=4)]):
        assert r.successful, r.reason
    client = node.create_client(Trigger, node.get_fully_qualified_name() + '/repeatability')
    assert client.wait_for_service(10.0)
    count, done = len(node.results), threading.Event()
    future = client.call_async(Trigger.Request())
    future.add_done_callback(lambda _f: done.set())
    assert done.wait(30.0)
    answer = future.result()
    assert answer.success and answer.message.startswith('started repeatability run')
    result = _wait_result(node, count)
    assert result['kind'] == 'repeatability' and result['state'] == DONE, result['message']
    assert result['repeatability']['homings'] == 4 and result['repeatability']['repeatable']
    assert node.fake.homings == 4 and not result['adopted']


def test_the_node_refuses_a_second_run_during_repeatability_and_cancels_it(node):  # noqa: F811
    answers = []

    def during(_rig):
        answers.append(node.start())
        answers.append(node.start('repeatability'))
        answers.append(node.cancel())
    node.fake.on('home', 1, during)
    count = len(node.results)
    ok, message = node.start('repeatability')
    assert ok, message
    result = _wait_result(node, count)
    (ok1, m1), (ok2, m2), (ok3, m3) = answers
    assert not ok1 and not ok2 and m1.startswith('already running: repeatability')
    assert ok3 and m3.startswith('cancelling: repeatability')
    assert result['state'] == CANCELLED and result['interrupted_in'] == REPEATING
    assert node.fake.log[-1] == 'stop'
