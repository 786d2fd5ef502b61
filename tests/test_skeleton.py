"""Joint maps: built-in maps against real and typed-out corpus skeletons, errors, selection."""
from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from g2v.errors import InputError, ParamError
from g2v.motion.bvh.read import read_bvh
from g2v.motion.skeleton import (CANONICAL_JOINTS, JOINT_MAPS, MissingJointWarning, guess_joint_map,
                                 resolve_joint_map, rotations_by_source_name, select_rotations)

from conftest import SHARED_DATA
CMU_BVH = SHARED_DATA / "cmu" / "example.bvh"

# Joint names of the GENEA 2022-23 (Talking With Hands) skeleton's upper body, as in its BVH files.
TWH_NAMES = ["b_root", "b_l_upleg", "b_l_leg", "b_r_upleg", "b_r_leg", "b_spine0", "b_spine1",
             "b_spine2", "b_spine3", "b_neck0", "b_head", "b_r_shoulder", "b_r_arm", "b_r_arm_twist",
             "b_r_forearm", "b_r_wrist_twist", "b_r_wrist", "b_l_shoulder", "b_l_arm", "b_l_arm_twist",
             "b_l_forearm", "b_l_wrist_twist", "b_l_wrist"]
TRINITY_NAMES = ["Hips", *CANONICAL_JOINTS[:7], "RightShoulder", "RightArm", "RightForeArm", "RightHand",
                 "RightHandThumb1", "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LeftUpLeg"]
TRINITY_NAMES = list(dict.fromkeys(TRINITY_NAMES))


def cmu_names() -> list[str]:
    if not CMU_BVH.exists():
        pytest.skip("shared data folder is absent")
    text = CMU_BVH.read_text()
    return re.findall(r"^\s*(?:ROOT|JOINT)\s+(\S+)", text, flags=re.MULTILINE)


def random_rotations(shape: tuple[int, ...], seed: int) -> np.ndarray:
    n = int(np.prod(shape))
    return Rotation.random(n, random_state=seed).as_matrix().reshape(shape + (3, 3))


def test_canonical_joints_are_the_papers_fifteen_in_order() -> None:
    assert CANONICAL_JOINTS == ("Spine", "Spine1", "Spine2", "Spine3", "Neck", "Neck1", "Head",
                                "RightShoulder", "RightArm", "RightForeArm", "RightHand",
                                "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand")
    for name, mapping in JOINT_MAPS.items():
        assert tuple(mapping) == CANONICAL_JOINTS, name


def test_trinity_map_is_identity_and_silent() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        jm = resolve_joint_map(TRINITY_NAMES, "trinity")
    assert jm.source == CANONICAL_JOINTS and jm.missing == ()
    assert list(jm.source_indices(TRINITY_NAMES)) == [TRINITY_NAMES.index(n) for n in CANONICAL_JOINTS]


def test_twh_map_marks_neck1_missing() -> None:
    with pytest.warns(MissingJointWarning, match="Neck1"):
        jm = resolve_joint_map(TWH_NAMES, "twh")
    assert jm.missing == ("Neck1",)
    assert dict(zip(jm.canonical, jm.source))["RightHand"] == "b_r_wrist"
    assert dict(zip(jm.canonical, jm.source))["LeftForeArm"] == "b_l_forearm"


def test_cmu_map_on_the_real_cmu_skeleton() -> None:
    names = cmu_names()
    assert guess_joint_map(names) == "cmu"
    with pytest.warns(MissingJointWarning, match="Spine3"):
        jm = resolve_joint_map(names, "cmu", path=CMU_BVH)
    assert jm.missing == ("Spine3",)
    # Chain position, not name: the first joint above the hips supplies canonical Spine.
    assert dict(zip(jm.canonical, jm.source))["Spine"] == "LowerBack"
    index = jm.source_indices(names)
    assert names[index[CANONICAL_JOINTS.index("Neck1")]] == "Neck1"
    assert index[CANONICAL_JOINTS.index("Spine3")] == -1


def test_guess_joint_map() -> None:
    assert guess_joint_map(TRINITY_NAMES) == "trinity"
    assert guess_joint_map(TWH_NAMES) == "twh"
    with pytest.raises(InputError, match="no built-in joint map"):
        guess_joint_map(["root", "pelvis", "chest"], path="odd.bvh")


def test_missing_source_joint_names_it_and_suggests_close_names() -> None:
    names = cmu_names()
    with pytest.raises(InputError) as err:
        resolve_joint_map(names, "trinity", path=CMU_BVH)
    message = str(err.value)
    assert message.startswith(str(CMU_BVH))
    assert "'Spine2'" in message and "'Spine1'" in message  # the joint, and a close name the file has


def test_user_dict_overrides_and_defaults_to_canonical_names() -> None:
    names = [n if n != "Neck1" else "NeckUpper" for n in TRINITY_NAMES]
    jm = resolve_joint_map(names, {"Neck1": "NeckUpper"})
    assert jm.name == "custom" and jm.missing == ()
    assert jm.source[CANONICAL_JOINTS.index("Neck1")] == "NeckUpper"
    assert jm.source[CANONICAL_JOINTS.index("Head")] == "Head"
    with pytest.warns(MissingJointWarning, match="Neck1"):
        jm = resolve_joint_map(names, {"Neck1": None})
    assert jm.missing == ("Neck1",)


@pytest.mark.parametrize("spec, match", [
    ("genea", "unknown joint map"),
    ({"Pelvis": "Hips"}, "not canonical joints"),
    ({"Spine": "Spine1"}, "both"),
    ({"Spine": 3}, "joint name or null"),
])
def test_bad_specs_are_param_errors(spec: object, match: str) -> None:
    with pytest.raises(ParamError, match=match):
        resolve_joint_map(TRINITY_NAMES, spec)  # type: ignore[arg-type]


def test_select_rotations_gathers_and_fills_identity() -> None:
    R_all = random_rotations((4, len(TWH_NAMES)), seed=0)
    with pytest.warns(MissingJointWarning):
        jm = resolve_joint_map(TWH_NAMES, "twh")
    R = select_rotations(R_all, TWH_NAMES, jm)
    assert R.shape == (4, 15, 3, 3)
    for c, src in zip(jm.canonical, jm.source):
        expected = np.broadcast_to(np.eye(3), (4, 3, 3)) if src is None else R_all[:, TWH_NAMES.index(src)]
        np.testing.assert_array_equal(R[:, CANONICAL_JOINTS.index(c)], expected)
    back = rotations_by_source_name(R, jm)
    assert set(back) == {s for s in jm.source if s is not None}
    np.testing.assert_array_equal(back["b_l_wrist"], R_all[:, TWH_NAMES.index("b_l_wrist")])
    with pytest.raises(ValueError, match="shape"):
        select_rotations(R_all[:, :-1], TWH_NAMES, jm)


def test_select_rotations_on_real_cmu_channels() -> None:
    """Known answer: canonical Spine1 of the CMU clip is its 'Spine' joint's Euler channels as a matrix."""
    names = cmu_names()
    lines = CMU_BVH.read_text().splitlines()
    channel_counts = [int(line.split()[1]) for line in lines if line.strip().startswith("CHANNELS")]
    start = next(i for i, line in enumerate(lines) if line.startswith("Frame Time")) + 1
    values = np.array([[float(v) for v in line.split()] for line in lines[start:] if line.strip()])
    offsets = np.concatenate([[0], np.cumsum(channel_counts)])
    # Every joint's last three channels are Zrotation Yrotation Xrotation in this file.
    R_all = np.stack([Rotation.from_euler("ZYX", values[:, o + c - 3:o + c], degrees=True).as_matrix()
                      for o, c in zip(offsets[:-1], channel_counts)], axis=1)
    with pytest.warns(MissingJointWarning):
        jm = resolve_joint_map(names, "cmu")
    R = select_rotations(R_all, names, jm)
    # The project's reader gives the same joints and rotations.
    motion = read_bvh(CMU_BVH)
    assert motion.skeleton.names == names
    np.testing.assert_allclose(select_rotations(motion.rotations(), names, jm), R, atol=1e-12)
    np.testing.assert_allclose(R[:, CANONICAL_JOINTS.index("Spine1")], R_all[:, names.index("Spine")])
    np.testing.assert_allclose(R[:, CANONICAL_JOINTS.index("Spine")], R_all[:, names.index("LowerBack")])
    assert np.abs(R[:, CANONICAL_JOINTS.index("Spine")] - np.eye(3)).max() > 0.05  # LowerBack does move
