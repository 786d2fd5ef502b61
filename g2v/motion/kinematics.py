"""Forward kinematics: local joint rotations and translations -> world joint positions, all frames at once.

World transform of joint j with parent p: G_j = G_p @ [L_j | t_j], so its position is
x_j = x_p + R_p @ t_j and its world rotation R_j = R_p @ L_j. The loop runs over joints only (parents come
before children in a BVH skeleton); every frame is handled in one vectorised step.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from g2v.motion.bvh.types import Skeleton


def _needed(skeleton: Skeleton, targets: list[int]) -> np.ndarray:
    """Boolean mask of the target joints and all their ancestors."""
    need = np.zeros(len(skeleton.joints), dtype=bool)
    for i in targets:
        while i >= 0 and not need[i]:
            need[i] = True
            i = skeleton.joints[i].parent
    return need


def _fk(parents: np.ndarray, local_rot: Callable[[int], np.ndarray], local_trans: Callable[[int], np.ndarray],
        need: np.ndarray) -> dict[int, np.ndarray]:
    """World positions {joint: (F, 3)} of the joints in `need` (with all their ancestors in it too).

    local_rot(j) -> (F, 3, 3) and local_trans(j) -> (F, 3) or (3,) give each joint's local transform. Each
    joint's arrays are kept contiguous on their own: slicing a joint out of an (F, N, ...) array strides
    through all of its memory for every joint, which costs far more than the arithmetic.
    """
    pos: dict[int, np.ndarray] = {}
    rot: dict[int, np.ndarray] = {}
    for j in np.flatnonzero(need):
        j = int(j)
        p = int(parents[j])
        t = np.asarray(local_trans(j), dtype=np.float64)
        L = np.ascontiguousarray(local_rot(j), dtype=np.float64)
        if p < 0:
            pos[j] = np.broadcast_to(t, (L.shape[0], 3)).copy()
            rot[j] = L
            continue
        if p >= j:
            raise ValueError(f"joint {j} comes before its parent {p}; FK needs parents first")
        if t.ndim == 1:
            pos[j] = pos[p] + rot[p] @ t  # (F, 3)
        else:
            pos[j] = pos[p] + (rot[p] @ t[:, :, None])[:, :, 0]
        rot[j] = rot[p] @ L  # (F, 3, 3)
    return pos


def forward_kinematics(skeleton: Skeleton, values: np.ndarray, joints: list[str] | None = None,
                       zero_root: bool = False) -> np.ndarray:
    """World positions (F, J, 3) of `joints` (default: all, file order) in the file's units.

    zero_root=True puts every root at the origin with no rotation, i.e. positions relative to the root and in
    its frame (how the features see the body: the released code zeroes root position and rotation).
    """
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 2 or values.shape[1] != skeleton.n_channels:
        raise ValueError(f"values must be (frames, {skeleton.n_channels}), got {values.shape}")
    targets = list(range(len(skeleton.joints))) if joints is None else [skeleton.index(j) for j in joints]
    need = _needed(skeleton, targets)
    parents = skeleton.parents
    F = values.shape[0]

    def local_rot(j: int) -> np.ndarray:
        if zero_root and parents[j] < 0:
            return np.broadcast_to(np.eye(3), (F, 3, 3))
        return skeleton.local_rotations(values, [j])[:, 0]

    def local_trans(j: int) -> np.ndarray:
        if zero_root and parents[j] < 0:
            return np.zeros(3)
        cols, axes = skeleton.position_columns(j)
        if cols.size == 0:
            return skeleton.joints[j].offset
        t = np.broadcast_to(skeleton.joints[j].offset.astype(np.float64), (F, 3)).copy()
        t[:, axes] = values[:, cols]
        return t

    pos = _fk(parents, local_rot, local_trans, need)
    return np.stack([pos[j] for j in targets], axis=1) if targets else np.zeros((F, 0, 3))


def fk_from_rotations(skeleton: Skeleton, local_rotations: np.ndarray, root_positions: np.ndarray) -> np.ndarray:
    """World positions (F, N, 3) of every joint from local rotations (F, N, 3, 3) and the root's (F, 3) position.

    Non-root joints translate by their OFFSET (any position channels they have in a file are not used here).
    """
    local_rotations = np.asarray(local_rotations, dtype=np.float64)
    N = len(skeleton.joints)
    if local_rotations.ndim != 4 or local_rotations.shape[1:] != (N, 3, 3):
        raise ValueError(f"local_rotations must be (frames, {N}, 3, 3), got {local_rotations.shape}")
    F = local_rotations.shape[0]
    root_positions = np.asarray(root_positions, dtype=np.float64)
    if root_positions.shape != (F, 3):
        raise ValueError(f"root_positions must be ({F}, 3), got {root_positions.shape}")
    parents = skeleton.parents
    pos = _fk(parents, lambda j: local_rotations[:, j],
              lambda j: root_positions if parents[j] < 0 else skeleton.joints[j].offset, np.ones(N, dtype=bool))
    return np.stack([pos[j] for j in range(N)], axis=1)
