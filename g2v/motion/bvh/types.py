"""What a BVH file holds: joints in file order (Skeleton) and per-frame channel values (Motion).

Conventions: a joint's translation is its OFFSET, except that position channels, where a joint has them,
replace the matching OFFSET components (the MotionBuilder and Blender reading). Angles are in degrees and
rotation channels compose in the order listed (see g2v.motion.rotations).
"""
from __future__ import annotations

import difflib
from dataclasses import dataclass, field

import numpy as np

from g2v.motion.rotations import ORDERS, euler_to_matrix

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
_AXIS = {"X": 0, "Y": 1, "Z": 2}


@dataclass
class Joint:
    name: str
    parent: int  # index into Skeleton.joints, -1 for the root
    offset: np.ndarray  # (3,) translation from the parent, in the file's units
    channels: list[str] = field(default_factory=list)
    end_site: np.ndarray | None = None  # (3,) offset of the End Site child, if any


@dataclass
class Skeleton:
    """Joints in file order (depth-first, parents before children), which is also the channel order."""
    joints: list[Joint]

    # Nothing is cached: joints may be edited in place (mirroring, retargeting) and 100-odd joints are cheap.

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]


    @property
    def parents(self) -> np.ndarray:
        return np.array([j.parent for j in self.joints], dtype=int)

    @property
    def n_channels(self) -> int:
        return sum(len(j.channels) for j in self.joints)

    def index(self, name: str | int) -> int:
        if isinstance(name, (int, np.integer)):
            if not 0 <= name < len(self.joints):
                raise IndexError(f"joint index {name} out of range for {len(self.joints)} joints")
            return int(name)
        for i, j in enumerate(self.joints):
            if j.name == name:
                return i
        near = difflib.get_close_matches(name, self.names, n=3, cutoff=0.5)
        hint = f"; nearest: {', '.join(near)}" if near else ""
        raise KeyError(f"no joint named {name!r} in the skeleton ({len(self.joints)} joints){hint}")

    def channel_slice(self, j: int | str) -> slice:
        i = self.index(j)
        start = sum(len(k.channels) for k in self.joints[:i])
        return slice(start, start + len(self.joints[i].channels))

    def rotation_order(self, j: int | str) -> str:
        """Axis letters of the joint's rotation channels in file order, e.g. "ZXY"; "" if it has none."""
        return "".join(c[0] for c in self.joints[self.index(j)].channels if c in ROTATION_CHANNELS)

    def position_channels(self, j: int | str) -> str | None:
        """Axis letters of the joint's position channels in file order, e.g. "XYZ"; None if it has none."""
        axes = "".join(c[0] for c in self.joints[self.index(j)].channels if c in POSITION_CHANNELS)
        return axes or None

    def rotation_columns(self, j: int | str) -> np.ndarray:
        """Column indices (into a frame's values) of the joint's rotation channels, in file order."""
        sl = self.channel_slice(j)
        return np.array([sl.start + k for k, c in enumerate(self.joints[self.index(j)].channels)
                         if c in ROTATION_CHANNELS], dtype=int)

    def position_columns(self, j: int | str) -> tuple[np.ndarray, np.ndarray]:
        """(columns, axes): column indices of the joint's position channels and the axis (0-2) of each."""
        sl = self.channel_slice(j)
        chans = self.joints[self.index(j)].channels
        cols = [sl.start + k for k, c in enumerate(chans) if c in POSITION_CHANNELS]
        axes = [_AXIS[c[0]] for c in chans if c in POSITION_CHANNELS]
        return np.array(cols, dtype=int), np.array(axes, dtype=int)

    def local_translations(self, values: np.ndarray) -> np.ndarray:
        """(F, N, 3) per-frame translation of every joint from its parent: OFFSET, position channels applied."""
        values = np.asarray(values, dtype=np.float64)
        offsets = np.stack([j.offset for j in self.joints]).astype(np.float64)
        out = np.broadcast_to(offsets, (values.shape[0],) + offsets.shape).copy()
        for i in range(len(self.joints)):
            cols, axes = self.position_columns(i)
            if cols.size:
                out[:, i, axes] = values[:, cols]
        return out

    def local_rotations(self, values: np.ndarray, joints: list[str | int | None] | None = None) -> np.ndarray:
        """(F, J, 3, 3) local rotation of each joint from the rotation channels; identity where it has none.

        `joints` defaults to all, in file order; a None entry stands for a joint the skeleton lacks (a
        joint map's missing joint) and gets the identity too.
        """
        values = np.asarray(values, dtype=np.float64)
        idx = list(range(len(self.joints))) if joints is None else \
            [None if j is None else self.index(j) for j in joints]
        out = np.empty((values.shape[0], len(idx), 3, 3))
        for k, i in enumerate(idx):
            order = "" if i is None else self.rotation_order(i)
            if order in ORDERS:
                euler_to_matrix(values[:, self.rotation_columns(i)], order, out=out[:, k])
            elif not order:
                out[:, k] = np.eye(3)
            else:
                # One, two or repeated-axis rotation channels: compose elementary rotations in file order.
                R = np.broadcast_to(np.eye(3), (values.shape[0], 3, 3)).copy()
                for axis, col in zip(order, self.rotation_columns(i)):
                    R = R @ _axis_rotation(values[:, col], axis)
                out[:, k] = R
        return out

    def check_depth_first(self) -> None:
        """Raise ValueError unless the joint list is the depth-first order a BVH file writes."""
        children: list[list[int]] = [[] for _ in self.joints]
        roots = []
        for i, j in enumerate(self.joints):
            if j.parent < 0:
                roots.append(i)
            elif j.parent >= i:
                raise ValueError(f"joint {j.name!r} comes before its parent (index {j.parent})")
            else:
                children[j.parent].append(i)
        order: list[int] = []
        stack = list(reversed(roots))
        while stack:
            i = stack.pop()
            order.append(i)
            stack.extend(reversed(children[i]))
        if order != list(range(len(self.joints))):
            raise ValueError("joints are not in depth-first order (each joint's subtree must follow it)")


def _axis_rotation(deg: np.ndarray, axis: str) -> np.ndarray:
    """(F,) degrees about one axis -> (F, 3, 3)."""
    angles = np.zeros(deg.shape + (3,))
    angles[..., 0] = deg
    others = "".join(a for a in "XYZ" if a != axis)
    return euler_to_matrix(angles, axis + others)


@dataclass
class Motion:
    skeleton: Skeleton
    frame_time: float
    values: np.ndarray  # (F, C) float64, channels in file order

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    @property
    def n_frames(self) -> int:
        return int(self.values.shape[0])

    @property
    def duration(self) -> float:
        return self.n_frames * self.frame_time

    def rotations(self, joints: list[str | None] | None = None) -> np.ndarray:
        """(F, J, 3, 3) local rotations of `joints` (default: all, in file order; None entries: identity)."""
        return self.skeleton.local_rotations(self.values, joints)

    def root_positions(self) -> np.ndarray:
        """(F, 3) the root's translation per frame: its OFFSET with its position channels applied."""
        roots = [i for i, j in enumerate(self.skeleton.joints) if j.parent < 0]
        root = roots[0]
        offset = self.skeleton.joints[root].offset.astype(np.float64)
        out = np.broadcast_to(offset, (self.n_frames, 3)).copy()
        cols, axes = self.skeleton.position_columns(root)
        if cols.size:
            out[:, axes] = self.values[:, cols]
        return out
