"""Sentence BLEU-4 of gesture-token sequences (integer codebook indices).

A module of its own, importing no other metric: the translator's training reports BLEU-4 every epoch, so
whatever this module imports is part of the translator stage's code hash, and an edit to an evaluation-only
metric (jerk, histograms, FGD) must not retrain the translator (tests/test_codehash.py).

Smoothing. The default is "none": plain BLEU-4 of Papineni et al. with uniform weights over
the 1- to 4-gram clipped precisions and the brevity penalty, computed per sequence; a sequence with
no match at some order (or shorter than 4 tokens) scores 0. That is what makes the paper's small
averages (0.028 for Gesture2Vec, 0.014 for the baseline) possible on short token sequences:
most sequences score 0 and a few exact 4-gram matches lift the mean. "exp", "floor" and "add-k"
are the smoothing methods 3, 1 and 2 of Chen & Cherry (WMT 2014), with the same semantics and
defaults as sacrebleu's sentence BLEU without effective order, so scores can be cross-checked.
Scores are fractions in [0, 1], not percentages.
"""
from __future__ import annotations

import math
from collections import Counter
from typing import Sequence

import numpy as np


BLEU_ORDER = 4


SMOOTH_DEFAULTS: dict[str, float | None] = {"none": None, "exp": None, "floor": 0.1, "add-k": 1.0}


def _ngram_counts(tokens: Sequence[int], n: int) -> Counter:
    return Counter(tuple(tokens[i:i + n]) for i in range(len(tokens) - n + 1))


def _as_token_list(seq: Sequence[int] | np.ndarray, what: str) -> list[int]:
    a = np.asarray(seq)
    if a.ndim != 1:
        raise ValueError(f"{what}: expected a 1-D token sequence, got shape {a.shape}")
    if a.size and not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"{what}: tokens must be integers, got dtype {a.dtype}")
    return [int(x) for x in a]


def bleu4(reference: Sequence[int], hypothesis: Sequence[int], smooth: str = "none",
          smooth_value: float | None = None) -> float:
    """Sentence BLEU-4 of one hypothesis token sequence against one reference, in [0, 1].


    smooth: "none" (default), "exp", "floor" or "add-k" (see the module docstring);
    smooth_value overrides the default constant of "floor" (0.1) and "add-k" (1).
    """
    if smooth not in SMOOTH_DEFAULTS:
        raise ValueError(f"unknown smoothing {smooth!r}: expected one of {sorted(SMOOTH_DEFAULTS)}")
    value = SMOOTH_DEFAULTS[smooth] if smooth_value is None else float(smooth_value)
    ref = _as_token_list(reference, "reference")
    hyp = _as_token_list(hypothesis, "hypothesis")


    correct: list[float] = []
    total: list[float] = []
    for n in range(1, BLEU_ORDER + 1):
        h, r = _ngram_counts(hyp, n), _ngram_counts(ref, n)
        correct.append(float(sum(min(c, r[g]) for g, c in h.items())))  # clipped matches
        total.append(float(max(0, len(hyp) - n + 1)))


    # No unigram match means no match at any order: 0 whatever the smoothing.
    if correct[0] == 0:
        return 0.0
    bp = 1.0 if len(hyp) >= len(ref) else math.exp(1.0 - len(ref) / len(hyp))


    log_sum = 0.0
    exp_halvings = 1.0
    for n in range(BLEU_ORDER):
        c, t = correct[n], total[n]
        if smooth == "add-k" and n > 0:
            c, t = c + value, t + value
        if t == 0:
            return 0.0  # hypothesis shorter than n tokens: this order's precision is 0
        if c > 0:
            precision = c / t
        elif smooth == "exp":
            exp_halvings *= 2.0
            precision = 1.0 / (exp_halvings * t)
        elif smooth == "floor":
            precision = value / t
        else:
            return 0.0
        if precision <= 0:
            return 0.0  # a floor of 0 is no smoothing at all
        log_sum += math.log(precision)
    return bp * math.exp(log_sum / BLEU_ORDER)


def mean_bleu4(references: Sequence[Sequence[int]], hypotheses: Sequence[Sequence[int]],
               smooth: str = "none", smooth_value: float | None = None) -> float:
    """BLEU-4 per (reference, hypothesis) pair, then the plain mean over pairs."""
    if len(references) != len(hypotheses):
        raise ValueError(f"{len(references)} references but {len(hypotheses)} hypotheses")
    if not references:
        raise ValueError("no sequences to score")
    scores = [bleu4(r, h, smooth, smooth_value) for r, h in zip(references, hypotheses)]
    return float(np.mean(scores))
