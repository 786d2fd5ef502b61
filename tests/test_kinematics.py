"""Forward kinematics against a hand-computed chain and against scipy-based composition on a real file."""
from __future__ import annotations


import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from g2v.motion.bvh.read import read_bvh
from g2v.motion.bvh.types import Joint, Skeleton
from g2v.motion.kinematics import fk_from_rotations, forward_kinematics
from conftest import SHARED_DATA

CMU = SHARED_DATA / "cmu" / "example.bvh"
ROOT6 = ["Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"]


def _chain() -> Skeleton:
    return Skeleton([
        Joint("root", -1, np.zeros(3), ROOT6),
        Joint("upper", 0, np.array([10.0, 0.0, 0.0]), ["Xrotation", "Yrotation", "Zrotation"]),
        Joint("lower", 1, np.array([0.0, 5.0, 0.0]), ["Yrotation", "Xrotation", "Zrotation"],
              end_site=np.array([0.0, 1.0, 0.0])),
    ])


def test_hand_computed_chain():
    sk = _chain()
    # root at (1, 2, 3) turned 90 deg about Z; upper turned 90 deg about X; lower unrotated.
    values = np.array([[1.0, 2.0, 3.0, 90.0, 0.0, 0.0, 90.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    P = forward_kinematics(sk, values)
    # upper = root + Rz90 (10,0,0) = (1,12,3); lower = upper + Rz90 Rx90 (0,5,0) = upper + Rz90 (0,0,5)
    np.testing.assert_allclose(P[0], [[1, 2, 3], [1, 12, 3], [1, 12, 8]], atol=1e-12)
    # Only the root moves: zero_root puts it at the origin unrotated.
    Pz = forward_kinematics(sk, values, zero_root=True)
    np.testing.assert_allclose(Pz[0], [[0, 0, 0], [10, 0, 0], [10, 0, 5]], atol=1e-12)


def test_rotation_order_of_each_joint_is_used():
    sk = _chain()
    sk.joints[2].offset = np.array([1.0, 0.0, 0.0])
    values = np.zeros((1, 12))
    values[0, 6:9] = [90.0, 90.0, 0.0]  # upper, order XYZ: Rx(90) @ Ry(90)
    # Rx90 Ry90 (1,0,0) = Rx90 (0,0,-1) = (0,1,0); read as Ry90 Rx90 it would be (0,0,-1).
    np.testing.assert_allclose(forward_kinematics(sk, values)[0, 2], [10.0, 1.0, 0.0], atol=1e-12)
    values[0, 9:12] = [90.0, 0.0, 0.0]  # lower, order YXZ: Ry(90) turns its End Site, not its own position
    np.testing.assert_allclose(forward_kinematics(sk, values)[0, 2], [10.0, 1.0, 0.0], atol=1e-12)


def _scipy_fk(sk: Skeleton, values: np.ndarray) -> np.ndarray:
    """Reference FK composed with scipy Rotation objects, one joint at a time."""
    F, N = values.shape[0], len(sk.joints)
    pos = np.zeros((F, N, 3))
    world: list[Rotation] = []
    for i, j in enumerate(sk.joints):
        cols = sk.rotation_columns(i)
        local = Rotation.from_euler(sk.rotation_order(i), values[:, cols], degrees=True)
        t = np.broadcast_to(j.offset, (F, 3)).copy()
        pcols, axes = sk.position_columns(i)
        t[:, axes] = values[:, pcols]
        if j.parent < 0:
            pos[:, i] = t
            world.append(local)
        else:
            pos[:, i] = pos[:, j.parent] + world[j.parent].apply(t)
            world.append(world[j.parent] * local)
    return pos


def test_matches_scipy_composition_on_real_file():
    if not CMU.exists():
        pytest.skip(f"shared sample data not found at {CMU}")
    m = read_bvh(CMU)
    P = forward_kinematics(m.skeleton, m.values)
    assert P.shape == (75, 31, 3)
    np.testing.assert_allclose(P, _scipy_fk(m.skeleton, m.values), atol=1e-9)
    # Lower-case (extrinsic) Euler angles would put the hands somewhere else: the test can tell.
    sk = m.skeleton
    hand = sk.index("LeftHand")
    wrong = Rotation.from_euler("zyx", m.values[:, sk.rotation_columns(0)], degrees=True)
    right = Rotation.from_euler("ZYX", m.values[:, sk.rotation_columns(0)], degrees=True)
    assert np.abs(wrong.as_matrix() - right.as_matrix()).max() > 0.01
    # Subsets come back in the order asked for, equal to the full result.
    sub = forward_kinematics(sk, m.values, joints=["LeftHand", "Head", "Hips"])
    np.testing.assert_allclose(sub, P[:, [hand, sk.index("Head"), 0]])


def test_zero_root_equals_zeroed_root_channels():
    if not CMU.exists():
        pytest.skip(f"shared sample data not found at {CMU}")
    m = read_bvh(CMU)
    zeroed = m.values.copy()
    zeroed[:, m.skeleton.channel_slice("Hips")] = 0.0  # root offset is 0 in this file
    np.testing.assert_allclose(forward_kinematics(m.skeleton, m.values, zero_root=True),
                               forward_kinematics(m.skeleton, zeroed), atol=1e-12)


def test_fk_from_rotations_matches_forward_kinematics():
    if not CMU.exists():
        pytest.skip(f"shared sample data not found at {CMU}")
    m = read_bvh(CMU)
    P = fk_from_rotations(m.skeleton, m.rotations(), m.root_positions())
    np.testing.assert_allclose(P, forward_kinematics(m.skeleton, m.values), atol=1e-12)
    with pytest.raises(ValueError, match="local_rotations"):
        fk_from_rotations(m.skeleton, m.rotations()[:, :3], m.root_positions())


def test_position_channels_replace_offset_on_any_joint():
    sk = Skeleton([
        Joint("root", -1, np.array([5.0, 5.0, 5.0]), ["Xposition", "Yposition", "Zposition"]),
        Joint("slider", 0, np.array([1.0, 2.0, 3.0]), ["Yposition", "Zrotation"]),
    ])
    values = np.array([[0.5, 0.6, 0.7, 9.0, 90.0]])
    P = forward_kinematics(sk, values)
    np.testing.assert_allclose(P[0], [[0.5, 0.6, 0.7], [1.5, 9.6, 3.7]], atol=1e-12)
