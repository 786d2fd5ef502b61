"""Did a system learn the demo corpus's planted relation? A template detector for the planted gestures.

Used by the evaluate stage on every system's motion (and on the ground truth, as the ceiling): for each
trigger event of relation.json, take the motion over [onset, onset + gesture_seconds) in the 15
canonical joints at the model's fps, and ask which planted gesture it is.

Distance: d(W, T) = mean over the window's frames of the Frobenius norm of the whole-pose difference
(all 15 x 3 x 3 entries together). A whole-pose norm, rather than a mean over joints, keeps a gesture
that moves few joints (the nod) well above the small sway and noise spread over all joints.

Decision: the nearest template (each tried at lags of up to +-`max_lag_frames`, so a system that is a
few frames early or late still counts), accepted only when its distance is below `accept_ratio` times
that template's distance from standing still in the rest pose (its own first frame, held). With the
default ratio 0.5 the motion must be nearer the gesture than half-way from rest.

Calibration on the default demo corpus (seeds 0-2, 20 fps, motion read back from the BVH files): planted
events score distance / rest-distance ratios of 0.12-0.2, except the nod, whose quick down-up is the
most sensitive to the generator's timing jitter, at 0.35-0.37; windows at non-trigger times score
>= 0.93; the closest pair of templates (point, raise) is 0.73 of a rest distance apart. So 0.5 sits in
a wide gap on both sides. The lag tolerance of +-3 frames keeps the ground truth at a rate of 1.0 up to
3 frames of delay; at 8 frames (0.4 s) the rate is 0.

Everything here is plain numpy; templates come from the same gesture definitions the generator uses.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from g2v.demo.gestures import GESTURES, gesture_offsets
from g2v.demo.rig import ROTATION_ORDER, rest_pose
from g2v.motion.rotations import euler_to_matrix
from g2v.motion.skeleton import CANONICAL_JOINTS

DEFAULT_GESTURE_SECONDS = 1.0
MAX_LAG_FRAMES = 3
ACCEPT_RATIO = 0.5


def gesture_templates(fps: float = 20.0,
                      gesture_seconds: float = DEFAULT_GESTURE_SECONDS) -> dict[str, np.ndarray]:
    """Noise-free planted gestures at amplitude 1: name -> (T, 15, 3, 3), T = round(gesture_seconds * fps).

    Frame i is at time i / fps after the onset; joints in CANONICAL_JOINTS order; frame 0 is the rest pose.
    """
    n = int(round(gesture_seconds * fps))
    if n < 1:
        raise ValueError(f"gesture_seconds * fps = {gesture_seconds} * {fps} gives no frames")
    u = np.arange(n) / (gesture_seconds * fps)
    rest = rest_pose()
    out = {}
    for name in GESTURES:
        offsets = gesture_offsets(name, u)
        angles = np.zeros((n, len(CANONICAL_JOINTS), 3))  # (T, 15, 3) as (z, x, y)
        for j, joint in enumerate(CANONICAL_JOINTS):
            angles[:, j] = rest.get(joint, np.zeros(3)) + offsets.get(joint, np.zeros((n, 3)))
        out[name] = euler_to_matrix(angles, ROTATION_ORDER)
    return out


def _stack(templates: Mapping[str, np.ndarray]) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Names, templates flattened (G, T, 135), and each one's distance from its held rest pose (G,)."""
    names = list(templates)
    if not names:
        raise ValueError("no templates given")
    shapes = {np.shape(templates[n]) for n in names}
    if len(shapes) != 1 or len(next(iter(shapes))) != 4 or next(iter(shapes))[1:] != (15, 3, 3):
        raise ValueError(f"templates must all be (T, 15, 3, 3) of one length T, got shapes {sorted(shapes)}")
    flat = np.stack([np.asarray(templates[n], dtype=np.float64).reshape(-1, 135) for n in names])
    rest_distance = np.linalg.norm(flat - flat[:, :1], axis=-1).mean(axis=-1)
    if np.any(rest_distance <= 0):
        raise ValueError("a template never leaves its first pose: it cannot be told from standing still")
    return names, flat, rest_distance


def onset_distances(rotations: np.ndarray, onset_seconds: float, templates: Mapping[str, np.ndarray],
                    fps: float, max_lag_frames: int = MAX_LAG_FRAMES) -> dict[str, float] | None:
    """Each template's distance from the motion at an onset (best lag); None if the onset is past the end.

    A window running past the last frame holds the last frame, as a system's output may end early.
    """
    names, flat, _ = _stack(templates)
    return _distances(_frames(rotations), onset_seconds, flat, fps, max_lag_frames, names)


def _frames(rotations: np.ndarray) -> np.ndarray:
    """(F, 15, 3, 3) -> (F, 135), refusing anything else."""
    rotations = np.asarray(rotations, dtype=np.float64)
    if rotations.ndim != 4 or rotations.shape[1:] != (15, 3, 3):
        raise ValueError(f"rotations must be (F, 15, 3, 3), got {rotations.shape}")
    return rotations.reshape(len(rotations), -1)


def _distances(frames: np.ndarray, onset_seconds: float, flat: np.ndarray, fps: float,
               max_lag_frames: int, names: list[str]) -> dict[str, float] | None:
    n_frames, n = len(frames), flat.shape[1]
    start = int(round(onset_seconds * fps))
    if start >= n_frames or start + n <= 0:
        return None
    lags = np.arange(-max_lag_frames, max_lag_frames + 1)
    index = np.clip(start + lags[:, None] + np.arange(n)[None, :], 0, n_frames - 1)  # (L, T)
    windows = frames[index]  # (L, T, 135)
    d = np.linalg.norm(windows[:, None] - flat[None], axis=-1).mean(axis=-1)  # (L, G)
    return dict(zip(names, d.min(axis=0).tolist()))


def classify_onsets(rotations: np.ndarray, onsets_seconds: Sequence[float],
                    templates: Mapping[str, np.ndarray], fps: float, *,
                    max_lag_frames: int = MAX_LAG_FRAMES, accept_ratio: float = ACCEPT_RATIO) -> list[str | None]:
    """For each onset, the planted gesture the motion (F, 15, 3, 3) at `fps` performs there, or None.

    None when the nearest template is not within `accept_ratio` of its rest distance (module docstring),
    or when the onset lies past the end of the motion.
    """
    frames = _frames(rotations)
    names, flat, rest_distance = _stack(templates)
    out: list[str | None] = []
    for onset in onsets_seconds:
        d = _distances(frames, float(onset), flat, fps, max_lag_frames, names)
        if d is None:
            out.append(None)
            continue
        best = min(names, key=d.__getitem__)
        out.append(best if d[best] < accept_ratio * rest_distance[names.index(best)] else None)
    return out


def planted_rate(rotations_by_clip: Mapping[str, np.ndarray], relation: Mapping, fps: float,
                 clips: Sequence[str] | None = None) -> dict:
    """How often the planted gesture appears at its trigger word, over the events of `clips`.

    `clips` defaults to every clip in `rotations_by_clip`. Returns {"rate": planted / events (None when
    there are no events), "n_events", "n_planted", "per_gesture": {gesture: rate},
    "confusion": {planted gesture: {detected gesture or "none": count}}}.
    """
    if clips is None:
        clips = list(rotations_by_clip)
    missing = [c for c in clips if c not in rotations_by_clip]
    if missing:
        raise ValueError(f"no motion given for clips {missing}")
    templates = gesture_templates(fps, float(relation["gesture_seconds"]))
    wanted = set(clips)
    events = [e for e in relation["events"] if e["clip"] in wanted]
    hits: dict[str, list[bool]] = {}
    confusion: dict[str, dict[str, int]] = {}
    for clip in clips:
        mine = [e for e in events if e["clip"] == clip]
        if not mine:
            continue
        found = classify_onsets(rotations_by_clip[clip], [e["start"] for e in mine], templates, fps)
        for e, g in zip(mine, found):
            hits.setdefault(e["gesture"], []).append(g == e["gesture"])
            row = confusion.setdefault(e["gesture"], {})
            row[g or "none"] = row.get(g or "none", 0) + 1
    n_events = sum(len(v) for v in hits.values())
    n_planted = sum(sum(v) for v in hits.values())
    return {
        "rate": n_planted / n_events if n_events else None,
        "n_events": n_events,
        "n_planted": n_planted,
        "per_gesture": {g: sum(v) / len(v) for g, v in sorted(hits.items())},
        "confusion": {g: dict(sorted(row.items())) for g, row in sorted(confusion.items())},
    }
