"""Frame-rate conversion: frame counts, analytic rotations at exact target times, anti-aliasing."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from g2v.errors import ParamError
from g2v.motion.resample import (lowpass_kernel, resample_positions, resample_rotations,
                                 target_frame_count)


def rot_z(theta: np.ndarray) -> np.ndarray:
    """Rotations about z by theta (...) radians -> (..., 3, 3)."""
    c, s = np.cos(theta), np.sin(theta)
    R = np.zeros(theta.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


def angle_z(R: np.ndarray) -> np.ndarray:
    return np.arctan2(R[..., 1, 0], R[..., 0, 0])


def angle_error(R: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Signed difference between R's angle about z and theta, wrapped to (-pi, pi]."""
    return np.angle(np.exp(1j * (angle_z(R) - theta)))


def gesture_angle(t: np.ndarray) -> np.ndarray:
    """A slow gesture-like angle track (rad): a 1.3 Hz swing on a drift."""
    return 0.6 * np.sin(2 * np.pi * 1.3 * t + 0.3) + 0.4 * t


def clip(fps: float, n_frames: int, angle=gesture_angle) -> np.ndarray:
    """(F, 2, 3, 3): joint 0 follows angle(t), joint 1 its negative."""
    theta = angle(np.arange(n_frames) / fps)
    return np.stack([rot_z(theta), rot_z(-theta)], axis=1)


@pytest.mark.parametrize("n, src, dst, expected", [
    (36_000, 59.94, 20, 12_012),   # 600.6 s, not 12,000 frames
    (36_000, 60, 20, 12_000),
    (100, 60, 20, 33),
    (3, 30, 25, 3),                # 2.5 rounds half up
    (100, 20, 60, 300),
    (75, 120, 20, 13),
])
def test_target_frame_count(n: int, src: float, dst: float, expected: int) -> None:
    assert target_frame_count(n, src, dst) == expected


@pytest.mark.parametrize("src", [59.94, 60.0, 120.0, 30.0])
def test_interp_matches_analytic_angle_at_exact_target_times(src: float) -> None:
    n = int(12 * src)
    out = resample_rotations(clip(src, n), src, 20.0)
    assert out.shape == (target_frame_count(n, src, 20.0), 2, 3, 3)
    t = np.arange(out.shape[0]) / 20.0
    err = np.abs(angle_error(out[:, 0], gesture_angle(t)))
    # Filter ripple inside; near the ends the edge extension can only follow the local slope.
    assert err[10:-10].max() < 5e-4, err[10:-10].max()
    assert err.max() < 3e-3, err.max()
    np.testing.assert_allclose(angle_error(out[:, 1], -angle_z(out[:, 0])), 0.0, atol=1e-12)


def test_nth_drifts_at_59_94_fps_and_interp_does_not() -> None:
    src, n = 59.94, 60 * 60  # one minute
    R = clip(src, n)
    nth = resample_rotations(R, src, 20.0, method="nth")
    np.testing.assert_array_equal(nth, R[::3])
    # Read as 20 fps, nth's last frame sits 0.06 s off the transcript's clock.
    t_nth = np.arange(nth.shape[0]) / 20.0
    nth_err = np.abs(angle_error(nth[:, 0], gesture_angle(t_nth)))
    interp = resample_rotations(R, src, 20.0)
    t = np.arange(interp.shape[0]) / 20.0
    interp_err = np.abs(angle_error(interp[:, 0], gesture_angle(t)))
    assert interp_err.max() < 3e-3
    assert nth_err[-200:].max() > 0.1


def test_output_is_exactly_a_rotation() -> None:
    rng = np.random.default_rng(3)
    n = 240
    # Random-walk rotations about random axes: filtering and interpolating entries leaves SO(3).
    axes = rng.normal(size=(1, 5, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    angle = np.cumsum(rng.normal(scale=0.05, size=(n, 5)), axis=0)
    K = np.zeros((n, 5, 3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -axes[..., 2], axes[..., 1], -axes[..., 0]
    K = K - np.swapaxes(K, -1, -2)
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    R = np.eye(3) + s * K + (1 - c) * (K @ K)  # Rodrigues
    for src, dst in [(60.0, 20.0), (20.0, 60.0), (59.94, 20.0)]:
        out = resample_rotations(R, src, dst)
        np.testing.assert_allclose(out @ np.swapaxes(out, -1, -2), np.broadcast_to(np.eye(3), out.shape),
                                   atol=1e-12)
        np.testing.assert_allclose(np.linalg.det(out), 1.0, atol=1e-12)


@pytest.mark.parametrize("jitter_hz", [13.0, 25.0])
def test_jitter_above_target_nyquist_is_attenuated_versus_nth(jitter_hz: float) -> None:
    src, n = 60.0, 600
    jittery = lambda tt: gesture_angle(tt) + 0.05 * np.sin(2 * np.pi * jitter_hz * tt + 0.7)  # noqa: E731
    R = clip(src, n, angle=jittery)
    t_out = np.arange(target_frame_count(n, src, 20.0)) / 20.0
    interp_err = angle_error(resample_rotations(R, src, 20.0)[:, 0], gesture_angle(t_out))
    nth_err = angle_error(resample_rotations(R, src, 20.0, method="nth")[:, 0], gesture_angle(t_out))
    rms = lambda e: float(np.sqrt(np.mean(e ** 2)))  # noqa: E731
    assert rms(nth_err) > 0.025  # the jitter folds back at full strength
    assert rms(interp_err) < 0.1 * rms(nth_err)


def test_upsampling_20_to_60() -> None:
    slow = lambda tt: 0.6 * np.sin(2 * np.pi * 0.5 * tt) + 0.2 * tt  # noqa: E731
    out = resample_rotations(clip(20.0, 100, angle=slow), 20.0, 60.0)
    assert out.shape == (300, 2, 3, 3)
    t = np.arange(300) / 60.0
    inside = t <= 99 / 20.0  # beyond the last source frame the last frame is held
    err = np.abs(angle_error(out[:, 0], slow(t)))
    assert err[inside].max() < 3e-3
    np.testing.assert_allclose(out[~inside], np.broadcast_to(out[inside][-1], out[~inside].shape), atol=1e-12)
    np.testing.assert_allclose(out[::3], clip(20.0, 100, angle=slow), atol=1e-12)


def test_equal_fps_is_identity() -> None:
    R = clip(20.0, 50)
    out = resample_rotations(R, 20.0, 20.0)
    np.testing.assert_array_equal(out, R)
    assert out is not R


def test_positions_keep_a_straight_line_exactly_including_edges() -> None:
    """Odd edge extension: a constant-velocity trajectory passes through the filter unchanged."""
    src, n = 120.0, 300
    t = np.arange(n) / src
    start = np.array([[1.0, 2.0, 3.0], [-4.0, 0.5, 10.0]])
    velocity = np.array([[10.0, -3.0, 0.0], [0.0, 7.0, -2.0]])
    P = start + velocity * t[:, None, None]               # (F, 2, 3)
    out = resample_positions(P, src, 30.0)
    t_out = np.arange(target_frame_count(n, src, 30.0)) / 30.0
    np.testing.assert_allclose(out, start + velocity * t_out[:, None, None], atol=1e-9)
    nth = resample_positions(P, src, 30.0, method="nth")
    np.testing.assert_array_equal(nth, P[::4])


def test_lowpass_kernel_response() -> None:
    for src, dst in [(60.0, 20.0), (59.94, 20.0), (120.0, 20.0), (30.0, 20.0)]:
        taps = lowpass_kernel(src, dst)
        assert len(taps) % 2 == 1
        np.testing.assert_allclose(taps, taps[::-1])
        assert abs(taps.sum() - 1.0) < 1e-12
        f, H = signal.freqz(taps, worN=8192, fs=src)
        gain = np.abs(H)
        assert np.all(np.abs(gain[f <= 0.6 * dst / 2] - 1.0) < 0.0015)
        assert np.all(gain[f >= dst / 2] < 0.0015)


def test_short_clips_and_bad_arguments() -> None:
    assert resample_rotations(clip(60.0, 2), 60.0, 20.0).shape == (1, 2, 3, 3)
    with pytest.raises(ValueError, match="shorter than one frame"):
        resample_rotations(clip(60.0, 1), 60.0, 20.0)
    few = resample_rotations(clip(60.0, 5), 60.0, 20.0)  # shorter than the filter
    assert few.shape == (2, 2, 3, 3)
    np.testing.assert_allclose(angle_error(few[:, 0], gesture_angle(np.arange(2) / 20.0)), 0.0, atol=5e-3)
    with pytest.raises(ParamError, match="cannot raise"):
        resample_rotations(clip(20.0, 10), 20.0, 60.0, method="nth")
    with pytest.raises(ParamError, match="unknown resampling method"):
        resample_rotations(clip(60.0, 10), 60.0, 20.0, method="cubic")
    with pytest.raises(ParamError, match="positive"):
        target_frame_count(10, 0.0, 20.0)
    with pytest.raises(ValueError, match="shape"):
        resample_positions(np.zeros((10, 4)), 60.0, 20.0)
