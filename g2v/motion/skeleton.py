"""The paper's 15 upper-body joints, and how each corpus names them.

Gesture2Vec represents a frame as the local rotations of 15 joints (Spine .. LeftHand). Corpora name
those joints differently and some lack one or two of them; a *joint map* says, for each canonical
joint, which joint of the corpus's skeleton supplies its rotation, or that none does (the canonical
joint then gets the identity rotation).

Built-in maps, and the choices behind them:

- ``trinity``: Trinity Speech-Gesture / GENEA 2020 and ZEGGS use the canonical names themselves.
- ``beat``: BEAT's 75-joint skeleton also uses the canonical names; kept as its own entry so that a
  params file can say which corpus it means.
- ``twh``: Talking With Hands / GENEA 2022-23 (``b_`` names). ``b_spine0..3`` are the four spine
  joints, ``b_neck0`` is Neck and ``b_head`` Head; the skeleton has one neck joint, so Neck1 is
  missing. ``b_r_wrist`` is the hand. The twist joints between arm, forearm and wrist
  (``b_r_arm_twist``, ``b_r_wrist_twist``) have no canonical counterpart, so their roll about the
  bone is not carried over.
- ``cmu``: CMU cgspeed conversions. Their chain above the hips is LowerBack -> Spine -> Spine1 ->
  Neck, one joint shorter than the canonical Spine -> Spine1 -> Spine2 -> Spine3 -> Neck. The map
  follows the chain position rather than the name (Spine <- LowerBack, Spine1 <- Spine,
  Spine2 <- Spine1) and marks Spine3, the joint under the neck, as missing: matching by name instead
  would drop LowerBack, whose rotation is real (up to 15 degrees in the example clip), and bend the
  whole upper body.
"""
from __future__ import annotations

import difflib
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from g2v.errors import InputError, ParamError

CANONICAL_JOINTS: tuple[str, ...] = (
    "Spine", "Spine1", "Spine2", "Spine3", "Neck", "Neck1", "Head",
    "RightShoulder", "RightArm", "RightForeArm", "RightHand",
    "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand",
)

_IDENTITY_MAP: dict[str, str | None] = {name: name for name in CANONICAL_JOINTS}

JOINT_MAPS: dict[str, dict[str, str | None]] = {
    "trinity": dict(_IDENTITY_MAP),
    "beat": dict(_IDENTITY_MAP),
    "twh": {
        "Spine": "b_spine0", "Spine1": "b_spine1", "Spine2": "b_spine2", "Spine3": "b_spine3",
        "Neck": "b_neck0", "Neck1": None, "Head": "b_head",
        "RightShoulder": "b_r_shoulder", "RightArm": "b_r_arm",
        "RightForeArm": "b_r_forearm", "RightHand": "b_r_wrist",
        "LeftShoulder": "b_l_shoulder", "LeftArm": "b_l_arm",
        "LeftForeArm": "b_l_forearm", "LeftHand": "b_l_wrist",
    },
    "cmu": {
        "Spine": "LowerBack", "Spine1": "Spine", "Spine2": "Spine1", "Spine3": None,
        "Neck": "Neck", "Neck1": "Neck1", "Head": "Head",
        "RightShoulder": "RightShoulder", "RightArm": "RightArm",
        "RightForeArm": "RightForeArm", "RightHand": "RightHand",
        "LeftShoulder": "LeftShoulder", "LeftArm": "LeftArm",
        "LeftForeArm": "LeftForeArm", "LeftHand": "LeftHand",
    },
}

DEFAULT_JOINT_MAP = "trinity"


class MissingJointWarning(UserWarning):
    """A canonical joint has no source joint and will be the identity rotation."""


@dataclass(frozen=True)
class JointMap:
    """A joint map resolved against one skeleton: canonical joint i comes from source[i]."""

    name: str                        # built-in map name, or "custom" for a params.yaml dict
    canonical: tuple[str, ...]       # always CANONICAL_JOINTS
    source: tuple[str | None, ...]   # source joint name per canonical joint; None = missing
    missing: tuple[str, ...]         # canonical joints with no source joint

    def source_indices(self, skeleton_names: Sequence[str]) -> np.ndarray:
        """Index of each canonical joint's source in `skeleton_names`; -1 where missing."""
        position = {name: i for i, name in enumerate(skeleton_names)}
        return np.array([position[s] if s is not None else -1 for s in self.source], dtype=np.int64)


def _spec_to_dict(spec: str | Mapping[str, str | None]) -> tuple[str, dict[str, str | None]]:
    """Turn a map name or a params.yaml dict into (name, full canonical -> source dict)."""
    if isinstance(spec, str):
        if spec not in JOINT_MAPS:
            raise ParamError(f"unknown joint map {spec!r}; expected one of {sorted(JOINT_MAPS)} "
                             "or a dict of canonical joint -> source joint name")
        return spec, dict(JOINT_MAPS[spec])
    unknown = [key for key in spec if key not in CANONICAL_JOINTS]
    if unknown:
        raise ParamError(f"joint map keys {unknown} are not canonical joints; expected names from "
                         f"{list(CANONICAL_JOINTS)}")
    # Joints a user dict leaves out keep their canonical name: most skeletons differ in a few names only.
    mapping = dict(_IDENTITY_MAP)
    for key, value in spec.items():
        if value is not None and not isinstance(value, str):
            raise ParamError(f"joint map entry {key!r} must be a joint name or null, got {value!r}")
        mapping[key] = value
    return "custom", mapping


def resolve_joint_map(skeleton_names: Sequence[str], spec: str | Mapping[str, str | None],
                      path: str | Path | None = None) -> JointMap:
    """Check a joint map against a skeleton's joint names and freeze it.

    `path` only names the BVH file in error messages. Joints the map marks as missing are reported
    with a MissingJointWarning because the model will see identity rotations there.
    """
    name, mapping = _spec_to_dict(spec)
    present = set(skeleton_names)
    source = tuple(mapping[c] for c in CANONICAL_JOINTS)

    taken: dict[str, str] = {}
    for canonical, src in zip(CANONICAL_JOINTS, source):
        if src is None:
            continue
        if src in taken:
            raise ParamError(f"joint map {name!r} uses source joint {src!r} for both "
                             f"{taken[src]} and {canonical}")
        taken[src] = canonical
        if src not in present:
            close = difflib.get_close_matches(src, list(skeleton_names), n=3, cutoff=0.5)
            hint = f"closest names in the file: {close}" if close else "no similar names in the file"
            raise InputError(path, f"joint map {name!r} takes {canonical} from joint {src!r}, which the "
                                   f"skeleton lacks ({hint}); mark it null in the joint map if the "
                                   "corpus has no such joint")

    missing = tuple(c for c, s in zip(CANONICAL_JOINTS, source) if s is None)
    if missing:
        where = f"{path}: " if path is not None else ""
        warnings.warn(f"{where}joint map {name!r} has no source for {list(missing)}; "
                      "identity rotations will be used there", MissingJointWarning, stacklevel=2)
    return JointMap(name=name, canonical=CANONICAL_JOINTS, source=source, missing=missing)


def select_rotations(rotations_all: np.ndarray, skeleton_names: Sequence[str],
                     joint_map: JointMap) -> np.ndarray:
    """Pick the canonical joints' local rotations (F, 15, 3, 3) out of a whole skeleton's (F, N, 3, 3)."""
    if rotations_all.ndim != 4 or rotations_all.shape[1] != len(skeleton_names) \
            or rotations_all.shape[2:] != (3, 3):
        raise ValueError(f"expected rotations of shape (F, {len(skeleton_names)}, 3, 3), "
                         f"got {rotations_all.shape}")
    index = joint_map.source_indices(skeleton_names)
    # Gather with a valid index everywhere, then overwrite the missing joints with the identity.
    out = rotations_all[:, np.maximum(index, 0)].copy()  # (F, 15, 3, 3)
    out[:, index < 0] = np.eye(3, dtype=rotations_all.dtype)
    return out


def rotations_by_source_name(rotations: np.ndarray, joint_map: JointMap) -> dict[str, np.ndarray]:
    """Canonical rotations (F, 15, 3, 3) keyed by the corpus's joint names, for writing a BVH back.

    Missing canonical joints are left out: the corpus skeleton has nowhere to put them.
    """
    if rotations.ndim != 4 or rotations.shape[1:] != (len(joint_map.canonical), 3, 3):
        raise ValueError(f"expected rotations of shape (F, {len(joint_map.canonical)}, 3, 3), "
                         f"got {rotations.shape}")
    return {src: rotations[:, i] for i, src in enumerate(joint_map.source) if src is not None}


def guess_joint_map(skeleton_names: Sequence[str], path: str | Path | None = None) -> str:
    """Name of the built-in map that fits the skeleton with the fewest missing joints.

    Ties go to the earlier map in JOINT_MAPS, so Trinity-style names give "trinity".
    """
    present = set(skeleton_names)
    best: tuple[int, str] | None = None
    for name, mapping in JOINT_MAPS.items():
        sources = [s for s in mapping.values() if s is not None]
        if not all(s in present for s in sources):
            continue
        n_missing = len(CANONICAL_JOINTS) - len(sources)
        if best is None or n_missing < best[0]:
            best = (n_missing, name)
    if best is None:
        raise InputError(path, f"no built-in joint map ({sorted(JOINT_MAPS)}) fits this skeleton; "
                               f"its joints are {list(skeleton_names)}; give a joint map dict in params.yaml")
    return best[1]
