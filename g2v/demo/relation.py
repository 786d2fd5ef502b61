"""Did a system learn a planted corpus's relation? A template detector for the planted gestures.

Used by the evaluate stage on every system's motion (and on the ground truth, as the ceiling): for each
trigger event of relation.json, take the motion from the word's onset over the planted gesture's own
duration, in the 15 canonical joints at the model's fps, and ask which planted gesture it performs.
Everything the detector knows comes from relation.json (version 2, schema in `g2v.demo.corpus`): the
gestures' key poses and durations, the rig's rest pose of the canonical joints and their rotation orders.
So it works for any spec, at any model fps and gesture length.

Templates: each gesture performed at amplitude 1 without jitter, sampled at the motion's own frame times
after the onset (onsets fall anywhere in time, so frame k is compared with the gesture at k / fps - onset
rather than with a template shifted by up to half a frame).

Distance: both the window and the template are taken relative to their own pose at the onset (the mean
of the frames over the 0.1 s up to it): d(W, T) = mean over the window's frames of the Frobenius norm of
(W_t - W_ref) - (T_t - T_ref), all 15 x 3 x 3 entries together. Relative, because speakers stand
differently and drift (each clip has its own rest offsets and a slow posture walk): what a gesture is, is
how the body moves from where it was, not where a nominal rest pose would be. A whole-pose norm, rather
than a mean over joints, keeps a gesture that moves few joints (the nod) well above the small sway and
noise spread over all joints.

Decision: the nearest template (each tried at lags of up to +-`LAG_SECONDS`, so a system that is a little
early or late still counts), accepted only when its distance is below `ACCEPT_RATIO` times that
template's distance from standing still (the motion held at its onset pose). With the default ratio 0.5
the motion must be nearer the gesture than half-way from standing still.

Calibration (bench/planted_calibration.py: each spec's corpus generated for seeds 0-2, its motion read back
from the written BVH files through the built-in joint map and resampled to 20 fps as preprocess does;
ratio = distance / distance from standing still):
- trinity (the default demo, 10 x 30 s, 331 events): planted events score 0.04-0.38 (median 0.13; the nod,
  smallest and quickest, is the highest), a ground-truth planted rate of 1.0 for each seed; windows at
  idle times >= 0.93, at ordinary words (beats among them) >= 0.79, at the 29 spontaneous movements
  >= 0.80 (noise-free: hands 0.82, face 0.84, adjust 0.99, all nearest chest or shrug); the closest pair
  of templates (one performed perfectly, scored against another's) is point against raise, 0.73.
- studio (10 x 60 s, 613 events, rig without Neck1): planted events 0.07-0.40 (median 0.17; the head shake
  highest), rate 1.0 for each seed; idle windows >= 0.89, ordinary words >= 0.89, the 79 spontaneous
  movements >= 0.98 (noise-free: settle 1.01, scratch 1.07, touch 1.21); closest pair wave against expand,
  0.98.
So 0.5 sits in a wide gap on both sides. Delaying the ground truth: rate 1.0 up to 0.15 s (the lag
tolerance), about 0.9 at 0.2 s, 0.7 at 0.3 s, <= 0.06 at 0.4 s and 0 at 0.5 s, for both specs.

Everything here is plain numpy.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from g2v.demo.gestures import KeyTrack, key_track, track_offsets
from g2v.demo.schema import check_relation
from g2v.motion.rotations import euler_to_matrix
from g2v.motion.skeleton import CANONICAL_JOINTS

LAG_SECONDS = 0.15
REFERENCE_SECONDS = 0.1
ACCEPT_RATIO = 0.5

@dataclass(frozen=True)
class Templates:
    """The planted gestures of a relation over the 15 canonical joints, ready to sample at any times."""

    names: tuple[str, ...]
    seconds: Mapping[str, float]
    tracks: Mapping[str, KeyTrack]      # joints named by canonical joint
    rest: np.ndarray                    # (15, 3) rest angles (zero where the rig lacks the joint)
    orders: tuple[str | None, ...]      # rotation order per canonical joint; None = identity

    @classmethod
    def from_relation(cls, relation: Mapping) -> Templates:
        check_relation(relation)
        canonical = relation["rig"]["canonical"]
        source = {c: canonical[c]["joint"] for c in CANONICAL_JOINTS}
        by_joint = {j: c for c, j in source.items() if j is not None}
        rest = {c: np.asarray(canonical[c]["rest"], dtype=np.float64) for c in CANONICAL_JOINTS if source[c]}
        tracks, seconds = {}, {}
        for name, g in relation["gestures"].items():
            keys = [(k["u"], {by_joint[j]: np.asarray(a, dtype=np.float64) for j, a in k["pose"].items()
                              if j in by_joint}) for k in g["keys"]]
            tracks[name] = key_track(keys, rest)
            seconds[name] = float(g["seconds"])
        rest15 = np.stack([rest.get(c, np.zeros(3)) for c in CANONICAL_JOINTS])
        orders = tuple(canonical[c]["order"] if source[c] else None for c in CANONICAL_JOINTS)
        return cls(tuple(relation["gestures"]), seconds, tracks, rest15, orders)

    def sample(self, name: str, times: np.ndarray) -> np.ndarray:
        """(n, 15, 3, 3) rotations of gesture `name` at `times` (n,) seconds after its onset (rest outside)."""
        times = np.asarray(times, dtype=np.float64)
        angles = np.broadcast_to(self.rest, (len(times), 15, 3)).copy()
        index = {c: i for i, c in enumerate(CANONICAL_JOINTS)}
        for joint, offset in track_offsets(self.tracks[name], times / self.seconds[name]).items():
            angles[:, index[joint]] += offset
        out = np.broadcast_to(np.eye(3), (len(times), 15, 3, 3)).copy()
        for order in sorted({o for o in self.orders if o is not None}):
            joints = [i for i, o in enumerate(self.orders) if o == order]
            out[:, joints] = euler_to_matrix(angles[:, joints], order)
        return out


def gesture_templates(relation: Mapping, fps: float = 20.0) -> dict[str, np.ndarray]:
    """Noise-free planted gestures at amplitude 1: name -> (T, 15, 3, 3), T = round(seconds * fps).

    Frame i is at time i / fps after the onset; joints in CANONICAL_JOINTS order; frame 0 is the rest pose.
    """
    t = Templates.from_relation(relation)
    return {name: t.sample(name, np.arange(_n_frames(t.seconds[name], fps)) / fps) for name in t.names}


def _n_frames(seconds: float, fps: float) -> int:
    n = int(round(seconds * fps))
    if n < 1:
        raise ValueError(f"a gesture of {seconds} s at {fps} fps has no frames")
    return n


def _frames(rotations: np.ndarray) -> np.ndarray:
    """(F, 15, 3, 3) -> (F, 135), refusing anything else."""
    rotations = np.asarray(rotations, dtype=np.float64)
    if rotations.ndim != 4 or rotations.shape[1:] != (15, 3, 3):
        raise ValueError(f"rotations must be (F, 15, 3, 3), got {rotations.shape}")
    return rotations.reshape(len(rotations), -1)


def _scores(frames: np.ndarray, onset: float, templates: Templates, fps: float,
            lag_seconds: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Per template: best distance over the lags, and that template's distance from standing still.

    None if the onset is past the motion's end. A window running past the last frame holds the last frame
    (a system's output may end early), one starting before the first holds the first.
    """
    n_frames = len(frames)
    k0 = int(round(onset * fps))
    if k0 >= n_frames:
        return None
    r = max(1, int(round(REFERENCE_SECONDS * fps)))
    max_lag = int(round(lag_seconds * fps))
    lags = np.arange(-max_lag, max_lag + 1)
    best, still = [], []
    for name in templates.names:
        n = _n_frames(templates.seconds[name], fps)
        steps = np.arange(-r, n)                                       # reference frames, then the window
        T = templates.sample(name, (k0 + steps) / fps - onset).reshape(len(steps), -1)
        dT = T[r:] - T[:r + 1].mean(axis=0)                            # (n, 135)
        index = np.clip(k0 + lags[:, None] + steps[None, :], 0, n_frames - 1)  # (L, r + n)
        W = frames[index]                                              # (L, r + n, 135)
        dW = W[:, r:] - W[:, :r + 1].mean(axis=1, keepdims=True)       # (L, n, 135)
        best.append(np.linalg.norm(dW - dT[None], axis=-1).mean(axis=-1).min())
        still.append(np.linalg.norm(dT, axis=-1).mean())
    return np.array(best), np.array(still)


def onset_ratios(rotations: np.ndarray, onset_seconds: float, templates: Templates, fps: float,
                 lag_seconds: float = LAG_SECONDS) -> dict[str, float] | None:
    """Each template's distance at an onset (best lag) / its distance from standing still; None past the end."""
    scores = _scores(_frames(rotations), float(onset_seconds), templates, fps, lag_seconds)
    if scores is None:
        return None
    d, still = scores
    return dict(zip(templates.names, (d / still).tolist()))


def classify_onsets(rotations: np.ndarray, onsets_seconds: Sequence[float], templates: Templates, fps: float, *,
                    lag_seconds: float = LAG_SECONDS, accept_ratio: float = ACCEPT_RATIO) -> list[str | None]:
    """For each onset, the planted gesture the motion (F, 15, 3, 3) at `fps` performs there, or None.

    None when the nearest template is not within `accept_ratio` of its distance from standing still
    (module docstring), or when the onset lies past the end of the motion.
    """
    frames = _frames(rotations)
    out: list[str | None] = []
    for onset in onsets_seconds:
        scores = _scores(frames, float(onset), templates, fps, lag_seconds)
        if scores is None:
            out.append(None)
            continue
        d, still = scores
        k = int(np.argmin(d))
        out.append(templates.names[k] if d[k] < accept_ratio * still[k] else None)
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
    templates = Templates.from_relation(relation)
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
