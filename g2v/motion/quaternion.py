"""Rotation matrices -> unit quaternions for clients that animate a rig (or a robot) directly.

Quaternions are (w, x, y, z), scalar first, as most game engines and ROS print them. q and -q are the same
rotation; a player that interpolates between frames takes the long way round when consecutive frames sit in
opposite hemispheres, so each joint's sequence is made continuous over time (as bvh/values.py unwraps Euler
angles).
"""
from __future__ import annotations

import numpy as np


def quaternions(R: np.ndarray) -> np.ndarray:
    """(F, J, 3, 3) rotation matrices -> (F, J, 4) unit quaternions (w, x, y, z).

    Frame 0 of each joint has w >= 0; every later frame has the sign closer to the frame before it.
    """
    R = np.asarray(R, dtype=np.float64)
    if R.ndim != 4 or R.shape[2:] != (3, 3):
        raise ValueError(f"expected rotations (frames, joints, 3, 3), got {R.shape}")
    F, J = R.shape[:2]
    if F == 0 or J == 0:
        return np.zeros((F, J, 4))
    q = _from_matrices(R.reshape(-1, 3, 3)).reshape(F, J, 4)
    # Frame t needs the sign s_t = s_{t-1} * (the sign of raw q_t . q_{t-1}): a running product of the raw
    # neighbours' agreements, started by the sign that gives frame 0 a non-negative w. A dot product of exactly 0
    # (a half turn between frames) keeps the sign.
    agree = np.where(np.einsum("fjk,fjk->fj", q[1:], q[:-1]) < 0, -1.0, 1.0)
    signs = np.concatenate([np.ones((1, J)), np.cumprod(agree, axis=0)]) * np.where(q[0, :, 0] < 0, -1.0, 1.0)
    return q * signs[..., None]


def _from_matrices(m: np.ndarray) -> np.ndarray:
    """(N, 3, 3) -> (N, 4), Shepperd's method: each row of the symmetric matrix below is 4 q_k q, a multiple of
    the quaternion; the row with the largest diagonal entry (4 q_k^2) divides by the largest component, so
    no rotation loses precision. A tenth of scipy's from_matrix here, which matters at ~3,000 matrices per
    answer of `g2v serve`."""
    m00, m01, m02 = m[:, 0, 0], m[:, 0, 1], m[:, 0, 2]
    m10, m11, m12 = m[:, 1, 0], m[:, 1, 1], m[:, 1, 2]
    m20, m21, m22 = m[:, 2, 0], m[:, 2, 1], m[:, 2, 2]
    rows = np.stack([
        np.stack([1 + m00 + m11 + m22, m21 - m12, m02 - m20, m10 - m01], -1),
        np.stack([m21 - m12, 1 + m00 - m11 - m22, m01 + m10, m02 + m20], -1),
        np.stack([m02 - m20, m01 + m10, 1 - m00 + m11 - m22, m12 + m21], -1),
        np.stack([m10 - m01, m02 + m20, m12 + m21, 1 - m00 - m11 + m22], -1),
    ], 1)                                                                   # (N, 4 rows, 4)
    best = np.einsum("nkk->nk", rows).argmax(axis=1)
    q = rows[np.arange(len(m)), best]
    return q / np.linalg.norm(q, axis=1, keepdims=True)
