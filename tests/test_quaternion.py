"""Rotation matrices -> quaternions (w, x, y, z) for `g2v serve`'s JSON answer."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from g2v.motion.quaternion import quaternions
from g2v.motion.rotations import euler_to_matrix


def test_known_rotations():
    R = euler_to_matrix(np.array([[[0.0, 0, 0], [90.0, 0, 0], [0, 0, 180.0]]]), "XYZ")   # degrees
    q = quaternions(R)
    s = np.sqrt(0.5)
    assert np.allclose(q[0, 0], [1, 0, 0, 0])
    assert np.allclose(q[0, 1], [s, s, 0, 0])         # 90 degrees about x
    assert np.allclose(np.abs(q[0, 2]), [0, 0, 0, 1])  # half a turn about z


def test_round_trip_and_unit_length():
    R = Rotation.random(200, random_state=np.random.default_rng(0)).as_matrix().reshape(50, 4, 3, 3)
    q = quaternions(R)
    assert q.shape == (50, 4, 4)
    assert np.allclose(np.linalg.norm(q, axis=-1), 1)
    back = Rotation.from_quat(q.reshape(-1, 4), scalar_first=True).as_matrix().reshape(R.shape)
    assert np.allclose(back, R, atol=1e-12)


def test_every_branch_agrees_with_scipy():
    """Near-half turns about x, y and z make x, y or z the largest component: each of Shepperd's four rows."""
    rng = np.random.default_rng(1)
    vecs = [np.eye(3)[i] * (np.pi - 1e-3 * k) for i in range(3) for k in range(3)]
    R = np.concatenate([Rotation.random(97, random_state=rng).as_matrix(), Rotation.from_rotvec(vecs).as_matrix(),
                        np.eye(3)[None]])[:, None]
    q = quaternions(R)[:, 0]
    ref = Rotation.from_matrix(R[:, 0]).as_quat(scalar_first=True)
    assert np.allclose(np.abs(np.einsum("nk,nk->n", q, ref)), 1, atol=1e-12)


def test_signs_continuous_through_a_whole_turn():
    """Two full turns about an axis: w passes through 0 four times; a canonical w >= 0 would jump there."""
    angles = np.linspace(0, 4 * np.pi, 241)
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    R = Rotation.from_rotvec(angles[:, None] * axis).as_matrix()[:, None]        # (F, 1, 3, 3)
    q = quaternions(R)[:, 0]
    assert q[0, 0] == pytest.approx(1)
    assert (np.einsum("fk,fk->f", q[1:], q[:-1]) > 0.99).all()
    # The continuous path of a rotation by t about `axis`: (cos t/2, sin t/2 axis), once round in 4 pi.
    assert np.allclose(q, np.column_stack([np.cos(angles / 2), np.sin(angles / 2)[:, None] * axis]), atol=1e-9)


def test_each_joint_starts_with_w_non_negative():
    R = Rotation.from_rotvec([[0, 0, 3.0], [0, 0, -3.0]]).as_matrix()[None]   # (1, 2, 3, 3), near half turns
    assert (quaternions(R)[0, :, 0] >= 0).all()


def test_shapes():
    assert quaternions(np.zeros((0, 15, 3, 3))).shape == (0, 15, 4)
    with pytest.raises(ValueError, match="frames, joints, 3, 3"):
        quaternions(np.zeros((4, 3, 3)))
