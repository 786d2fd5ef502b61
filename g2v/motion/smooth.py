"""Smoothing of generated motion: seams between independently decoded chunks, and frame-level jitter.

Every chunk-based system (the proposed one, the random-chunk baseline) decodes its n-frame chunks one by one, so
consecutive chunks need not meet: the pose jumps at each multiple of n. `blend_boundaries` replaces the
2 * boundary_frames frames around each seam by a cubic Hermite curve that starts and ends on the frames just
outside the seam with their own velocities, so the result is continuous in value and in velocity (a cross-fade of
two constants would leave a velocity kink at both ends, which the jerk metric sees). `savgol` is the released
code's Savitzky-Golay pass along time. Rotations are smoothed as matrix entries and projected back onto SO(3).
"""
from __future__ import annotations

import numpy as np
from scipy.signal import savgol_filter

from g2v.motion.rotations import project_to_so3


def _hermite_weights(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    s2, s3 = s * s, s * s * s
    return 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2


def blend_boundaries(x: np.ndarray, chunk_len: int, boundary_frames: int) -> np.ndarray:
    """(F, D) -> (F, D): frames [k*n - m, k*n + m) around every seam k*n replaced by a cubic Hermite curve.

    The curve runs from frame k*n - m - 1 (the last one kept before the seam) to frame k*n + m (the first one
    kept after it); its end tangents are those frames' velocities, taken from the unblended input inside each
    one's own chunk. Where a seam's region runs past the clip's end, the curve ends on the last frame.
    boundary_frames = 0 returns a copy.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"blend_boundaries expects (frames, dims), got shape {x.shape}")
    n, m = int(chunk_len), int(boundary_frames)
    if n < 1:
        raise ValueError(f"chunk_len must be at least 1, got {chunk_len}")
    if m < 0:
        raise ValueError(f"boundary_frames must be 0 or more, got {boundary_frames}")
    # Neighbouring seams' regions must leave at least one original frame between them to anchor both curves.
    if m and 2 * m >= n:
        raise ValueError(f"boundary_frames ({m}) must be less than half of chunk_len ({n})")
    F = x.shape[0]
    out = x.copy()
    if m == 0:
        return out
    for b in range(n, F, n):
        a = b - m - 1            # last frame kept before the seam
        e = min(b + m, F - 1)    # first frame kept after it (or the clip's last frame)
        if a < 0 or e <= a + 1:
            continue
        # Central differences of the unblended input, each inside its anchor's own chunk (the frames being
        # replaced still belong to their chunk): the seam's jump never leaks into a tangent.
        v0 = 0.5 * (x[a + 1] - x[a - 1]) if a >= 1 else x[a + 1] - x[a]
        if e + 1 < min(b + n, F):
            v1 = 0.5 * (x[e + 1] - x[e - 1])
        elif e - 1 >= b:
            v1 = x[e] - x[e - 1]
        else:
            v1 = np.zeros_like(x[e])
        length = e - a
        s = (np.arange(a + 1, e) - a)[:, None] / length          # (L-1, 1) in (0, 1)
        h00, h10, h01, h11 = _hermite_weights(s)
        out[a + 1:e] = h00 * x[a] + h10 * length * v0 + h01 * x[e] + h11 * length * v1
    return out


def savgol(x: np.ndarray, window: int, order: int) -> np.ndarray:
    """Savitzky-Golay filter along time (axis 0). window 0 = off; a window longer than the clip is shortened to
    the longest odd length that fits, and a clip too short for any window above `order` is returned as is."""
    x = np.asarray(x, dtype=np.float64)
    window, order = int(window), int(order)
    if window == 0:
        return x.copy()
    if window < 0 or window % 2 == 0:
        raise ValueError(f"Savitzky-Golay window must be 0 (off) or a positive odd number of frames, got {window}")
    if order < 0:
        raise ValueError(f"Savitzky-Golay order must be 0 or more, got {order}")
    if window <= order:
        raise ValueError(f"Savitzky-Golay window ({window}) must be greater than its order ({order})")
    F = x.shape[0]
    w = min(window, F if F % 2 else F - 1)
    if w <= order:
        return x.copy()
    return savgol_filter(x, w, order, axis=0, mode="interp")


def smooth_rotations(R: np.ndarray, chunk_len: int, boundary_frames: int, savgol_window: int,
                     savgol_order: int) -> np.ndarray:
    """(F, J, 3, 3) -> (F, J, 3, 3) rotations: seams blended and Savitzky-Golay applied to the matrix entries,
    then each matrix projected onto SO(3) (smoothing entries leaves the group; the projection brings it back)."""
    R = np.asarray(R, dtype=np.float64)
    if R.ndim != 4 or R.shape[2:] != (3, 3):
        raise ValueError(f"smooth_rotations expects (frames, joints, 3, 3), got shape {R.shape}")
    F, J = R.shape[:2]
    x = blend_boundaries(R.reshape(F, J * 9), chunk_len, boundary_frames)
    x = savgol(x, savgol_window, savgol_order)
    return project_to_so3(x.reshape(F, J, 3, 3))
