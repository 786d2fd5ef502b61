"""Kinematic motion metrics of the GENEA 2020 evaluation: average jerk and acceleration, velocity
and acceleration histograms, and the Hellinger distance between histograms.

Everything works on 3D joint positions P of shape (F, J, 3) in cm, sampled at `fps` frames per
second (20 in this project). Derivatives are finite differences along time, scaled by fps^n so
they come out in cm/s^n; the L2 norm is taken over xyz per joint and frame.

Histograms return raw counts so that several sequences (or systems) can be summed before
normalising; `hellinger` normalises its inputs itself.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np


def _check_positions(P: np.ndarray, min_frames: int, what: str) -> np.ndarray:
    P = np.asarray(P, dtype=np.float64)
    if P.ndim != 3 or P.shape[2] != 3:
        raise ValueError(f"{what}: expected joint positions of shape (F, J, 3), got {P.shape}")
    if P.shape[0] < min_frames:
        raise ValueError(f"{what}: needs at least {min_frames} frames, got {P.shape[0]}")
    if not np.isfinite(P).all():
        raise ValueError(f"{what}: joint positions contain NaN or inf")
    return P


def _check_fps(fps: float) -> None:
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")


def derivative_norms(P: np.ndarray, fps: float, order: int) -> np.ndarray:
    """|d^order P / dt^order| per frame and joint, (F - order, J), by finite differences."""
    _check_fps(fps)
    P = _check_positions(P, order + 1, f"derivative of order {order}")
    diff = np.diff(P, n=order, axis=0)                      # (F - order, J, 3)
    return np.linalg.norm(diff, axis=2) * float(fps) ** order


def _average_derivative(P: np.ndarray, fps: float, order: int) -> float:
    # GENEA: mean over frames per joint, then mean over joints (equal weight per joint).
    return float(derivative_norms(P, fps, order).mean(axis=0).mean())


def average_jerk(P: np.ndarray, fps: float) -> float:
    """Mean jerk magnitude (cm/s^3): third difference * fps^3, mean over frames, then joints."""
    return _average_derivative(P, fps, 3)


def average_acceleration(P: np.ndarray, fps: float) -> float:
    """Mean acceleration magnitude (cm/s^2): second difference * fps^2, mean over frames, joints."""
    return _average_derivative(P, fps, 2)


def over_sequences(values: Sequence[float]) -> tuple[float, float]:
    """(mean, std) of per-sequence values; population std (ddof=0) as GENEA's np.std."""
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 1 or v.size == 0:
        raise ValueError(f"expected a non-empty list of per-sequence values, got shape {v.shape}")
    return float(v.mean()), float(v.std())


def histogram_edges(bin_width: float = 1.0, max_value: float = 59.0) -> np.ndarray:
    """Bin edges 0, w, 2w, ..., max_value: GENEA's np.arange(0, max_value + w, w).

    Built from an integer count so that w = 0.05 gives exactly max_value / w bins; a float
    arange can gain or lose the last edge by rounding.
    """
    if not bin_width > 0 or not max_value > 0:
        raise ValueError(f"bin_width and max_value must be positive, got {bin_width}, {max_value}")
    n_bins = int(round(max_value / bin_width))
    if n_bins < 1 or not np.isclose(n_bins * bin_width, max_value, rtol=1e-9, atol=1e-12):
        raise ValueError(f"max_value {max_value} is not a whole number of bins "
                         f"of width {bin_width}")
    return np.arange(n_bins + 1, dtype=np.float64) * bin_width


def _histogram(P: np.ndarray, fps: float, order: int, bin_width: float,
               max_value: float) -> np.ndarray:
    values = derivative_norms(P, fps, order).ravel()
    # np.histogram drops values outside [first edge, last edge]; the last bin is closed.
    counts, _ = np.histogram(values, bins=histogram_edges(bin_width, max_value))
    return counts.astype(np.int64)


def velocity_histogram(P: np.ndarray, fps: float, bin_width: float = 1.0,
                       max_value: float = 59.0) -> np.ndarray:
    """Counts of per-joint, per-frame speeds |diff| * fps (cm/s) in bins of width bin_width."""
    return _histogram(P, fps, 1, bin_width, max_value)


def acceleration_histogram(P: np.ndarray, fps: float, bin_width: float = 1.0,
                           max_value: float = 59.0) -> np.ndarray:
    """Counts of per-joint, per-frame |diff2| * fps^2 (cm/s^2) in bins of width bin_width."""
    return _histogram(P, fps, 2, bin_width, max_value)


def normalise(counts: np.ndarray) -> np.ndarray:
    """Counts -> probabilities summing to 1."""
    c = np.asarray(counts, dtype=np.float64)
    if c.ndim != 1 or c.size == 0:
        raise ValueError(f"expected a 1-D histogram, got shape {c.shape}")
    if (c < 0).any() or not np.isfinite(c).all():
        raise ValueError("histogram has negative or non-finite entries")
    total = c.sum()
    if total <= 0:
        raise ValueError("histogram is empty (all counts zero): nothing fell inside the bins")
    return c / total


def hellinger(p: np.ndarray, q: np.ndarray) -> float:
    """Hellinger distance sqrt(1 - sum_i sqrt(p_i q_i)) between two histograms (counts or
    probabilities; each is normalised first). 0 for equal, 1 for disjoint support."""
    p, q = normalise(p), normalise(q)
    if p.shape != q.shape:
        raise ValueError(f"histograms differ in length: {p.shape[0]} vs {q.shape[0]}")
    # sqrt(0.5 sum (sqrt p - sqrt q)^2) equals sqrt(1 - BC) for normalised histograms, but is exactly 0 for
    # equal ones: 1 - BC can round to 1e-16 either side of 0, whose square root (1e-8) is no longer 0.
    return float(np.sqrt(0.5 * np.sum((np.sqrt(p) - np.sqrt(q)) ** 2)))
