"""Seam blending, Savitzky-Golay and rotation smoothing (g2v.motion.smooth)."""
from __future__ import annotations

import numpy as np
import pytest

from g2v.motion.rotations import euler_to_matrix
from g2v.motion.smooth import blend_boundaries, savgol, smooth_rotations


def _steps(n_chunks: int, n: int, d: int, seed: int = 0) -> np.ndarray:
    """Each chunk a different constant: a pure jump at every seam."""
    levels = np.random.default_rng(seed).uniform(-1, 1, size=(n_chunks, d))
    return np.repeat(levels, n, axis=0)


def test_blend_removes_steps_and_keeps_chunk_interiors():
    n, m = 20, 4
    x = _steps(5, n, 3)
    y = blend_boundaries(x, n, m)
    jump = np.abs(np.diff(x, axis=0)).max()
    # A jump J spread over 2m + 1 frame steps by a cubic with flat ends rises at most 1.5 J / (2m + 1) per frame.
    assert np.abs(np.diff(y, axis=0)).max() <= 1.5 * jump / (2 * m + 1) + 1e-12
    away = np.ones(len(x), dtype=bool)
    for b in range(n, len(x), n):
        away[b - m:b + m] = False
    np.testing.assert_array_equal(y[away], x[away])
    # The curve meets the kept frames: constants either side, so midway it is their average.
    b = 2 * n
    np.testing.assert_allclose(y[b - m - 1], x[b - 1])
    np.testing.assert_allclose(y[b + m], x[b])
    np.testing.assert_allclose(0.5 * (y[b - 1] + y[b]), 0.5 * (x[b - 1] + x[b]), atol=1e-12)


def test_blend_leaves_smooth_signals_nearly_unchanged():
    t = np.arange(100, dtype=np.float64)
    x = np.stack([np.sin(2 * np.pi * t / 80), np.cos(2 * np.pi * t / 60), 0.01 * t ** 2 / 100], axis=1)
    y = blend_boundaries(x, 20, 4)
    # Cubic interpolation across L = 9 frame steps errs by up to L^4 max|x''''| / 384: 2.0e-3 for the cosine
    # (period 60 frames, a 3 s gesture at 20 fps), 6.5e-4 for the sine, 0 for the quadratic.
    err = np.abs(y - x).max(axis=0)
    bound = 9 ** 4 / 384 * np.array([(2 * np.pi / 80) ** 4, (2 * np.pi / 60) ** 4, 0.0])
    assert np.all(err <= 1.2 * bound + 1e-12), (err, bound)
    assert np.abs(y - x).max() > 0  # it did touch the seams


def test_blend_zero_frames_and_bad_arguments():
    x = _steps(3, 10, 2)
    np.testing.assert_array_equal(blend_boundaries(x, 10, 0), x)
    with pytest.raises(ValueError, match="half of chunk_len"):
        blend_boundaries(x, 10, 5)
    with pytest.raises(ValueError, match="frames, dims"):
        blend_boundaries(x[:, 0], 10, 2)


def test_blend_seam_near_clip_end():
    n, m = 20, 4
    x = _steps(3, n, 2)[:42]  # seam at 40 with only two frames after it
    y = blend_boundaries(x, n, m)
    assert np.isfinite(y).all()
    np.testing.assert_array_equal(y[-1], x[-1])
    assert np.abs(np.diff(y[30:], axis=0)).max() < np.abs(np.diff(x[30:], axis=0)).max()


def test_savgol_keeps_polynomials_and_clips_window():
    t = np.linspace(-1, 1, 31)
    x = np.stack([1 + 2 * t - 3 * t ** 2 + 0.5 * t ** 3, t], axis=1)
    np.testing.assert_allclose(savgol(x, 9, 3), x, atol=1e-10)
    # A window longer than the clip is cut to the clip (31 frames): still exact on a cubic.
    np.testing.assert_allclose(savgol(x, 101, 3), x, atol=1e-10)
    # Too short for any window above the order: returned unchanged.
    np.testing.assert_array_equal(savgol(x[:3], 9, 3), x[:3])
    np.testing.assert_array_equal(savgol(x, 0, 3), x)
    with pytest.raises(ValueError, match="odd"):
        savgol(x, 8, 3)
    with pytest.raises(ValueError, match="greater than its order"):
        savgol(x, 3, 3)


def test_savgol_reduces_noise():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(400, 2))
    y = savgol(x, 25, 5)
    assert y.std() < 0.6 * x.std()


def test_smooth_rotations_are_rotations():
    rng = np.random.default_rng(2)
    F, J, n = 60, 15, 20
    angles = np.repeat(rng.uniform(-120, 120, size=(F // n, J, 3)), n, axis=0)  # a jump at each seam
    angles += rng.normal(scale=3.0, size=angles.shape)
    R = euler_to_matrix(angles, "ZXY")
    S = smooth_rotations(R, n, 4, 9, 3)
    assert S.shape == R.shape
    np.testing.assert_allclose(np.swapaxes(S, -1, -2) @ S, np.broadcast_to(np.eye(3), S.shape), atol=1e-10)
    np.testing.assert_allclose(np.linalg.det(S), 1.0, atol=1e-10)
    # Smoother than the input: the largest frame-to-frame change shrinks.
    assert np.abs(np.diff(S, axis=0)).max() < np.abs(np.diff(R, axis=0)).max()
    # Nothing to smooth: rotations come back as they were.
    np.testing.assert_allclose(smooth_rotations(R, n, 0, 0, 3), R, atol=1e-10)
