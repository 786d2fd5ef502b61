"""Metrics on gesture-token sequences (integer codebook indices): usage histogram, perplexity and
diversity (Hellinger distance between usage histograms). BLEU-4 is g2v/metrics/bleu.py.
"""
from __future__ import annotations

from typing import Iterable

import numpy as np

from g2v.metrics.kinematic import hellinger

def token_histogram(tokens: Iterable[int] | np.ndarray, k: int) -> np.ndarray:
    """Usage probabilities (k,) of integer tokens in [0, k); any array shape is flattened."""
    t = np.asarray(list(tokens) if not isinstance(tokens, np.ndarray) else tokens).ravel()
    if k < 1:
        raise ValueError(f"codebook size k must be >= 1, got {k}")
    if t.size == 0:
        raise ValueError("no tokens to count")
    if not np.issubdtype(t.dtype, np.integer):
        raise ValueError(f"tokens must be integers, got dtype {t.dtype}")
    if t.min() < 0 or t.max() >= k:
        raise ValueError(f"tokens must lie in [0, {k}), got range [{t.min()}, {t.max()}]")
    return np.bincount(t, minlength=k).astype(np.float64) / t.size


def perplexity(p: np.ndarray) -> float:
    """exp(-sum p log p) of a usage histogram (probabilities or counts), with 0 log 0 = 0.
    A uniform histogram over k tokens gives k; a single token gives 1."""
    p = np.asarray(p, dtype=np.float64)
    if p.ndim != 1 or p.size == 0:
        raise ValueError(f"expected a 1-D histogram, got shape {p.shape}")
    if (p < 0).any() or not np.isfinite(p).all() or p.sum() <= 0:
        raise ValueError("histogram must be non-negative, finite and not all zero")
    p = p / p.sum()
    nz = p[p > 0]
    return float(np.exp(-(nz * np.log(nz)).sum()))


def diversity(p_system: np.ndarray, p_truth: np.ndarray) -> float:
    """Hellinger distance between a system's and the ground truth's token usage histograms."""
    return hellinger(p_system, p_truth)


