"""Posture centring (g2v/motion/posture.py): clips moved to the training mean posture, gestures kept."""
from __future__ import annotations

import numpy as np
import pytest

from g2v.motion.posture import centre_clip


def _clip(offset: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = np.full((200, 4), offset, dtype=np.float32) + 0.01 * rng.standard_normal((200, 4)).astype(np.float32)
    x[80:104, 1] += 1.0   # a 24-frame gesture on one channel
    return x


def test_clip_method_removes_each_clips_offset_and_keeps_the_gesture():
    a, b = _clip(0.3, 0), _clip(-0.5, 1)
    ca, cb = centre_clip(a, "clip"), centre_clip(b, "clip")
    assert np.allclose(ca.mean(0), 0, atol=1e-6) and np.allclose(cb.mean(0), 0, atol=1e-6)
    # The same gesture on two differently standing speakers now looks the same.
    assert np.abs(ca[80:104] - cb[80:104]).max() < 0.1
    assert np.allclose(ca[90, 1] - ca[10, 1], a[90, 1] - a[10, 1], atol=1e-6)


def test_moving_median_removes_drift_but_not_a_short_gesture():
    x = _clip(0.0, 2)
    x[:, 2] += np.linspace(0, 2, 200)   # a slow drift
    c = centre_clip(x, "moving", window_frames=81)
    assert np.abs(c[20:180, 2]).max() < 0.1            # the drift is gone
    assert c[90, 1] > 0.9                              # the 24-frame gesture stays


def test_none_is_the_identity_and_bad_methods_are_refused():
    x = _clip(0.3, 3)
    assert np.array_equal(centre_clip(x, "none"), x)
    with pytest.raises(ValueError, match="posture method"):
        centre_clip(x, "median")
    with pytest.raises(ValueError, match="window"):
        centre_clip(x, "moving", 0)
