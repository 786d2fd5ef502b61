"""Posture apart from gesture: each clip's frames moved so that its resting posture is the corpus's average.

Speakers stand differently and a recording session drifts: the same person leans a little more in one clip
than in another. Those offsets are a few degrees on every joint at once, while a gesture is tens of degrees on
a few joints, so in a squared error summed over all 135 values they weigh as much as the gestures. Left in,
the chunk autoencoder spends its codes on which clip a chunk came from, and a clip it has not seen (the
validation and test clips) falls between its codes: measured on the demo corpus with per-clip posture, a
KMeans codebook over raw chunks reconstructs validation chunks worse than their mean (ratio 1.03 at 16 codes,
1.01 at 64), with each clip's mean removed 0.68 and 0.66. Words cannot predict a speaker's posture anyway.

Methods (on standardised features, whose origin is the training set's mean pose):
- "clip": subtract each clip's mean frame. Nothing a gesture does within a clip is removed.
- "moving": subtract a running median over `seconds` (robust to gestures shorter than half the window), which
  also removes slow drift within a clip; a long held gesture may be partly taken for posture.
- "none": the paper's representation, absolute poses.
Generated motion therefore stands in the training set's mean posture.
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import median_filter

METHODS = ("clip", "moving", "none")


def centre_clip(x: np.ndarray, method: str, window_frames: int = 0) -> np.ndarray:
    """One clip's standardised frames (F, D) with its posture moved to the origin."""
    if method not in METHODS:
        raise ValueError(f"posture method must be one of {METHODS}, got {method!r}")
    x = np.asarray(x, dtype=np.float32)
    if method == "none" or len(x) == 0:
        return x
    if method == "clip":
        return x - x.mean(axis=0, keepdims=True)
    if window_frames < 1:
        raise ValueError(f"moving posture needs a window of at least one frame, got {window_frames}")
    return x - median_filter(x, size=(window_frames, 1), mode="nearest")
