"""Simulation profiles in config/sim_profiles: found by name or path, values as REFERENCE.md."""

import math

import numpy as np
import pytest

from fivebar_driver.sim import profiles
from fivebar_driver.sim.profiles import ProfileError, load_profile


def test_paper_simulation_truth():
    p = load_profile('paper_simulation')
    assert np.allclose(p.truth.home, np.radians([40.0, 140.0]), atol=1e-15)
    assert (p.truth.e, p.truth.l11, p.truth.l21) == (0.02497, 0.07003, 0.09997)
    assert p.truth.symmetric and p.frame_rotation == 0.0
    assert np.allclose(p.switch_offset, math.pi / 64)  # 2.8125 deg before the home index
    assert np.all(p.start < p.switch_angles)


def test_paper_experiment_truth_is_table_iii():
    p = load_profile('paper_experiment')
    assert np.array_equal(p.truth.home, [0.734212, 2.420469])
    assert np.allclose(p.truth.link_lengths, [0.024889896, 0.069854834, 0.099864719],
                       atol=1e-15)


def test_extended_errors_and_nominal():
    p = load_profile('extended_errors')
    lengths = [p.truth.l11, p.truth.l12, p.truth.l21, p.truth.l22]
    assert len(set(lengths)) == 4 and not p.truth.symmetric
    assert np.allclose(lengths, [0.07, 0.07, 0.1, 0.1], atol=6e-5)
    assert p.frame_rotation == 2e-4
    n = load_profile('nominal')
    assert np.allclose(n.truth.vector(), [math.pi / 4, 3 * math.pi / 4, 0.025, 0.07, 0.07,
                                          0.1, 0.1], atol=1e-15)


def test_profiles_by_name_and_path(tmp_path):
    names = profiles.available_profiles()
    for name in ('paper_simulation', 'paper_experiment', 'nominal', 'extended_errors',
                 'switch_near_index'):
        assert name in names
        assert load_profile(name).name == name
    path = tmp_path / 'mine.yaml'
    path.write_text('true_home_position: [0.7, 2.4]\n')
    mine = load_profile(str(path))
    assert mine.name == 'mine' and mine.truth.e == 0.025


@pytest.mark.parametrize('text, reason', [
    ('true_home_position: [0.7]\n', 'true_home_position must be a list of 2 numbers'),
    ('true_link_lengths: [0.025, 0.07, 0.1]\n', 'true_home_position is missing'),
    ('true_home_position: [0.7, 2.4]\ntrue_link_lengths: [0.025, -0.07, 0.1]\n', 'positive'),
    ('true_home_position: [0.7, 2.4]\nfrmae_rotation: 0.1\n', 'unknown keys frmae_rotation'),
    ('true_home_position: [0.7, 2.4\n', 'cannot read simulation profile'),
    ('- a list\n', 'must be a YAML mapping'),
])
def test_bad_profiles_give_one_line(tmp_path, text, reason):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ProfileError) as info:
        load_profile(str(path))
    assert reason in str(info.value) and '\n' not in str(info.value)


def test_unknown_profile_lists_the_known_ones():
    with pytest.raises(ProfileError, match='unknown simulation profile .* paper_simulation'):
        load_profile('no_such_profile')
