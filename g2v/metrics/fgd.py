"""Frechet Gesture Distance: the Frechet distance between Gaussians fitted to feature vectors of
real and generated motion windows (features from the FGD extractor, g2v/models/fgd.py).

    FGD = |mu_r - mu_g|^2 + Tr(S_r + S_g - 2 sqrtm(S_r S_g))

Covariances use np.cov (ddof=1), as the field's evaluators do.
"""
from __future__ import annotations

import numpy as np
from scipy import linalg


def frechet_distance(mu1: np.ndarray, S1: np.ndarray, mu2: np.ndarray, S2: np.ndarray,
                     eps: float = 1e-6) -> float:
    """Frechet distance between N(mu1, S1) and N(mu2, S2).

    When S1 S2 is singular its square root can come out non-finite; then eps * I is added to
    both covariances and the root taken again. Imaginary parts left by rounding are discarded
    (a large one means the inputs were not covariance matrices, which is an error).
    """
    mu1 = np.atleast_1d(np.asarray(mu1, dtype=np.float64))
    mu2 = np.atleast_1d(np.asarray(mu2, dtype=np.float64))
    S1 = np.atleast_2d(np.asarray(S1, dtype=np.float64))
    S2 = np.atleast_2d(np.asarray(S2, dtype=np.float64))
    d = mu1.shape[0]
    if mu1.shape != (d,) or mu2.shape != (d,) or S1.shape != (d, d) or S2.shape != (d, d):
        raise ValueError(f"shapes do not match: mu1 {mu1.shape}, S1 {S1.shape}, "
                         f"mu2 {mu2.shape}, S2 {S2.shape}")
    for name, a in (("mu1", mu1), ("S1", S1), ("mu2", mu2), ("S2", S2)):
        if not np.isfinite(a).all():
            raise ValueError(f"{name} contains NaN or inf")

    diff = mu1 - mu2
    covmean = linalg.sqrtm(S1 @ S2)
    if not np.isfinite(covmean).all():
        offset = np.eye(d) * eps
        covmean = linalg.sqrtm((S1 + offset) @ (S2 + offset))
    if np.iscomplexobj(covmean):
        imag = np.abs(np.diagonal(covmean).imag).max()
        # Relative tolerance: features of large scale carry proportionally larger rounding.
        if imag > 1e-3 * max(1.0, np.abs(np.diagonal(covmean).real).max()):
            raise ValueError(f"sqrtm(S1 S2) has an imaginary component {imag:.3g}: "
                             "are S1 and S2 symmetric positive semi-definite?")
        covmean = covmean.real
    value = float(diff @ diff + np.trace(S1) + np.trace(S2) - 2.0 * np.trace(covmean))
    # The exact value is >= 0; tiny negatives are rounding when the two Gaussians coincide.
    return max(value, 0.0)


def gaussian_stats(features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mean (D,), covariance (D, D)) of feature rows (N, D), N >= 2."""
    X = np.asarray(features, dtype=np.float64)
    if X.ndim != 2:
        raise ValueError(f"expected features of shape (N, D), got {X.shape}")
    if X.shape[0] < 2:
        raise ValueError(f"need at least 2 feature vectors for a covariance, got {X.shape[0]}")
    if not np.isfinite(X).all():
        raise ValueError("features contain NaN or inf")
    return X.mean(axis=0), np.atleast_2d(np.cov(X, rowvar=False))


def fgd(features_real: np.ndarray, features_gen: np.ndarray) -> float:
    """FGD between real (N, D) and generated (M, D) feature sets."""
    mu_r, S_r = gaussian_stats(features_real)
    mu_g, S_g = gaussian_stats(features_gen)
    if mu_r.shape != mu_g.shape:
        raise ValueError(f"feature dimensions differ: {mu_r.shape[0]} vs {mu_g.shape[0]}")
    return frechet_distance(mu_r, S_r, mu_g, S_g)
