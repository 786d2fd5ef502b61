"""A demo character (a rig): BVH skeleton, rotation order, rest pose, canonical joints, mirror convention.

A rig is data, defined by each corpus spec (`g2v.demo.specs`); this module holds what every rig shares.

- Joints are listed in BVH hierarchy order (depth first). The root has three position channels and the
  rotation channels; every other joint only the rotation channels, all in the rig's `rotation_order`
  (e.g. "ZXY": channels ``Zrotation Xrotation Yrotation`` and R = Rz @ Rx @ Ry, angles in degrees).
  The rest of the project reads the order from the written file, joint by joint, as for any corpus.
- Poses are per-joint Euler angles in degrees, in the rig's channel order.
- Offsets are in centimetres in a T-pose; Y is up, the character faces +Z, and the lateral axis
  (`lateral_axis`, X in both specs) runs from its right side to its left. Left and right offsets are
  exact mirror images (the lateral coordinate negated), so mirroring the character is a reflection of
  that axis. Under that reflection a rotation about the lateral axis keeps its angle and rotations about
  the two other axes change sign, whatever the order (`mirror_angles`).
- `canonical` names, for each of the project's 15 canonical joints, the rig joint that supplies it (None
  where the rig has none): the built-in joint map `joint_map` must make the same choice, and the
  planted-gesture detector (`g2v.demo.relation`) reads it from relation.json.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from g2v.motion.bvh.types import Joint, Skeleton
from g2v.motion.rotations import ORDERS

Angles = tuple[float, float, float]


@dataclass(frozen=True)
class RigJoint:
    """One joint of a rig: its parent (None for the root), offset, and End Site if a leaf."""

    name: str
    parent: str | None
    offset: tuple[float, float, float]
    end_site: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class Rig:
    """A demo character. `rest`: absolute angles of the centre and right joints not at zero (left mirrored)."""

    name: str
    joints: tuple[RigJoint, ...]
    rotation_order: str
    rest: Mapping[str, Angles]
    canonical: Mapping[str, str | None]
    joint_map: str
    right: str                 # what marks a right-side joint's name ("Right", "b_r_") ...
    left: str                  # ... and the same place in its left twin's name ("Left", "b_l_")
    hips_height: float         # root height above the floor in the rest pose, cm
    lateral_axis: str = "X"

    def __post_init__(self) -> None:
        if self.rotation_order not in ORDERS:
            raise ValueError(f"rig {self.name}: rotation order {self.rotation_order!r} is not one of {ORDERS}")
        names = [j.name for j in self.joints]
        if len(set(names)) != len(names) or self.joints[0].parent is not None:
            raise ValueError(f"rig {self.name}: joint names must be unique and the first joint the root")
        unknown = sorted({n for n in self.rest if n not in names}
                         | {s for s in self.canonical.values() if s is not None and s not in names})
        if unknown:
            raise ValueError(f"rig {self.name}: rest pose or canonical map names unknown joints {unknown}")

    @property
    def root(self) -> str:
        return self.joints[0].name

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def rotation_channels(self) -> tuple[str, ...]:
        return tuple(f"{axis}rotation" for axis in self.rotation_order)

    @property
    def root_channels(self) -> tuple[str, ...]:
        return ("Xposition", "Yposition", "Zposition") + self.rotation_channels

    @property
    def mirror_signs(self) -> np.ndarray:
        """Per angle (channel order): +1 for the rotation about the lateral axis, -1 for the two others."""
        return np.array([1.0 if axis == self.lateral_axis else -1.0 for axis in self.rotation_order])

    def skeleton(self) -> Skeleton:
        """The rig as a BVH skeleton (joints in file order)."""
        index = {j.name: i for i, j in enumerate(self.joints)}
        return Skeleton([
            Joint(name=j.name, parent=-1 if j.parent is None else index[j.parent],
                  offset=np.array(j.offset, dtype=np.float64),
                  channels=list(self.root_channels if j.parent is None else self.rotation_channels),
                  end_site=None if j.end_site is None else np.array(j.end_site, dtype=np.float64))
            for j in self.joints])

    def twin(self, name: str) -> str:
        """The left twin of a right-side joint (a centre or left joint is returned unchanged)."""
        return name.replace(self.right, self.left) if self.right in name else name

    def mirror_angles(self, angles: np.ndarray) -> np.ndarray:
        """Euler angles (..., 3) of a right joint -> those of its left twin (the lateral axis reflected)."""
        return np.asarray(angles, dtype=np.float64) * self.mirror_signs

    def with_left_side(self, right_and_centre: Mapping[str, Angles | np.ndarray]) -> dict[str, np.ndarray]:
        """Complete a pose given for the centre and right joints with the mirrored left joints."""
        pose = {name: np.asarray(a, dtype=np.float64) for name, a in right_and_centre.items()}
        for name, angles in list(pose.items()):
            if self.right in name:
                pose[self.twin(name)] = self.mirror_angles(angles)
        return pose

    def rest_pose(self) -> dict[str, np.ndarray]:
        """Absolute angles of every joint not at zero in the rest pose, both sides."""
        return self.with_left_side(self.rest)

    def canonical_rest(self) -> dict[str, dict]:
        """relation.json's view of the rig: canonical joint -> {"joint", "order", "rest"} (None where absent)."""
        out = {}
        for canonical, joint in self.canonical.items():
            if joint is None:
                out[canonical] = {"joint": None, "order": None, "rest": None}
            else:
                rest = self.rest_pose().get(joint, np.zeros(3))
                out[canonical] = {"joint": joint, "order": self.rotation_order, "rest": [float(a) for a in rest]}
        return out


def mirrored(joints: list[RigJoint], right: str, left: str, axis: int = 0) -> list[RigJoint]:
    """The left twins of right-side joints: names swapped, offsets reflected along the lateral axis."""
    def name(n: str | None) -> str | None:
        return None if n is None else n.replace(right, left)

    def flip(v: tuple[float, float, float] | None) -> tuple[float, float, float] | None:
        if v is None:
            return None
        out = list(v)
        out[axis] = -out[axis]
        return (out[0], out[1], out[2])

    return [RigJoint(name(j.name), name(j.parent), flip(j.offset), flip(j.end_site))  # type: ignore[arg-type]
            for j in joints]
