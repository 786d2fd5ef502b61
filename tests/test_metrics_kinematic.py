"""Known-answer tests of the GENEA kinematic metrics (g2v/metrics/kinematic.py)."""
from __future__ import annotations

import numpy as np
import pytest

from g2v.metrics.kinematic import (acceleration_histogram, average_acceleration, average_jerk,
                                   derivative_norms, hellinger, histogram_edges, normalise,
                                   over_sequences, velocity_histogram)

FPS = 20.0


def _polynomial_motion(coeffs: list[float], power: int, n_frames: int = 50) -> np.ndarray:
    """Joint j moves along a fixed unit direction as coeffs[j] * t^power (t in s)."""
    t = np.arange(n_frames) / FPS
    directions = np.array([[1.0, 0.0, 0.0], [0.0, 0.6, 0.8], [0.48, 0.6, 0.64]])
    P = np.zeros((n_frames, len(coeffs), 3))
    for j, a in enumerate(coeffs):
        P[:, j] = (a * t ** power)[:, None] * directions[j % 3] + 7.0 * j  # offsets do not matter
    return P


def test_jerk_of_cubic_is_six_a_with_fps_scaling():
    # Third differences of a t^3 are exactly 6 a dt^3; times fps^3 that is 6a cm/s^3.
    a, b = 2.0, -5.0
    P = _polynomial_motion([a, b], power=3)
    assert average_jerk(P, FPS) == pytest.approx((6 * abs(a) + 6 * abs(b)) / 2, rel=1e-9)
    # The same motion labelled at twice the frame rate: 8 times the jerk per frame step.
    assert average_jerk(P, 2 * FPS) == pytest.approx(8 * 3 * (abs(a) + abs(b)), rel=1e-9)


def test_acceleration_of_quadratic_is_two_a():
    a, b, c = 3.0, 0.5, -1.5
    P = _polynomial_motion([a, b, c], power=2)
    assert average_acceleration(P, FPS) == pytest.approx(2 * (abs(a) + abs(b) + abs(c)) / 3,
                                                         rel=1e-9)
    assert average_jerk(P, FPS) == pytest.approx(0.0, abs=1e-6)


def test_acceleration_of_cubic_is_exact_central_value():
    # diff2 of a t^3 at frame i is 6 a dt^2 t_{i+1}: the exact acceleration at the middle frame.
    a, n = 1.5, 40
    P = _polynomial_motion([a], power=3, n_frames=n)
    expected = np.mean(6 * a * np.arange(1, n - 1) / FPS)
    assert average_acceleration(P, FPS) == pytest.approx(expected, rel=1e-9)


def test_jerk_is_mean_over_frames_then_joints():
    # Joint 0 still, joint 1 with jerk only at one step: the joint mean halves the frame mean.
    P = np.zeros((6, 2, 3))
    P[3:, 1, 2] = 1.0  # a unit step at frame 3
    norms = derivative_norms(P, FPS, 3)                 # (3, 2)
    assert norms.shape == (3, 2)
    assert average_jerk(P, FPS) == pytest.approx(norms[:, 1].mean() / 2)
    # diff3 of a step [0,0,0,1,1,1] is [1, -2, 1] -> |.| mean 4/3, times 20^3
    assert norms[:, 1].mean() == pytest.approx(4 / 3 * FPS ** 3)


def test_over_sequences_uses_population_std():
    mean, std = over_sequences([1.0, 2.0, 3.0, 4.0])
    assert mean == 2.5
    assert std == pytest.approx(np.sqrt(1.25))  # ddof=0


def test_shape_and_length_errors():
    with pytest.raises(ValueError, match=r"\(F, J, 3\)"):
        average_jerk(np.zeros((10, 6)), FPS)
    with pytest.raises(ValueError, match="at least 4 frames"):
        average_jerk(np.zeros((3, 2, 3)), FPS)
    with pytest.raises(ValueError, match="fps"):
        average_jerk(np.zeros((10, 2, 3)), 0)
    with pytest.raises(ValueError):
        over_sequences([])


def test_histogram_edges_match_genea_arange():
    assert np.array_equal(histogram_edges(1.0, 59.0), np.arange(0, 59 + 1, 1))
    e = histogram_edges(0.05, 59.0)
    assert len(e) == 1181 and e[-1] == pytest.approx(59.0)
    with pytest.raises(ValueError, match="whole number"):
        histogram_edges(0.7, 59.0)


def test_velocity_histogram_constant_speed_lands_in_one_bin():
    n, v = 21, 10.5  # cm/s along a diagonal
    t = np.arange(n) / FPS
    d = np.array([2.0, -1.0, 2.0]) / 3.0
    P = np.stack([t[:, None] * v * d, np.zeros((n, 3))], axis=1)  # joint 1 is still
    counts = velocity_histogram(P, FPS)
    assert counts.dtype == np.int64 and counts.shape == (59,)
    assert counts[10] == n - 1 and counts[0] == n - 1 and counts.sum() == 2 * (n - 1)


def test_histograms_drop_values_beyond_last_edge():
    t = np.arange(30) / FPS
    P = (100.0 * t)[:, None, None] * np.array([1.0, 0.0, 0.0])  # 100 cm/s > 59
    assert velocity_histogram(P, FPS).sum() == 0
    # 205 cm/s^2 is dropped by the default range and counted by a wider one.
    Q = (102.5 * t ** 2)[:, None, None] * np.array([0.0, 1.0, 0.0])
    assert acceleration_histogram(Q, FPS).sum() == 0
    wide = acceleration_histogram(Q, FPS, bin_width=10.0, max_value=300.0)
    assert wide[20] == 28 and wide.sum() == 28


def test_counts_from_sequences_add_up():
    rng = np.random.default_rng(0)
    A, B = rng.normal(size=(40, 3, 3)), rng.normal(size=(25, 3, 3))
    both = velocity_histogram(A, FPS, 0.5, 30.0) + velocity_histogram(B, FPS, 0.5, 30.0)
    assert both.shape == (60,)
    assert normalise(both).sum() == pytest.approx(1.0)


def test_hellinger_known_values():
    p = np.array([3, 1, 0, 4])
    assert hellinger(p, p) == 0.0
    assert hellinger(p, 2.5 * p) == 0.0  # counts are normalised first
    assert hellinger([1, 1, 0, 0], [0, 0, 2, 5]) == pytest.approx(1.0)
    assert hellinger([0.5, 0.5], [1.0, 0.0]) == pytest.approx(np.sqrt(1 - np.sqrt(0.5)))
    rng = np.random.default_rng(1)
    q = rng.random(1180)
    assert 0.0 <= hellinger(q, q * (1 + 1e-15)) < 1e-7  # rounding never gives NaN


def test_hellinger_rejects_bad_histograms():
    with pytest.raises(ValueError, match="differ"):
        hellinger([1, 2], [1, 2, 3])
    with pytest.raises(ValueError, match="empty"):
        hellinger([0, 0], [1, 2])
    with pytest.raises(ValueError, match="negative"):
        hellinger([1, -1], [1, 2])
