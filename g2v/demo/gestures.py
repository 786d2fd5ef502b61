"""Gestures as key poses over time, and the beat: Euler-angle offsets from a rig's rest pose.

A gesture (planted, or a spontaneous movement of the base motion) is a list of key poses at normalised
times u in (0, 1): u = 0 at its onset, u = 1 after its own `seconds`. Key poses are given as ABSOLUTE
Euler angles in the rig's channel order for the joints the gesture moves (right side and centre; a
two-handed gesture's left joints follow by mirroring), and turned into offsets from the rest pose so that
they can be scaled by an amplitude and added to the idle motion. Both ends are the rest pose (offset
zero) and consecutive keys are blended with a smoothstep, so a gesture starts and ends at rest with zero
velocity. A joint that a key does not name is at rest at that key.

`KeyTrack` is that definition reduced to numbers (key times, joints, offsets). The generator builds it
from a `Gesture` and the rig; the detector (`g2v.demo.relation`) builds the same track from relation.json,
so both interpolate with the one function here, `track_offsets`.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from g2v.demo.rig import Angles, Rig

Pose = Mapping[str, Angles]


@dataclass(frozen=True)
class Gesture:
    """Key poses (u, absolute angles of the moved joints) between rest at u = 0 and u = 1, over `seconds`."""

    name: str
    description: str
    seconds: float
    keys: tuple[tuple[float, Pose], ...]
    two_handed: bool = False  # mirror the right joints of every key onto the left joints

    def __post_init__(self) -> None:
        times = [0.0] + [u for u, _ in self.keys] + [1.0]
        if not self.keys or not all(a < b for a, b in zip(times[:-1], times[1:])):
            raise ValueError(f"gesture {self.name}: key times must increase strictly inside (0, 1), got {times[1:-1]}")
        if not self.seconds > 0:
            raise ValueError(f"gesture {self.name}: seconds must be positive, got {self.seconds}")

    def absolute_keys(self, rig: Rig) -> list[tuple[float, dict[str, np.ndarray]]]:
        """Key poses with the left side filled in for a two-handed gesture."""
        return [(u, rig.with_left_side(pose) if self.two_handed
                 else {n: np.asarray(a, dtype=np.float64) for n, a in pose.items()}) for u, pose in self.keys]

    def track(self, rig: Rig) -> KeyTrack:
        return key_track(self.absolute_keys(rig), rig.rest_pose())


@dataclass(frozen=True)
class KeyTrack:
    """Key times (K+2,) with rest at both ends, the moved joints, and offsets from rest (K+2, J, 3)."""

    times: np.ndarray
    joints: tuple[str, ...]
    offsets: np.ndarray


def key_track(keys: list[tuple[float, Mapping[str, np.ndarray]]], rest: Mapping[str, np.ndarray]) -> KeyTrack:
    """Absolute key poses and the rest pose (joints absent from it are at zero) -> a KeyTrack."""
    joints = tuple(sorted({n for _, pose in keys for n in pose}))
    offsets = np.zeros((len(keys) + 2, len(joints), 3))
    for k, (_, pose) in enumerate(keys, start=1):
        for j, name in enumerate(joints):
            if name in pose:
                offsets[k, j] = np.asarray(pose[name], dtype=np.float64) - rest.get(name, np.zeros(3))
    times = np.array([0.0] + [float(u) for u, _ in keys] + [1.0])
    return KeyTrack(times, joints, offsets)


def _smoothstep(s: np.ndarray) -> np.ndarray:
    return s * s * (3.0 - 2.0 * s)


def warp_time(u: np.ndarray, jitter: float) -> np.ndarray:
    """Monotone re-timing of [0, 1] that keeps both ends: the inner keys move by up to ~jitter/pi."""
    if abs(jitter) >= 1.0:
        raise ValueError(f"timing jitter must be in (-1, 1) to keep time monotone, got {jitter}")
    return u + jitter * np.sin(np.pi * u) / np.pi


def track_offsets(track: KeyTrack, u: np.ndarray, amplitude: float = 1.0,
                  jitter: float = 0.0) -> dict[str, np.ndarray]:
    """Euler offsets (n, 3) from rest per moved joint at normalised times u (n,); zero outside [0, 1)."""
    u = np.asarray(u, dtype=np.float64)
    inside = (u >= 0.0) & (u < 1.0)
    w = warp_time(np.clip(u, 0.0, 1.0), jitter)
    times = track.times
    seg = np.clip(np.searchsorted(times, w, side="right") - 1, 0, len(times) - 2)  # (n,)
    s = _smoothstep((w - times[seg]) / (times[seg + 1] - times[seg]))[:, None, None]
    value = (1.0 - s) * track.offsets[seg] + s * track.offsets[seg + 1]  # (n, J, 3)
    value *= amplitude * inside[:, None, None]
    return {joint: value[:, j] for j, joint in enumerate(track.joints)}


def gesture_offsets(gesture: Gesture, rig: Rig, u: np.ndarray, amplitude: float = 1.0,
                    jitter: float = 0.0) -> dict[str, np.ndarray]:
    """A gesture's offsets from the rig's rest pose at normalised times u (see `track_offsets`)."""
    return track_offsets(gesture.track(rig), u, amplitude, jitter)


def beat_offsets(rig: Rig, shape: Mapping[str, Angles], t: np.ndarray, duration: float, amplitude: float,
                 side: str) -> dict[str, np.ndarray]:
    """A beat: a quick down-up flick over [0, duration) s; t (n,) since its onset.

    `shape` gives, per right-side joint, the offset at the peak per degree of `amplitude` (the spec's
    forearm flexion and wrist flick); `side` is "right", "left" or "both" (left = mirrored).
    """
    if side not in ("right", "left", "both"):
        raise ValueError(f"beat side must be 'right', 'left' or 'both', got {side!r}")
    t = np.asarray(t, dtype=np.float64)
    s = np.clip(t / duration, 0.0, 1.0)
    bump = np.sin(np.pi * s) ** 2 * ((t >= 0.0) & (t < duration))  # (n,)
    out: dict[str, np.ndarray] = {}
    for name, per_degree in shape.items():
        value = amplitude * bump[:, None] * np.asarray(per_degree, dtype=np.float64)  # (n, 3)
        if side in ("right", "both"):
            out[name] = value
        if side in ("left", "both"):
            out[rig.twin(name)] = rig.mirror_angles(value)
    return out
