"""Mirror augmentation: partner swapping, reflection of rotations, and the mirrored pose's geometry."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from g2v.errors import InputError
from g2v.motion.bvh.types import Joint, Skeleton
from g2v.motion.kinematics import fk_from_rotations
from g2v.motion.mirror import (mirror_name, mirror_permutation, mirror_positions, mirror_rotations,
                               reflection)
from g2v.motion.skeleton import CANONICAL_JOINTS

Bone = tuple[str, "str | None", tuple[float, float, float]]

# Right arm of a small test skeleton, offsets in cm with x lateral (right is -x).
_RIGHT_ARM: list[Bone] = [
    ("RightShoulder", "Spine1", (-4.0, 10.0, 1.0)), ("RightArm", "RightShoulder", (-15.0, 0.5, -1.0)),
    ("RightForeArm", "RightArm", (-27.0, 0.0, 2.0)), ("RightHand", "RightForeArm", (-25.0, 1.0, 0.5))]
_MIDLINE: list[Bone] = [
    ("Hips", None, (0.0, 0.0, 0.0)), ("Spine", "Hips", (0.0, 10.0, -1.0)),
    ("Spine1", "Spine", (0.0, 12.0, 2.0)), ("Neck", "Spine1", (0.0, 15.0, 0.0)),
    ("Head", "Neck", (0.0, 10.0, 3.0))]


def symmetric_skeleton(lateral_axis: str) -> list[Bone]:
    """Bones (name, parent, offset) whose Left* offsets reflect the Right* ones across `lateral_axis`."""
    left_arm = [(n.replace("Right", "Left"), p.replace("Right", "Left"), (-o[0], o[1], o[2]))
                for n, p, o in _RIGHT_ARM]
    order = {"x": [0, 1, 2], "y": [1, 0, 2], "z": [2, 1, 0]}[lateral_axis]  # move x onto the lateral axis
    return [(n, p, tuple(float(o[i]) for i in order)) for n, p, o in _MIDLINE + _RIGHT_ARM + left_arm]


NAMES = [n for n, _, _ in symmetric_skeleton("x")]


def forward_kinematics(skeleton: list[Bone], R: np.ndarray, root_position: np.ndarray) -> np.ndarray:
    """Global joint positions (F, J, 3) from local rotations (F, J, 3, 3), composed down the chain."""
    names = [n for n, _, _ in skeleton]
    G = np.empty_like(R)
    P = np.empty(R.shape[:2] + (3,))
    for j, (_, parent, offset) in enumerate(skeleton):
        if parent is None:
            G[:, j], P[:, j] = R[:, j], root_position + np.asarray(offset)
            continue
        p = names.index(parent)
        G[:, j] = G[:, p] @ R[:, j]
        P[:, j] = P[:, p] + G[:, p] @ np.asarray(offset)
    return P


def random_rotations(n_frames: int, n_joints: int, seed: int) -> np.ndarray:
    R = Rotation.random(n_frames * n_joints, random_state=seed).as_matrix()
    return R.reshape(n_frames, n_joints, 3, 3)


def test_mirror_names() -> None:
    cases = {"LeftArm": "RightArm", "RightHand": "LeftHand", "mixamorig:LeftHand": "mixamorig:RightHand",
             "b_l_forearm": "b_r_forearm", "b_r_wrist_twist": "b_l_wrist_twist", "Hand.L": "Hand.R",
             "l_hand": "r_hand", "LHipJoint": "RHipJoint", "RThumb": "LThumb", "LEFT_EYE": "RIGHT_EYE",
             "LowerBack": "LowerBack", "Spine": "Spine", "b_root": "b_root", "Neck1": "Neck1"}
    for name, expected in cases.items():
        assert mirror_name(name) == expected, name
    perm = mirror_permutation(CANONICAL_JOINTS)
    assert [CANONICAL_JOINTS[i] for i in perm] == [
        "Spine", "Spine1", "Spine2", "Spine3", "Neck", "Neck1", "Head",
        "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand",
        "RightShoulder", "RightArm", "RightForeArm", "RightHand"]


def test_reflection_of_single_rotations_known_answers() -> None:
    """With x lateral: a turn about x (nodding) is unchanged, turns about y and z change sense."""
    names = ["Head"]
    for axis, same in [("x", True), ("y", False), ("z", False)]:
        R = Rotation.from_euler(axis, 30, degrees=True).as_matrix()[None, None]
        expected = R if same else Rotation.from_euler(axis, -30, degrees=True).as_matrix()[None, None]
        np.testing.assert_allclose(mirror_rotations(R, names, "x"), expected, atol=1e-15)
    R = Rotation.from_euler("y", 30, degrees=True).as_matrix()[None, None]
    np.testing.assert_allclose(mirror_rotations(R, names, "y"), R, atol=1e-15)


def test_mirroring_twice_is_identity_and_stays_in_so3() -> None:
    R = random_rotations(6, len(NAMES), seed=1)
    once = mirror_rotations(R, NAMES)
    assert not np.allclose(once, R)
    np.testing.assert_array_equal(mirror_rotations(once, NAMES), R)
    np.testing.assert_allclose(once @ np.swapaxes(once, -1, -2), np.broadcast_to(np.eye(3), once.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(once), 1.0, atol=1e-12)
    P = np.random.default_rng(2).normal(size=(6, len(NAMES), 3))
    np.testing.assert_array_equal(mirror_positions(mirror_positions(P, NAMES), NAMES), P)


@pytest.mark.parametrize("lateral_axis", ["x", "y", "z"])
def test_mirrored_pose_is_the_reflection_of_the_original(lateral_axis: str) -> None:
    S = reflection(lateral_axis)
    skeleton = symmetric_skeleton(lateral_axis)
    R = random_rotations(8, len(NAMES), seed=3)
    root = np.random.default_rng(4).normal(scale=20.0, size=(8, 3))
    P = forward_kinematics(skeleton, R, root)
    P_mirror = forward_kinematics(skeleton, mirror_rotations(R, NAMES, lateral_axis),
                                  mirror_positions(root, None, lateral_axis))
    left, right = NAMES.index("LeftHand"), NAMES.index("RightHand")
    np.testing.assert_allclose(P_mirror[:, left], P[:, right] @ S, atol=1e-9)
    np.testing.assert_allclose(P_mirror[:, right], P[:, left] @ S, atol=1e-9)
    # Every joint; and mirroring the positions directly agrees with kinematics of the mirrored rotations.
    np.testing.assert_allclose(P_mirror, mirror_positions(P, NAMES, lateral_axis), atol=1e-9)
    assert np.abs(P_mirror[:, left] - P[:, left]).max() > 1.0  # the pose did change


def test_unpaired_sided_joint_and_bad_arguments() -> None:
    with pytest.raises(InputError, match="'LeftEye'"):
        mirror_permutation(["Head", "LeftEye"])
    with pytest.raises(ValueError, match="lateral axis"):
        reflection("w")
    with pytest.raises(ValueError, match="shape"):
        mirror_rotations(np.zeros((2, 3, 3, 3)), NAMES)
    with pytest.raises(ValueError, match="shape"):
        mirror_positions(np.zeros((2, 3, 3)), NAMES)
    root = np.array([[1.0, 2.0, 3.0]])
    np.testing.assert_array_equal(mirror_positions(root, None), [[-1.0, 2.0, 3.0]])


def test_mirror_with_the_projects_forward_kinematics() -> None:
    bones = symmetric_skeleton("x")
    names = [n for n, _, _ in bones]
    skeleton = Skeleton([Joint(n, names.index(p) if p else -1, np.asarray(o),
                               ["Zrotation", "Xrotation", "Yrotation"]) for n, p, o in bones])
    R = random_rotations(5, len(names), seed=7)
    root = np.random.default_rng(8).normal(scale=20.0, size=(5, 3))
    P = fk_from_rotations(skeleton, R, root)
    P_mirror = fk_from_rotations(skeleton, mirror_rotations(R, names), mirror_positions(root, None))
    np.testing.assert_allclose(P_mirror[:, names.index("LeftHand")],
                               P[:, names.index("RightHand")] @ reflection("x"), atol=1e-9)
