"""Known-answer tests of the Frechet distance and FGD (g2v/metrics/fgd.py)."""
from __future__ import annotations

import numpy as np
import pytest

from g2v.metrics.fgd import fgd, frechet_distance, gaussian_stats


def _random_spd(d: int, rng: np.random.Generator) -> np.ndarray:
    A = rng.normal(size=(d, d))
    return A @ A.T + 0.1 * np.eye(d)


def test_equal_covariance_gives_squared_mean_distance():
    rng = np.random.default_rng(0)
    S = _random_spd(8, rng)
    mu1, mu2 = rng.normal(size=8), rng.normal(size=8)
    assert frechet_distance(mu1, S, mu2, S) == pytest.approx(np.sum((mu1 - mu2) ** 2), rel=1e-6)
    assert frechet_distance(mu1, S, mu1, S) == pytest.approx(0.0, abs=1e-8)


def test_diagonal_covariances_closed_form():
    # Commuting covariances: Tr(S1 + S2 - 2 sqrt(S1 S2)) = sum (sqrt(s1) - sqrt(s2))^2.
    s1, s2 = np.array([1.0, 4.0, 9.0]), np.array([4.0, 1.0, 0.25])
    mu1, mu2 = np.array([0.0, 1.0, 2.0]), np.array([1.0, 1.0, 0.0])
    expected = 1.0 + 4.0 + np.sum((np.sqrt(s1) - np.sqrt(s2)) ** 2)
    assert frechet_distance(mu1, np.diag(s1), mu2, np.diag(s2)) == pytest.approx(expected)


def test_one_dimensional_gaussians():
    # W2^2 between N(m1, v1) and N(m2, v2) = (m1 - m2)^2 + (sqrt v1 - sqrt v2)^2
    assert frechet_distance([1.0], [[4.0]], [3.0], [[9.0]]) == pytest.approx(4.0 + 1.0)


def test_fgd_of_a_set_against_itself_is_zero():
    X = np.random.default_rng(2).normal(size=(300, 32))
    assert fgd(X, X) == pytest.approx(0.0, abs=1e-6)


def test_fgd_of_shifted_set_is_squared_shift():
    # A shift moves the mean and leaves the sample covariance exactly unchanged.
    rng = np.random.default_rng(3)
    X = rng.normal(size=(200, 16)) @ rng.normal(size=(16, 16))
    c = rng.normal(size=16)
    assert fgd(X, X + c) == pytest.approx(np.sum(c ** 2), rel=1e-6)


def test_fgd_uses_sample_covariance_and_handles_different_sizes():
    rng = np.random.default_rng(4)
    X, Y = rng.normal(size=(500, 4)), 2.0 * rng.normal(size=(300, 4)) + 1.0
    mu, S = gaussian_stats(X)
    assert np.allclose(S, np.cov(X.T, ddof=1))
    muy, Sy = gaussian_stats(Y)
    assert fgd(X, Y) == pytest.approx(frechet_distance(mu, S, muy, Sy))
    # Roughly N(0, I) vs N(1, 4I): 4 * 1 + 4 * (2 - 1)^2 = 8.
    assert fgd(X, Y) == pytest.approx(8.0, rel=0.15)


@pytest.mark.filterwarnings("ignore::scipy.linalg.LinAlgWarning")
def test_singular_covariances_stay_finite():
    # Fewer samples than dimensions: rank-deficient covariances, as with a short test set.
    rng = np.random.default_rng(5)
    X, Y = rng.normal(size=(10, 32)), rng.normal(size=(12, 32)) + 0.5
    value = fgd(X, Y)
    assert np.isfinite(value) and value > 0
    # A constant feature (zero variance) in both sets.
    X[:, 0] = Y[:, 0] = 1.0
    assert np.isfinite(fgd(X, Y))


def test_bad_inputs():
    with pytest.raises(ValueError, match="at least 2"):
        fgd(np.zeros((1, 3)), np.zeros((5, 3)))
    with pytest.raises(ValueError, match="differ"):
        fgd(np.zeros((4, 3)), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="NaN"):
        fgd(np.full((4, 3), np.nan), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="shapes"):
        frechet_distance(np.zeros(3), np.eye(2), np.zeros(3), np.eye(3))
