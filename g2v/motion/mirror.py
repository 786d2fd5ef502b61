"""Left-right mirror augmentation of local joint rotations and positions.

A true mirror reflects the body through its sagittal plane. With S the reflection that negates the
lateral axis, joint j of the mirrored motion takes the rotation S R S of its left/right partner (the
joint itself for midline joints), and positions become S p of the partner. On a skeleton whose Left*
offsets are the reflections of its Right* offsets, forward kinematics of the result is exactly the
reflection of the original pose. (The released Gesture2Vec code only swaps ``_l_``/``_r_`` names and
leaves Trinity's Left*/Right* joints and the rotations themselves unreflected.)

Side markers recognised in joint names, first match wins: ``Left``/``Right`` anywhere (any case,
e.g. ``LeftArm``, ``mixamorig:RightHand``); a lone ``l``/``r`` (either case) delimited by ``_ . - :``
or the ends of the name (``b_l_arm``, ``l_hand``, ``Hand.L``); a leading capital ``L``/``R`` followed
by a capital (CMU's ``LHipJoint``, ``RThumb``).
"""
from __future__ import annotations

import re
from typing import Sequence

import numpy as np

from g2v.errors import InputError

_AXES = {"x": 0, "y": 1, "z": 2}

_WORD = re.compile(r"left|right", re.IGNORECASE)
_LETTER = re.compile(r"(?:^|(?<=[_.\-:]))([lrLR])(?=[_.\-:]|$)")
_CAPITAL = re.compile(r"^([LR])(?=[A-Z])")

_SWAP_WORD = {"left": "right", "right": "left"}
_SWAP_LETTER = {"l": "r", "r": "l", "L": "R", "R": "L"}


def _swap_word(match: re.Match[str]) -> str:
    """Swap Left/Right keeping the original's capitalisation pattern."""
    word = match.group(0)
    other = _SWAP_WORD[word.lower()]
    if word.isupper():
        return other.upper()
    if word[0].isupper():
        return other.capitalize()
    return other


def mirror_name(name: str) -> str:
    """The joint name of the other side (the name itself for a midline joint)."""
    if _WORD.search(name):
        return _WORD.sub(_swap_word, name)
    if _LETTER.search(name):
        return _LETTER.sub(lambda m: _SWAP_LETTER[m.group(1)], name)
    return _CAPITAL.sub(lambda m: _SWAP_LETTER[m.group(1)], name)


def mirror_permutation(joint_names: Sequence[str]) -> np.ndarray:
    """For each joint, the index of its mirror partner (itself for midline joints)."""
    position = {name: i for i, name in enumerate(joint_names)}
    perm = np.empty(len(joint_names), dtype=np.int64)
    for i, name in enumerate(joint_names):
        partner = mirror_name(name)
        if partner not in position:
            # Keeping an unpaired sided joint in place would leave half the body unmirrored.
            raise InputError(None, f"joint {name!r} looks one-sided but its partner {partner!r} is not "
                                   "among the joints, so the motion cannot be mirrored")
        perm[i] = position[partner]
    return perm


def reflection(lateral_axis: str = "x") -> np.ndarray:
    """S: the 3x3 reflection that negates the lateral axis."""
    if lateral_axis not in _AXES:
        raise ValueError(f"lateral axis must be one of {sorted(_AXES)}, got {lateral_axis!r}")
    S = np.eye(3)
    S[_AXES[lateral_axis], _AXES[lateral_axis]] = -1.0
    return S


def mirror_rotations(R: np.ndarray, joint_names: Sequence[str], lateral_axis: str = "x") -> np.ndarray:
    """Local rotations (F, J, 3, 3) of the mirrored motion: partners swapped, each R -> S R S."""
    if R.ndim != 4 or R.shape[1] != len(joint_names) or R.shape[2:] != (3, 3):
        raise ValueError(f"expected rotations of shape (F, {len(joint_names)}, 3, 3), got {R.shape}")
    s = np.diag(reflection(lateral_axis))
    # S R S only flips the sign of entries in exactly one lateral row or column: a sign mask does it.
    signs = np.outer(s, s)                                   # (3, 3)
    return R[:, mirror_permutation(joint_names)] * signs      # (F, J, 3, 3)


def mirror_positions(P: np.ndarray, joint_names: Sequence[str] | None,
                     lateral_axis: str = "x") -> np.ndarray:
    """Positions reflected through the sagittal plane.

    Joint positions (F, J, 3) with their `joint_names` also have partners swapped; a root trajectory
    (..., 3) is passed with `joint_names=None` and is only reflected.
    """
    if P.shape[-1:] != (3,):
        raise ValueError(f"expected positions of shape (..., 3), got {P.shape}")
    s = np.diag(reflection(lateral_axis))
    if joint_names is None:
        return P * s
    if P.ndim < 2 or P.shape[-2] != len(joint_names):
        raise ValueError(f"expected positions of shape (..., {len(joint_names)}, 3), got {P.shape}")
    return P[..., mirror_permutation(joint_names), :] * s
