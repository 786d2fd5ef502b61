"""Resampling as one weighted sum per target frame: against filtering every frame and then interpolating.

The module never filters the source frames it does not need; these tests build the slow version
independently (odd-extended signal, full-rate FIR, a degree-9 polynomial through the 10 filtered frames
around each target time) and require the same numbers, then check band-limited accuracy per corpus rate.
"""
from __future__ import annotations

import numpy as np
import pytest

from g2v.motion.resample import _lagrange_weights, lowpass_kernel, resample_positions, target_frame_count

POINTS = 10  # the interpolant's support, as the module docstring states


def slow_resample(x: np.ndarray, src: float, dst: float) -> np.ndarray:
    """(F, D) -> (F', D): filter all frames (when downsampling), then fit a polynomial per target frame."""
    taps = lowpass_kernel(src, dst) if dst < src else np.ones(1)
    half = len(taps) // 2
    ext = half + POINTS
    padded = np.pad(x, ((ext, ext), (0, 0)), mode="reflect", reflect_type="odd")
    filtered = np.stack([np.convolve(padded[:, d], taps, mode="valid") for d in range(x.shape[1])], axis=1)
    # filtered[i] is the filtered signal at source frame i - POINTS.
    n_dst = target_frame_count(x.shape[0], src, dst)
    out = np.empty((n_dst, x.shape[1]))
    offsets = np.arange(POINTS) - (POINTS // 2 - 1)
    for k in range(n_dst):
        u = min(k * src / dst, x.shape[0] - 1)
        base = int(np.floor(u))
        rows = filtered[base + offsets + POINTS]
        for d in range(x.shape[1]):
            out[k, d] = np.polyval(np.polyfit(offsets.astype(float), rows[:, d], POINTS - 1), u - base)
    return out


@pytest.mark.parametrize("src, dst", [(60.0, 20.0), (59.94, 20.0), (30.0, 20.0), (120.0, 20.0), (20.0, 60.0)])
def test_matches_filtering_every_frame_then_interpolating(src: float, dst: float) -> None:
    rng = np.random.default_rng(int(src))
    x = np.cumsum(rng.normal(size=(301, 1, 3)), axis=0)  # a random walk: every frequency present
    fast = resample_positions(x, src, dst)[:, 0]
    slow = slow_resample(x[:, 0], src, dst)
    np.testing.assert_allclose(fast, slow, atol=1e-12 * np.abs(slow).max())


def test_lagrange_weights_reproduce_polynomials_and_source_frames() -> None:
    t = np.linspace(0.0, 1.0, 17, endpoint=False)
    w = _lagrange_weights(t)                                   # (17, 10)
    nodes = np.arange(POINTS) - (POINTS // 2 - 1)
    for degree in range(POINTS):
        np.testing.assert_allclose(w @ nodes.astype(float) ** degree, t ** degree, atol=1e-9)
    unit = np.zeros(POINTS)
    unit[POINTS // 2 - 1] = 1.0
    np.testing.assert_array_equal(w[0], unit)                  # t = 0 is the source frame itself


@pytest.mark.parametrize("src, hz", [
    (59.94, 5.0),    # Trinity; 5 Hz is inside the passband (up to 6 Hz at 20 fps)
    (30.0, 5.5),     # Talking With Hands: the interpolant works at 0.18 x its rate here
    (120.0, 5.0),    # BEAT
])
def test_band_limited_motion_keeps_its_amplitude_at_every_phase(src: float, hz: float) -> None:
    n = int(20 * src)
    t = np.arange(n) / src
    P = np.stack([np.sin(2 * np.pi * hz * t + 0.4), np.cos(2 * np.pi * 1.1 * t)], axis=1)[:, None, :2]
    P = np.concatenate([P, np.zeros((n, 1, 1))], axis=2)      # (F, 1, 3)
    out = resample_positions(P, src, 20.0)[:, 0]
    t_out = np.arange(out.shape[0]) / 20.0
    inner = slice(40, -40)  # away from the edge extension
    tol = 1.5e-3  # the filter's passband ripple (the interpolant's own error is far smaller here)
    np.testing.assert_allclose(out[inner, 0], np.sin(2 * np.pi * hz * t_out + 0.4)[inner], atol=tol)
    np.testing.assert_allclose(out[inner, 1], np.cos(2 * np.pi * 1.1 * t_out)[inner], atol=tol)
