"""Averaging interferometer samples: invalid and outlying samples never reach a reading."""

import math

import numpy as np
import pytest

from fivebar_calibration.sweep import sampling


def test_average_rejects_nonfinite_implausible_and_outliers():
    rng = np.random.default_rng(1)
    good = np.array([0.01, -0.02]) + rng.normal(0.0, 1e-5, (50, 2))
    bad = np.array([[np.nan, 0.0], [np.inf, 1.0], [5.0, 5.0], [0.01 + 1e-3, -0.02]])
    r = sampling.average(np.vstack([good, bad]), min_samples=50, max_abs=1.0)
    assert (r.nonfinite, r.implausible, r.outliers) == (2, 1, 1)
    assert r.n == 50 and r.rejected == 4
    assert np.allclose(r.mean, good.mean(axis=0))
    assert np.allclose(r.std, good.std(axis=0, ddof=1))


def test_average_refuses_too_few_valid_samples_with_a_reason():
    with pytest.raises(sampling.SamplingError, match=r'1 valid samples of 3, need 2 \(2 not'):
        sampling.average(np.array([[np.nan, 0.0], [0.0, 0.0], [0.0, np.nan]]), min_samples=2)


def test_noise_free_and_quantised_data_are_not_rejected():
    x = np.tile([0.003, 0.004], (20, 1))
    r = sampling.average(x, 20)
    assert r.n == 20 and np.all(r.std < 1e-15)
    q = np.round(x + np.random.default_rng(2).normal(0, 1e-9, x.shape), 9)
    assert sampling.average(q, 20).n == 20


def test_window_ignores_samples_before_settling_and_waits_for_enough_valid_ones():
    w = sampling.SampleWindow(start=10.0, count=3)
    w.offer(9.99, (1.0, 1.0))            # taken while settling
    assert w.early == 1 and not w.raw
    w.offer(10.0, (0.1, 0.2))
    w.offer(10.1, None)                  # unreadable message
    w.offer(10.2, (0.1, 0.2))
    assert not w.done()
    w.offer(10.3, (0.1, 0.2))
    assert w.done()
    r = w.reading()
    assert r.n == 3 and r.nonfinite == 1 and np.allclose(r.mean, [0.1, 0.2])


def test_window_gives_up_after_max_samples():
    w = sampling.SampleWindow(start=0.0, count=2, max_samples=4)
    for t in range(4):
        w.offer(float(t), None)
    assert w.exhausted and w.done()
    with pytest.raises(sampling.SamplingError):
        w.reading()
    with pytest.raises(ValueError):
        sampling.SampleWindow(0.0, 0)


def test_noise_floor_is_the_mean_error_norm_of_one_averaged_reading():
    sigma, n, trials = 1e-5, 25, 20000
    rng = np.random.default_rng(3)
    errors = rng.normal(0.0, sigma, (trials, n, 2)).mean(axis=1)
    empirical = np.linalg.norm(errors, axis=1).mean()
    floor = sampling.noise_floor(np.full((10, 2), sigma), np.full(10, n))
    assert floor == pytest.approx(sigma / math.sqrt(n) * math.sqrt(math.pi / 2))
    assert floor == pytest.approx(empirical, rel=0.02)
    assert math.isnan(sampling.noise_floor(np.zeros((0, 2)), np.zeros(0)))


def test_a_reading_that_does_not_follow_the_robot_is_caught():
    step = np.array([0.008, 0.0])
    assert sampling.follows(step, step * 1.03, 1e-6) is None        # nominal model: a few %
    assert sampling.follows(step, step * 0.8, 1e-6) is None         # an index slip: some 10 %
    stale = sampling.follows(step, np.array([1e-6, 0.0]), 1e-6)     # still the last point
    assert stale and 'moved 0.001 mm where the target moved 8.000 mm' in stale
    assert sampling.follows(np.zeros(2), np.full(2, 5e-6), 1e-6) is None  # noise only


def test_a_windows_reading_keeps_its_raw_samples_and_their_exact_stamps():
    w = sampling.SampleWindow(start=1.0, count=4)
    stamps = [1_700_000_000_123_456_789 + k for k in range(5)]
    w.offer(0.5, (9.0, 9.0))                       # early: not among the samples
    for k, ns in enumerate(stamps):
        w.offer(ns * 1e-9, None if k == 2 else (0.01 + 1e-7 * k, 0.02), ns)
    r = w.reading()
    assert r.stamps.tolist() == stamps             # ns, exact (a float s would not be)
    assert r.samples.shape == (5, 2) and np.isnan(r.samples[2]).all()
    again = sampling.average(r.samples, 4)         # what identify does with a run's bag
    assert np.array_equal(again.mean, r.mean) and np.array_equal(again.std, r.std)
    assert r.nonfinite == 1 and again.nonfinite == 1


def test_median_rows_gives_numpys_median_exactly():
    # the window's medians come from a sort, for speed; a reading must not change by it
    rng = np.random.default_rng(5)
    for n in (1, 2, 3, 4, 5, 6, 10, 11, 50):
        for scale in (1e-9, 1e-6, 1.0):
            x = rng.normal(0.0, scale, (n, 2))
            x[rng.integers(n)] = x[0]   # ties too
            assert np.array_equal(sampling.median_rows(x), np.median(x, axis=0)), (n, scale)


def test_a_window_averages_its_samples_once_and_again_after_a_new_one():
    w = sampling.SampleWindow(start=0.0, count=3)
    for k, x in enumerate((0.001, 0.002, 0.003)):
        w.offer(1.0 + k, (x, -x))
    assert w.done()
    first = w.reading()
    assert np.allclose(first.mean, [0.002, -0.002]) and first.n == 3
    w.offer(4.0, (0.006, -0.006))
    again = w.reading()
    assert again.n == 4 and np.allclose(again.mean, [0.003, -0.003])
    assert len(again.samples) == 4 and list(again.stamps) == [1_000_000_000, 2_000_000_000,
                                                             3_000_000_000, 4_000_000_000]
