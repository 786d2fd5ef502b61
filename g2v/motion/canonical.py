"""Between a corpus skeleton and the model's frame: 15 canonical joints' local rotations (F, 15, 3, 3).

Real and generated motion go through the same functions, so the metrics compare like with like: positions come
from forward kinematics of the corpus skeleton where only the 15 canonical joints rotate, the root stays at the
origin with no rotation (as the released code zeroes it), and every other joint keeps its rest rotation.
"""
from __future__ import annotations

import numpy as np

from g2v.motion.bvh.types import Skeleton
from g2v.motion.kinematics import fk_from_rotations
from g2v.motion.skeleton import JointMap

FEATURE_DIM = 15 * 9


def features_from_rotations(R15: np.ndarray) -> np.ndarray:
    """(F, 15, 3, 3) -> (F, 135): row-major matrices, joints in canonical order."""
    return R15.reshape(R15.shape[0], -1)


def rotations_from_features(x: np.ndarray) -> np.ndarray:
    """(F, 135) -> (F, 15, 3, 3), not yet projected onto SO(3)."""
    return x.reshape(x.shape[0], 15, 3, 3)


def full_local_rotations(skeleton: Skeleton, joint_map: JointMap, R15: np.ndarray) -> np.ndarray:
    """(F, N, 3, 3) for the whole skeleton: canonical joints from R15, every other joint the identity."""
    n = len(skeleton.joints)
    out = np.broadcast_to(np.eye(3), (R15.shape[0], n, 3, 3)).copy()
    index = joint_map.source_indices(skeleton.names)
    present = index >= 0
    out[:, index[present]] = R15[:, present]
    return out


def canonical_positions(skeleton: Skeleton, joint_map: JointMap, R15: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """World positions (F, J, 3), in the file's units, of the canonical joints the skeleton has."""
    local = full_local_rotations(skeleton, joint_map, R15)
    world = fk_from_rotations(skeleton, local, np.zeros((R15.shape[0], 3)))  # (F, N, 3)
    index = joint_map.source_indices(skeleton.names)
    present = index >= 0
    names = [c for c, ok in zip(joint_map.canonical, present) if ok]
    return world[:, index[present]], names
