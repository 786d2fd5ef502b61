"""The demo character's motion for one clip: rest pose, idle sway, beats, planted gestures and noise.

Everything is built as Euler angles (z, x, y) in degrees per joint, the BVH channel order, and added:

- rest pose (`g2v.demo.rig.rest_pose`);
- idle sway: two slow sinusoids (periods 3.5-9 s, random phases) per channel of the spine, neck, head
  and arms, under 2 degrees, visible in the pauses;
- beats: on about half of the ordinary words, a 0.28-0.42 s flick of one forearm (or both) starting at
  the word's onset, 5-16 degrees; never overlapping a planted gesture, so the planted second belongs
  to its gesture alone;
- planted gestures: at each event, `gesture_offsets` over exactly `gesture_seconds`, with amplitude
  x U(0.85, 1.15) and internal timing jitter (a monotone re-timing that moves the inner key poses by up
  to ~0.08 of the gesture length) but the onset and the end fixed;
- noise on every channel: Gaussian, smoothed over ~40 ms so it looks like mocap jitter, not static.

The Hips carry a slow weight shift (position and turn); preprocessing zeroes the root anyway.
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from g2v.demo.gestures import beat_offsets, gesture_offsets
from g2v.demo.rig import HIPS_HEIGHT_CM, ROOT, demo_skeleton, rest_pose, with_left_side
from g2v.demo.timeline import ClipScript

AMPLITUDE_RANGE = (0.85, 1.15)
TIMING_JITTER = 0.15            # see gestures.warp_time: inner keys move by up to 0.15/pi of the gesture
BEAT_SHARE = 0.5
BEAT_SECONDS = (0.28, 0.42)
BEAT_DEGREES = (5.0, 16.0)
NOISE_DEGREES = 0.15
NOISE_SMOOTH_SECONDS = 0.04

# Peak sway per channel (z, x, y) in degrees; left joints mirror the right ones' amplitudes.
SWAY_DEGREES = with_left_side({
    "Spine": (0.6, 0.5, 0.4), "Spine1": (0.5, 0.4, 0.3), "Spine2": (0.4, 0.3, 0.3),
    "Spine3": (0.3, 0.3, 0.3), "Neck": (0.4, 0.6, 0.8), "Neck1": (0.3, 0.5, 0.6),
    "Head": (0.5, 0.8, 1.2), "RightArm": (0.5, 0.3, 0.5), "RightForeArm": (0.0, 0.0, 0.6),
})


def _sway(rng: np.random.Generator, t: np.ndarray) -> dict[str, np.ndarray]:
    out = {}
    for name in sorted(SWAY_DEGREES):
        amp = np.abs(SWAY_DEGREES[name])  # (3,)
        periods = rng.uniform(3.5, 9.0, size=(2, 3))
        phases = rng.uniform(0.0, 2.0 * np.pi, size=(2, 3))
        wave = 0.7 * np.sin(2 * np.pi * t[:, None] / periods[0] + phases[0]) \
            + 0.5 * np.sin(2 * np.pi * t[:, None] / periods[1] + phases[1])  # (F, 3)
        out[name] = amp * wave / 1.2
    return out


def _overlaps(a0: float, a1: float, spans: list[tuple[float, float]]) -> bool:
    return any(a0 < b1 and b0 < a1 for b0, b1 in spans)


def _add(angles: np.ndarray, index: dict[str, int], offsets: dict[str, np.ndarray],
         frames: slice = slice(None)) -> None:
    for name, value in offsets.items():
        angles[frames, index[name]] += value


def animate_clip(script: ClipScript, rng: np.random.Generator, fps: float, n_frames: int,
                 gesture_seconds: float) -> np.ndarray:
    """Channel values (n_frames, C) of the demo skeleton for one clip, in BVH file order."""
    skeleton = demo_skeleton()
    index = {name: i for i, name in enumerate(skeleton.names)}
    t = np.arange(n_frames) / fps  # (F,)
    angles = np.zeros((n_frames, len(index), 3))  # (F, N, 3) as (z, x, y)

    _add(angles, index, {n: np.broadcast_to(a, (n_frames, 3)) for n, a in rest_pose().items()})
    _add(angles, index, _sway(rng, t))

    windows = [(e.start, e.end) for e in script.events]
    for words in script.sentences:
        for w in words:
            # Drawn for every ordinary word, used or not, so one word's fate never shifts the next draws.
            use, dur = rng.random() < BEAT_SHARE, rng.uniform(*BEAT_SECONDS)
            amp, side = rng.uniform(*BEAT_DEGREES), ("Right", "Right", "Left", "both")[rng.integers(4)]
            if w.trigger is not None or not use or _overlaps(w.start - 0.05, w.start + dur + 0.05, windows):
                continue
            frames = slice(int(np.floor(w.start * fps)), int(np.ceil((w.start + dur) * fps)) + 1)
            _add(angles, index, beat_offsets(t[frames] - w.start, dur, amp, side), frames)

    for e in script.events:
        amp = rng.uniform(*AMPLITUDE_RANGE)
        jitter = rng.uniform(-TIMING_JITTER, TIMING_JITTER)
        frames = slice(int(np.floor(e.start * fps)), int(np.ceil(e.end * fps)) + 1)
        u = (t[frames] - e.start) / gesture_seconds
        _add(angles, index, gesture_offsets(e.gesture, u, amp, jitter), frames)

    noise = gaussian_filter1d(rng.standard_normal(angles.shape), NOISE_SMOOTH_SECONDS * fps, axis=0)
    angles += noise * (NOISE_DEGREES / max(float(noise.std()), 1e-12))

    # Weight shift: the hips drift a centimetre or two and turn a little, slowly.
    periods = rng.uniform(6.0, 12.0, size=3)
    phases = rng.uniform(0.0, 2.0 * np.pi, size=3)
    drift = np.sin(2 * np.pi * t[:, None] / periods + phases)  # (F, 3)
    root_position = np.stack([1.5 * drift[:, 0], HIPS_HEIGHT_CM + 0.3 * drift[:, 1], 1.0 * drift[:, 2]],
                             axis=-1)
    angles[:, index[ROOT], 2] += 2.0 * drift[:, 0]

    values = np.empty((n_frames, skeleton.n_channels))
    for name, i in index.items():
        cols = skeleton.channel_slice(name)
        if name == ROOT:
            values[:, cols] = np.concatenate([root_position, angles[:, i]], axis=-1)
        else:
            values[:, cols] = angles[:, i]
    return values
