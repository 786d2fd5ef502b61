"""Forward kinematics: local joint rotations and translations -> world joint positions, all frames at once.

World transform of joint j with parent p: G_j = G_p @ [L_j | t_j], so its position is
x_j = x_p + R_p @ t_j and its world rotation R_j = R_p @ L_j. The loop runs over joints only (parents come
before children in a BVH skeleton); every frame is handled in one vectorised step.
"""
from __future__ import annotations

import numpy as np

from g2v.motion.bvh import Skeleton


def _needed(skeleton: Skeleton, targets: list[int]) -> np.ndarray:
    """Boolean mask of the target joints and all their ancestors."""
    need = np.zeros(len(skeleton.joints), dtype=bool)
    for i in targets:
        while i >= 0 and not need[i]:
            need[i] = True
            i = skeleton.joints[i].parent
    return need


def _fk(parents: np.ndarray, local_rot: np.ndarray, local_trans: np.ndarray,
        need: np.ndarray) -> np.ndarray:
    """local_rot (F, N, 3, 3), local_trans (F, N, 3) or (N, 3) -> world positions (F, N, 3).

    Joints outside `need` are left as NaN so that using one by mistake cannot pass silently.
    """
    F, N = local_rot.shape[:2]
    pos = np.full((F, N, 3), np.nan)
    world_rot = np.empty((F, N, 3, 3))
    per_frame = local_trans.ndim == 3
    for j in range(N):
        if not need[j]:
            continue
        t = local_trans[:, j] if per_frame else local_trans[j]
        p = parents[j]
        if p < 0:
            pos[:, j] = t
            world_rot[:, j] = local_rot[:, j]
        else:
            if p >= j:
                raise ValueError(f"joint {j} comes before its parent {p}; FK needs parents first")
            pos[:, j] = pos[:, p] + np.einsum("fab,fb->fa", world_rot[:, p], np.broadcast_to(t, (F, 3)))
            world_rot[:, j] = world_rot[:, p] @ local_rot[:, j]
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
    F, N = values.shape[0], len(skeleton.joints)
    local_rot = np.empty((F, N, 3, 3))
    idx = np.flatnonzero(need)
    local_rot[:, idx] = skeleton.local_rotations(values, [int(i) for i in idx])
    trans = skeleton.local_translations(values)
    parents = skeleton.parents
    if zero_root:
        roots = parents < 0
        local_rot[:, roots] = np.eye(3)
        trans[:, roots] = 0.0
    return _fk(parents, local_rot, trans, need)[:, targets]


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
    trans = np.broadcast_to(np.stack([j.offset for j in skeleton.joints]).astype(np.float64), (F, N, 3)).copy()
    parents = skeleton.parents
    trans[:, parents < 0] = root_positions[:, None, :]
    return _fk(parents, local_rotations, trans, np.ones(N, dtype=bool))
