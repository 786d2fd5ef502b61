"""A demo character's motion for one clip: rest pose, base motion, planted gestures and noise.

Everything is built as Euler angles per joint in the rig's channel order, in degrees, and added:

- rest pose (the rig's), shifted per clip by the speaker's own posture (`Speaker.rest`), so that no two
  clips stand quite alike;
- idle sway: two slow sinusoids (periods 3.5-9 s, random phases) per channel of `BaseMotion.sway`,
  scaled per speaker;
- posture drift: an Ornstein-Uhlenbeck walk (time constant `drift_seconds`), the slow wandering that
  sinusoids lack;
- beats: on a speaker's share of the ordinary words, a 0.28-0.42 s flick (`beat_shape`: forearm and
  wrist) of one arm or both starting at the word's onset, at the speaker's own amplitude; never within
  0.15 s of a planted gesture or a spontaneous movement, so a planted gesture's window belongs to it;
- spontaneous movements (`BaseMotion.spontaneous`: adjusting posture, touching the face, ...) at the
  times `g2v.demo.timeline.place_spontaneous` picked, tied to no word and never near a planted gesture;
- planted gestures: at each event, the gesture's offsets over its own duration, with amplitude
  x U(0.85, 1.15) and internal timing jitter (a monotone re-timing that moves the inner key poses by up
  to ~0.05 of the gesture length) but the onset and the end fixed;
- noise on every channel: Gaussian, smoothed over ~40 ms so it looks like mocap jitter, not static.

Posture (the speaker's offsets and the drift) moves along a few postural synergies, `BaseMotion.posture`:
each a pattern over joints (slouching bends the spine and lifts the head back, both shoulders rise
together, ...) with its size in degrees. A speaker is a draw of N(0, `speaker_scale` x size) per
synergy, the drift an OU walk per synergy with stationary std `drift_scale` x size, both on top of a
small independent offset per joint and channel (`speaker_jitter`). People's postures vary along a few
such directions, not along every joint at once; a frame-level autoencoder of 40 dimensions can follow
them, as it follows real motion.

The root carries a slow weight shift (position and turn about Y); preprocessing zeroes the root anyway.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.signal import lfilter

from g2v.demo.gestures import Gesture, beat_offsets, gesture_offsets
from g2v.demo.rig import Angles, Rig
from g2v.demo.timeline import ClipScript, Movement

_BEAT_SIDES = ("right", "right", "left", "both")
_BEAT_CLEARANCE_S = 0.15


@dataclass(frozen=True)
class BaseMotion:
    """What a spec's character does besides its planted gestures (the module docstring says how)."""

    sway: Mapping[str, Angles]             # peak sway per channel, degrees; right and centre joints
    beat_shape: Mapping[str, Angles]       # right joints: offset per degree of beat amplitude at the peak
    posture: Mapping[str, tuple[Mapping[str, Angles], float]]  # synergy -> (pattern, both sides; size, degrees)
    spontaneous: tuple[Gesture, ...] = ()
    spontaneous_per_minute: float = 0.0
    speaker_scale: float = 1.0
    speaker_jitter: float = 0.5             # degrees, per joint and channel of the posture synergies
    drift_scale: float = 0.5
    drift_seconds: float = 12.0
    beat_share: tuple[float, float] = (0.35, 0.65)
    beat_scale: tuple[float, float] = (0.75, 1.25)
    sway_scale: tuple[float, float] = (0.7, 1.3)
    beat_seconds: tuple[float, float] = (0.28, 0.42)
    beat_degrees: tuple[float, float] = (5.0, 16.0)
    amplitude: tuple[float, float] = (0.85, 1.15)
    timing_jitter: float = 0.15             # see gestures.warp_time
    noise_degrees: float = 0.15
    noise_smooth_seconds: float = 0.04


    def scaled(self, variability: float) -> BaseMotion:
        """The same base motion with its between-clip and slow variability scaled by `variability`.

        1 is the spec's own; 0 leaves every clip the same speaker, without drift or spontaneous movements,
        beats and sway at the middle of their ranges. For measuring how much of a result the variability
        costs; the sway, beats, noise and the planted gestures' own jitter are kept.
        """
        if not variability >= 0:
            raise ValueError(f"variability must be >= 0, got {variability!r}")

        def narrow(lo_hi: tuple[float, float]) -> tuple[float, float]:
            mid, half = (lo_hi[0] + lo_hi[1]) / 2, (lo_hi[1] - lo_hi[0]) / 2
            return (mid - variability * half, mid + variability * half)

        return replace(self, speaker_scale=self.speaker_scale * variability,
                       speaker_jitter=self.speaker_jitter * variability, drift_scale=self.drift_scale * variability,
                       spontaneous_per_minute=self.spontaneous_per_minute * variability,
                       beat_share=narrow(self.beat_share), beat_scale=narrow(self.beat_scale),
                       sway_scale=narrow(self.sway_scale))


@dataclass(frozen=True)
class Speaker:
    """One clip's speaker: posture offsets from the rig's rest, beat habits, sway strength."""

    rest: Mapping[str, np.ndarray]
    beat_share: float
    beat_scale: float
    sway_scale: float


def _synergies(base: BaseMotion) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Joints the synergies move, their patterns (S, J, 3) and sizes (S,)."""
    names = sorted(base.posture)
    joints = sorted({j for n in names for j in base.posture[n][0]})
    patterns = np.zeros((len(names), len(joints), 3))
    for k, n in enumerate(names):
        for j, angles in base.posture[n][0].items():
            patterns[k, joints.index(j)] = angles
    return joints, patterns, np.array([base.posture[n][1] for n in names], dtype=np.float64)


def draw_speaker(rng: np.random.Generator, base: BaseMotion) -> Speaker:
    """A clip's speaker: a weight per posture synergy, plus a little of each joint on its own."""
    joints, patterns, sizes = _synergies(base)
    weights = rng.normal(0.0, 1.0, size=len(sizes)) * sizes * base.speaker_scale  # (S,)
    offsets = np.einsum("s,sjc->jc", weights, patterns) \
        + rng.normal(0.0, base.speaker_jitter, size=(len(joints), 3))  # (J, 3)
    return Speaker(dict(zip(joints, offsets)), float(rng.uniform(*base.beat_share)),
                   float(rng.uniform(*base.beat_scale)), float(rng.uniform(*base.sway_scale)))


def _sway(rng: np.random.Generator, rig: Rig, base: BaseMotion, t: np.ndarray) -> dict[str, np.ndarray]:
    out = {}
    for name, peak in sorted(rig.with_left_side(base.sway).items()):
        periods = rng.uniform(3.5, 9.0, size=(2, 3))
        phases = rng.uniform(0.0, 2.0 * np.pi, size=(2, 3))
        wave = 0.7 * np.sin(2 * np.pi * t[:, None] / periods[0] + phases[0]) \
            + 0.5 * np.sin(2 * np.pi * t[:, None] / periods[1] + phases[1])  # (F, 3)
        out[name] = np.abs(peak) * wave / 1.2
    return out


def _drift(rng: np.random.Generator, base: BaseMotion, n_frames: int, fps: float) -> dict[str, np.ndarray]:
    """An Ornstein-Uhlenbeck walk per posture synergy, started from its stationary distribution."""
    joints, patterns, sizes = _synergies(base)
    a = float(np.exp(-1.0 / (fps * base.drift_seconds)))
    std = sizes * base.drift_scale  # (S,)
    steps = rng.standard_normal((n_frames, len(sizes))) * std * np.sqrt(1.0 - a * a)
    steps[0] = rng.standard_normal(len(sizes)) * std
    walk = lfilter([1.0], [1.0, -a], steps, axis=0)  # (F, S): walk[k] = a walk[k-1] + steps[k]
    offsets = np.einsum("fs,sjc->fjc", walk, patterns)  # (F, J, 3)
    return {j: offsets[:, i] for i, j in enumerate(joints)}


def _overlaps(a0: float, a1: float, spans: list[tuple[float, float]]) -> bool:
    return any(a0 < b1 and b0 < a1 for b0, b1 in spans)


def _add(angles: np.ndarray, index: dict[str, int], offsets: Mapping[str, np.ndarray],
         frames: slice = slice(None)) -> None:
    for name, value in offsets.items():
        angles[frames, index[name]] += value


def _frames(start: float, end: float, fps: float) -> slice:
    return slice(int(np.floor(start * fps)), int(np.ceil(end * fps)) + 1)


def animate_clip(script: ClipScript, movements: tuple[Movement, ...], speaker: Speaker, rng: np.random.Generator,
                 fps: float, n_frames: int, rig: Rig, gestures: Mapping[str, Gesture],
                 base: BaseMotion) -> np.ndarray:
    """Channel values (n_frames, C) of the rig's skeleton for one clip, in BVH file order."""
    skeleton = rig.skeleton()
    index = {name: i for i, name in enumerate(skeleton.names)}
    t = np.arange(n_frames) / fps  # (F,)
    angles = np.zeros((n_frames, len(index), 3))  # (F, N, 3) in the rig's channel order

    _add(angles, index, {n: np.broadcast_to(a, (n_frames, 3)) for n, a in rig.rest_pose().items()})
    _add(angles, index, {n: np.broadcast_to(a, (n_frames, 3)) for n, a in speaker.rest.items()})
    _add(angles, index, {n: speaker.sway_scale * v for n, v in _sway(rng, rig, base, t).items()})
    _add(angles, index, _drift(rng, base, n_frames, fps))

    windows = [(e.start, e.end) for e in script.events] + [(m.start, m.end) for m in movements]
    for words in script.sentences:
        for w in words:
            # Drawn for every ordinary word, used or not, so one word's fate never shifts the next draws.
            use, dur = rng.random() < speaker.beat_share, rng.uniform(*base.beat_seconds)
            amp = speaker.beat_scale * rng.uniform(*base.beat_degrees)
            side = _BEAT_SIDES[rng.integers(len(_BEAT_SIDES))]
            if w.trigger is not None or not use or _overlaps(w.start - _BEAT_CLEARANCE_S,
                                                             w.start + dur + _BEAT_CLEARANCE_S, windows):
                continue
            frames = _frames(w.start, w.start + dur, fps)
            _add(angles, index, beat_offsets(rig, base.beat_shape, t[frames] - w.start, dur, amp, side), frames)

    by_name = {g.name: g for g in base.spontaneous}
    for m in movements:
        move = by_name[m.kind]
        amp, jitter = rng.uniform(*base.amplitude), rng.uniform(-base.timing_jitter, base.timing_jitter)
        frames = _frames(m.start, m.end, fps)
        _add(angles, index, gesture_offsets(move, rig, (t[frames] - m.start) / move.seconds, amp, jitter), frames)

    for e in script.events:
        gesture = gestures[e.gesture]
        amp, jitter = rng.uniform(*base.amplitude), rng.uniform(-base.timing_jitter, base.timing_jitter)
        frames = _frames(e.start, e.end, fps)
        _add(angles, index, gesture_offsets(gesture, rig, (t[frames] - e.start) / gesture.seconds, amp, jitter),
             frames)

    noise = gaussian_filter1d(rng.standard_normal(angles.shape), base.noise_smooth_seconds * fps, axis=0)
    angles += noise * (base.noise_degrees / max(float(noise.std()), 1e-12))

    # Weight shift: the hips drift a centimetre or two and turn a little about the vertical, slowly.
    periods = rng.uniform(6.0, 12.0, size=3)
    phases = rng.uniform(0.0, 2.0 * np.pi, size=3)
    shift = np.sin(2 * np.pi * t[:, None] / periods + phases)  # (F, 3)
    root_position = np.stack([1.5 * shift[:, 0], rig.hips_height + 0.3 * shift[:, 1], 1.0 * shift[:, 2]], axis=-1)
    angles[:, index[rig.root], rig.rotation_order.index("Y")] += 2.0 * shift[:, 0]

    values = np.empty((n_frames, skeleton.n_channels))
    for name, i in index.items():
        cols = skeleton.channel_slice(name)
        if name == rig.root:
            values[:, cols] = np.concatenate([root_position, angles[:, i]], axis=-1)
        else:
            values[:, cols] = angles[:, i]
    return values
