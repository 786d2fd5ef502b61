"""The planted gestures and the beat gesture of the demo corpus, as Euler-angle offsets over time.

A planted gesture is a list of key poses at normalised times u in [0, 1] (u = 0 at the trigger word's
onset, u = 1 after `gesture_seconds`). Key poses are given as ABSOLUTE Euler angles (z, x, y) in degrees
for the joints the gesture moves (right side and centre; left joints follow by mirroring where a
gesture is two-handed), and stored as offsets from the rest pose so that they can be scaled by an
amplitude and added to the idle motion. Both ends are the rest pose (offset zero), and consecutive keys
are blended with a smoothstep, so a gesture starts and ends at rest with zero velocity.

Every joint's middle (X) angle stays within +-70 degrees, away from the ZXY gimbal lock at +-90, so the
matrices read back from the BVH convert to Euler angles and back without flips.

The six gestures are told apart by which of the 15 canonical joints they move and where:
point (right arm forward), raise (right arm overhead), sweep (both arms forward then wide open),
nod (neck and head pitch twice), shrug (shoulders up, forearms out, palms up), chest (both hands to
the chest). `g2v.demo.relation` checks that no two are closer than its acceptance threshold.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from g2v.demo.rig import rest_pose, with_left_side

Pose = dict[str, tuple[float, float, float]]


@dataclass(frozen=True)
class Gesture:
    """A planted gesture: key poses (u, absolute angles of the moved joints) between rest at u=0 and u=1."""

    name: str
    description: str
    keys: tuple[tuple[float, Pose], ...]
    two_handed: bool = False  # mirror the Right* joints of every key onto the Left* joints


def _point() -> Gesture:
    pose: Pose = {"RightArm": (0.0, -10.0, 80.0), "RightForeArm": (0.0, 0.0, 5.0),
                  "RightHand": (0.0, 0.0, 0.0), "RightHandIndex1": (0.0, 0.0, 0.0),
                  "RightHandIndex2": (0.0, 0.0, 0.0), "Spine2": (0.0, 0.0, -4.0),
                  "Spine3": (0.0, 0.0, -4.0)}
    return Gesture("point", "right arm raised forward to shoulder height, index finger extended, "
                            "upper body turned slightly right",
                   ((0.3, pose), (0.75, pose)))


def _raise() -> Gesture:
    pose: Pose = {"RightArm": (-70.0, 0.0, 10.0), "RightForeArm": (0.0, 0.0, 10.0),
                  "RightHand": (0.0, 0.0, 0.0), "Head": (0.0, -8.0, 0.0)}
    return Gesture("raise", "right hand raised high above the head, arm out to the side, head tilted back",
                   ((0.35, pose), (0.7, pose)))


def _sweep() -> Gesture:
    together: Pose = {"RightArm": (30.0, 0.0, 70.0), "RightForeArm": (0.0, -20.0, 30.0)}
    wide: Pose = {"RightArm": (10.0, 0.0, 20.0), "RightForeArm": (0.0, -40.0, 15.0),
                  "RightHand": (0.0, -60.0, 0.0), "Spine3": (0.0, -4.0, 0.0)}
    return Gesture("sweep", "both arms brought forward together, then swept wide open to the sides, "
                            "palms turning up",
                   ((0.3, together), (0.68, wide)), two_handed=True)


def _nod() -> Gesture:
    down: Pose = {"Spine2": (0.0, 3.0, 0.0), "Spine3": (0.0, 4.0, 0.0), "Neck": (0.0, 18.0, 0.0),
                  "Neck1": (0.0, 14.0, 0.0), "Head": (0.0, 20.0, 0.0)}
    back: Pose = {"Spine3": (0.0, 0.5, 0.0), "Neck": (0.0, -3.0, 0.0), "Neck1": (0.0, -4.0, 0.0),
                  "Head": (0.0, -10.0, 0.0)}
    return Gesture("nod", "two nods of the head and neck",
                   ((0.22, down), (0.42, back), (0.62, down), (0.8, back)))


def _shrug() -> Gesture:
    pose: Pose = {"RightShoulder": (-20.0, 0.0, 0.0), "RightArm": (70.0, -30.0, 10.0),
                  "RightForeArm": (0.0, -40.0, 85.0), "RightHand": (0.0, -55.0, 0.0),
                  "Head": (8.0, 0.0, 0.0), "Neck": (0.0, -3.0, 0.0)}
    return Gesture("shrug", "shoulders raised, elbows bent with the forearms out to the sides and palms "
                            "up, head tilted",
                   ((0.35, pose), (0.68, pose)), two_handed=True)


def _chest() -> Gesture:
    pose: Pose = {"RightArm": (75.0, 40.0, 15.0), "RightForeArm": (0.0, 0.0, 130.0),
                  "RightHand": (0.0, -30.0, 0.0), "Spine3": (0.0, 4.0, 0.0), "Head": (0.0, 8.0, 0.0)}
    return Gesture("chest", "both hands brought to the chest, head lowered", ((0.35, pose), (0.7, pose)),
                   two_handed=True)


GESTURES: dict[str, Gesture] = {g.name: g for g in
                                (_point(), _raise(), _sweep(), _nod(), _shrug(), _chest())}


def _key_offsets(gesture: Gesture) -> tuple[np.ndarray, list[str], np.ndarray]:
    """Key times (K+2,), moved joints, and offsets from rest (K+2, J, 3) with rest at both ends."""
    rest = rest_pose()
    poses = [with_left_side(p) if gesture.two_handed else
             {n: np.asarray(a, dtype=np.float64) for n, a in p.items()} for _, p in gesture.keys]
    joints = sorted({n for p in poses for n in p})
    offsets = np.zeros((len(poses) + 2, len(joints), 3))
    for k, pose in enumerate(poses, start=1):
        for j, name in enumerate(joints):
            # A joint that a key does not name is at rest at that key.
            if name in pose:
                offsets[k, j] = pose[name] - rest.get(name, np.zeros(3))
    times = np.array([0.0] + [u for u, _ in gesture.keys] + [1.0])
    return times, joints, offsets


def _smoothstep(s: np.ndarray) -> np.ndarray:
    return s * s * (3.0 - 2.0 * s)


def warp_time(u: np.ndarray, jitter: float) -> np.ndarray:
    """Monotone re-timing of [0, 1] that keeps both ends: the inner keys move by up to ~jitter/pi."""
    if abs(jitter) >= 1.0:
        raise ValueError(f"timing jitter must be in (-1, 1) to keep time monotone, got {jitter}")
    return u + jitter * np.sin(np.pi * u) / np.pi


def gesture_offsets(name: str, u: np.ndarray, amplitude: float = 1.0,
                    jitter: float = 0.0) -> dict[str, np.ndarray]:
    """Euler offsets (n, 3) from rest per moved joint at normalised times u (n,); zero outside [0, 1)."""
    if name not in GESTURES:
        raise ValueError(f"unknown gesture {name!r}; expected one of {sorted(GESTURES)}")
    times, joints, offsets = _key_offsets(GESTURES[name])
    u = np.asarray(u, dtype=np.float64)
    inside = (u >= 0.0) & (u < 1.0)
    w = warp_time(np.clip(u, 0.0, 1.0), jitter)
    seg = np.clip(np.searchsorted(times, w, side="right") - 1, 0, len(times) - 2)  # (n,)
    s = _smoothstep((w - times[seg]) / (times[seg + 1] - times[seg]))[:, None, None]
    value = (1.0 - s) * offsets[seg] + s * offsets[seg + 1]  # (n, J, 3)
    value *= amplitude * inside[:, None, None]
    return {joint: value[:, j] for j, joint in enumerate(joints)}


def beat_offsets(t: np.ndarray, duration: float, amplitude: float, side: str) -> dict[str, np.ndarray]:
    """A beat: a quick down-up flick of the forearm and hand over [0, duration) s; t (n,) since its onset.

    `amplitude` is the elbow's extra flexion in degrees at the peak; `side` is "Right", "Left" or "both".
    """
    if side not in ("Right", "Left", "both"):
        raise ValueError(f"beat side must be 'Right', 'Left' or 'both', got {side!r}")
    t = np.asarray(t, dtype=np.float64)
    s = np.clip(t / duration, 0.0, 1.0)
    bump = np.sin(np.pi * s) ** 2 * ((t >= 0.0) & (t < duration))  # (n,)
    # Elbow flexes (y) and the wrist flicks (x); angles are for the right side, mirrored for the left.
    right = {"RightForeArm": np.stack([0 * bump, 0 * bump, amplitude * bump], axis=-1),
             "RightHand": np.stack([0 * bump, -0.8 * amplitude * bump, 0 * bump], axis=-1)}
    out: dict[str, np.ndarray] = {}
    for name, value in right.items():
        if side in ("Right", "both"):
            out[name] = value
        if side in ("Left", "both"):
            out[name.replace("Right", "Left")] = value * np.array([-1.0, 1.0, -1.0])
    return out
