"""The demo character: a Trinity-like skeleton and its relaxed rest pose.

Conventions (they are the ones the rest of the project assumes for Trinity-style data):

- Joint names are Trinity's, so the built-in ``trinity`` joint map selects the 15 canonical joints.
- Offsets are in centimetres in a T-pose: Y is up, the character faces +Z, and its LEFT side is at +X.
  Left and right offsets are exact mirror images (x negated), so mirroring the character is a
  reflection of x.
- ``Hips`` has the channels ``Xposition Yposition Zposition Zrotation Xrotation Yrotation``, every other
  joint ``Zrotation Xrotation Yrotation`` (R = Rz @ Rx @ Ry, angles in degrees).
- Poses are written as per-joint Euler angles (z, x, y) in degrees, in that channel order. Under the
  x-reflection a rotation Rz(a) Rx(b) Ry(c) becomes Rz(-a) Rx(b) Ry(-c), so a left joint's angles are
  its right twin's with z and y negated (`mirror_angles`).

The rest pose (`rest_pose`) lets the arms hang down by the sides with the elbows slightly bent and the
fingers slightly curled, the way people stand while talking.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from g2v.motion.bvh import Joint, Skeleton

ROOT = "Hips"
ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
JOINT_CHANNELS = ("Zrotation", "Xrotation", "Yrotation")
ROTATION_ORDER = "ZXY"

# Height of the Hips above the floor in the rest pose (the legs' lengths add up to it).
HIPS_HEIGHT_CM = 92.0


@dataclass(frozen=True)
class RigJoint:
    """One joint of the demo skeleton: its parent (None for the root), offset, and End Site if a leaf."""

    name: str
    parent: str | None
    offset: tuple[float, float, float]
    end_site: tuple[float, float, float] | None = None


def _right_side() -> list[RigJoint]:
    """The right arm and leg; the left ones are their x-mirror."""
    return [
        RigJoint("RightShoulder", "Spine3", (-3.5, 8.0, 0.0)),
        RigJoint("RightArm", "RightShoulder", (-14.0, 0.0, 0.0)),
        RigJoint("RightForeArm", "RightArm", (-28.0, 0.0, 0.0)),
        RigJoint("RightHand", "RightForeArm", (-25.0, 0.0, 0.0)),
        RigJoint("RightHandThumb1", "RightHand", (-3.0, -1.0, 3.0), end_site=(-4.0, 0.0, 2.5)),
        RigJoint("RightHandIndex1", "RightHand", (-9.0, 0.0, 2.0)),
        RigJoint("RightHandIndex2", "RightHandIndex1", (-4.0, 0.0, 0.0), end_site=(-3.0, 0.0, 0.0)),
        RigJoint("RightUpLeg", ROOT, (-9.0, 0.0, 0.0)),
        RigJoint("RightLeg", "RightUpLeg", (0.0, -43.0, 0.0)),
        RigJoint("RightFoot", "RightLeg", (0.0, -42.0, 0.0), end_site=(0.0, -7.0, 14.0)),
    ]


def _mirror(j: RigJoint) -> RigJoint:
    def name(n: str | None) -> str | None:
        return None if n is None else n.replace("Right", "Left")

    def flip(v: tuple[float, float, float] | None) -> tuple[float, float, float] | None:
        return None if v is None else (-v[0], v[1], v[2])

    return RigJoint(name(j.name), name(j.parent), flip(j.offset), flip(j.end_site))  # type: ignore[arg-type]


def rig_joints() -> tuple[RigJoint, ...]:
    """All joints in BVH hierarchy order (depth first: spine and head, right arm, left arm, legs)."""
    spine = [
        RigJoint(ROOT, None, (0.0, 0.0, 0.0)),
        RigJoint("Spine", ROOT, (0.0, 7.0, 0.0)),
        RigJoint("Spine1", "Spine", (0.0, 10.0, 0.0)),
        RigJoint("Spine2", "Spine1", (0.0, 10.0, 0.0)),
        RigJoint("Spine3", "Spine2", (0.0, 10.0, 0.0)),
        RigJoint("Neck", "Spine3", (0.0, 12.0, 0.0)),
        RigJoint("Neck1", "Neck", (0.0, 5.0, 0.0)),
        RigJoint("Head", "Neck1", (0.0, 6.0, 0.0), end_site=(0.0, 15.0, 0.0)),
    ]
    right = _right_side()
    right_arm = [j for j in right if "Leg" not in j.name and "Foot" not in j.name]
    right_leg = [j for j in right if j not in right_arm]
    return tuple(spine + right_arm + [_mirror(j) for j in right_arm]
                 + right_leg + [_mirror(j) for j in right_leg])


def demo_skeleton() -> Skeleton:
    """The demo character as a BVH skeleton (joints in file order)."""
    joints = rig_joints()
    index = {j.name: i for i, j in enumerate(joints)}
    return Skeleton([
        Joint(name=j.name, parent=-1 if j.parent is None else index[j.parent],
              offset=np.array(j.offset, dtype=np.float64),
              channels=list(ROOT_CHANNELS if j.parent is None else JOINT_CHANNELS),
              end_site=None if j.end_site is None else np.array(j.end_site, dtype=np.float64))
        for j in joints])


def mirror_angles(zxy: np.ndarray) -> np.ndarray:
    """Euler angles (..., 3) as (z, x, y) of a right joint -> those of its left twin (x reflected)."""
    zxy = np.asarray(zxy, dtype=np.float64)
    return zxy * np.array([-1.0, 1.0, -1.0])


def with_left_side(right_and_centre: dict[str, tuple[float, float, float]]) -> dict[str, np.ndarray]:
    """Complete a pose given for the centre and right joints with the mirrored left joints."""
    pose = {name: np.asarray(a, dtype=np.float64) for name, a in right_and_centre.items()}
    for name, angles in list(pose.items()):
        if name.startswith("Right"):
            pose[name.replace("Right", "Left")] = mirror_angles(angles)
    return pose


def rest_pose() -> dict[str, np.ndarray]:
    """Euler angles (z, x, y) in degrees of every joint that is not at zero in the rest pose."""
    return with_left_side({
        # Upper arm hangs down and a little out; elbow bent forward; fingers curled.
        "RightArm": (78.0, 0.0, 4.0),
        "RightForeArm": (0.0, 0.0, 18.0),
        "RightHand": (0.0, -10.0, 4.0),
        "RightHandIndex1": (0.0, 0.0, 12.0),
        "RightHandIndex2": (0.0, 0.0, 15.0),
        "RightHandThumb1": (0.0, 0.0, 10.0),
        "Neck": (0.0, 3.0, 0.0),
        "Head": (0.0, -3.0, 0.0),
    })
