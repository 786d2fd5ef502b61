"""Our writer and forward kinematics agree with Blender's own BVH importer (skipped without `bpy`).

Blender is an independent reading of the format: if it places every joint where our FK does, then the
files we write mean what we think (rotation orders, intrinsic composition, offsets, position channels).
"""
from __future__ import annotations

import numpy as np

from g2v.motion.bvh.read import read_bvh
from g2v.motion.bvh.types import Joint, Skeleton
from g2v.motion.bvh.write import write_bvh
from g2v.motion.kinematics import forward_kinematics
from g2v.motion.rotations import ORDERS

from blender import AXES, blender_positions, require_bpy


def _skeleton() -> Skeleton:
    """A root and two branches whose joints use all six rotation orders, offsets in cm."""
    def rot(order: str) -> list[str]:
        return [f"{a}rotation" for a in order]

    return Skeleton([
        Joint("Hips", -1, np.array([2.0, 95.0, -1.0]), ["Xposition", "Yposition", "Zposition"] + rot("ZXY")),
        Joint("Spine", 0, np.array([0.0, 12.0, 1.0]), rot("XYZ")),
        Joint("Neck", 1, np.array([0.5, 20.0, -2.0]), rot("XZY")),
        Joint("Head", 2, np.array([0.0, 9.0, 3.0]), rot("YXZ"), end_site=np.array([0.0, 15.0, 0.0])),
        Joint("RightArm", 1, np.array([-15.0, 18.0, 0.0]), rot("YZX")),
        Joint("RightForeArm", 4, np.array([-27.0, 0.0, 2.0]), rot("ZYX")),
        Joint("RightHand", 5, np.array([-24.0, 1.0, 0.0]), rot("ZXY"), end_site=np.array([-8.0, 0.0, 0.0])),
    ])


def test_blender_import_matches_our_fk(tmp_path):
    require_bpy()
    sk = _skeleton()
    assert {sk.rotation_order(j) for j in range(len(sk.joints))} == set(ORDERS)
    rng = np.random.default_rng(0)
    F = 6
    values = rng.uniform(-170, 170, (F, sk.n_channels))
    values[:, :3] = [[2.0, 95.0, -1.0]] + rng.normal(0, 10, (F, 3))
    path = tmp_path / "orders.bvh"
    write_bvh(path, sk, 1 / 30, values)
    motion = read_bvh(path)
    ours = forward_kinematics(motion.skeleton, motion.values) @ AXES.T  # (F, J, 3) cm, Blender's axes
    theirs = blender_positions(path, sk.names, F)
    np.testing.assert_allclose(theirs, ours, atol=0.1, err_msg="Blender and our FK disagree (cm)")
