"""Rotation matrices -> unit quaternions for clients that animate a rig (or a robot) directly.

Quaternions are (w, x, y, z), scalar first, as most game engines and ROS print them. q and -q are the same
rotation; a player that interpolates between frames takes the long way round when consecutive frames sit in
opposite hemispheres, so each joint's sequence is made continuous over time (as bvh.py unwraps Euler angles).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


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
    q = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat(scalar_first=True).reshape(F, J, 4)
    # Frame t needs the sign s_t = s_{t-1} * (the sign of raw q_t . q_{t-1}): a running product of the raw
    # neighbours' agreements, started by the sign that gives frame 0 a non-negative w. A dot product of exactly 0
    # (a half turn between frames) keeps the sign.
    agree = np.where(np.einsum("fjk,fjk->fj", q[1:], q[:-1]) < 0, -1.0, 1.0)
    signs = np.concatenate([np.ones((1, J)), np.cumprod(agree, axis=0)]) * np.where(q[0, :, 0] < 0, -1.0, 1.0)
    return q * signs[..., None]
