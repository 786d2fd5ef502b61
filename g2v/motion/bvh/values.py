"""Channel values from local rotations: the way back from Skeleton.local_rotations, for writing a BVH file."""
from __future__ import annotations

import numpy as np

from g2v.motion.bvh.types import Skeleton
from g2v.motion.rotations import ORDERS, matrix_to_euler, project_to_so3, unwrap_euler


def values_from_rotations(skeleton: Skeleton, rotations: dict[str, np.ndarray], base: np.ndarray,
                          root_positions: np.ndarray | None = None) -> np.ndarray:
    """Channel values (F, C) whose rotation channels hold `rotations` (name -> (F, 3, 3) local matrices).

    Joints not in `rotations` keep `base` ((C,) rest or reference pose, or (F, C)). Matrices are projected
    onto SO(3), turned into Euler angles in each joint's own order and unwrapped over time so that players
    show no flips. `root_positions` (F, 3), if given, fill the root's position channels.
    """
    base = np.asarray(base, dtype=np.float64)
    if rotations:
        n_frames = np.shape(next(iter(rotations.values())))[0]
    elif root_positions is not None:
        n_frames = np.shape(root_positions)[0]
    elif base.ndim == 2:
        n_frames = base.shape[0]
    else:
        raise ValueError("cannot tell the frame count: give rotations, root_positions or a (F, C) base")
    C = skeleton.n_channels
    if base.shape not in ((C,), (n_frames, C)):
        raise ValueError(f"base must be ({C},) or ({n_frames}, {C}), got {base.shape}")
    out = np.broadcast_to(base, (n_frames, C)).copy()
    for name, R in rotations.items():
        R = np.asarray(R, dtype=np.float64)
        if R.shape != (n_frames, 3, 3):
            raise ValueError(f"rotations[{name!r}] must be ({n_frames}, 3, 3), got {R.shape}")
        order = skeleton.rotation_order(name)
        if order not in ORDERS:
            raise ValueError(f"joint {name!r} has rotation channels {order!r}; need three distinct axes")
        angles = unwrap_euler(matrix_to_euler(project_to_so3(R), order), order)
        out[:, skeleton.rotation_columns(name)] = angles
    if root_positions is not None:
        root_positions = np.asarray(root_positions, dtype=np.float64)
        if root_positions.shape != (n_frames, 3):
            raise ValueError(f"root_positions must be ({n_frames}, 3), got {root_positions.shape}")
        root = next(i for i, j in enumerate(skeleton.joints) if j.parent < 0)
        cols, axes = skeleton.position_columns(root)
        if cols.size == 0:
            raise ValueError(f"root joint {skeleton.joints[root].name!r} has no position channels")
        out[:, cols] = root_positions[:, axes]
    return out
