"""One system's metrics against the ground truth on the test clips: the rows of the paper's Table I.

The evaluate stage gathers every system's motion, joint positions and tokens (SystemData) and calls
`system_metrics` once per system; the metrics themselves are in the modules beside this one (kinematic
statistics and histograms, FGD, token usage, BLEU-4) and the planted-gesture rate in g2v/demo/relation.py.
"""
from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgWarning

from g2v.demo.relation import planted_rate
from g2v.metrics.bleu import mean_bleu4
from g2v.metrics.fgd import fgd
from g2v.metrics.kinematic import (acceleration_histogram, average_acceleration, average_jerk, hellinger,
                                   over_sequences, velocity_histogram)
from g2v.metrics.tokens import diversity, perplexity, token_histogram

KINDS = ("velocity", "acceleration")


@dataclass
class SystemData:
    rotations: dict[str, np.ndarray]   # clip -> (F, 15, 3, 3)
    positions: dict[str, np.ndarray]   # clip -> (F, J, 3) in the file's units
    tokens: dict[str, np.ndarray]      # clip -> (F // n,) int64


def kinematic_histograms(positions: Mapping[str, np.ndarray], fps: float, bin_width: float,
                         max_values: Mapping[str, float]) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """Counts summed over clips per kind, and the share of joint-frames beyond each histogram's last edge."""
    counts, beyond = {}, {}
    for kind, order, hist in (("velocity", 1, velocity_histogram), ("acceleration", 2, acceleration_histogram)):
        c = sum(hist(P, fps, bin_width, max_values[kind]) for P in positions.values())
        total = sum(max(0, P.shape[0] - order) * P.shape[1] for P in positions.values())
        counts[kind] = np.asarray(c, dtype=np.int64)
        beyond[kind] = 1.0 - float(counts[kind].sum()) / total if total else math.nan
    return counts, beyond


def _hellinger_or_nan(p: np.ndarray, q: np.ndarray) -> float:
    # An empty histogram (every value beyond the last edge) has no distribution to compare.
    return hellinger(p, q) if p.sum() > 0 and q.sum() > 0 else math.nan


def system_metrics(data: SystemData, truth: SystemData, *, fps: float, bin_width: float,
                   max_values: Mapping[str, float], truth_counts: Mapping[str, np.ndarray],
                   fgd_features: np.ndarray, truth_features: np.ndarray, codebook_size: int,
                   relation: Mapping | None, clips: list[str]
                   ) -> tuple[dict[str, tuple[float, float]], dict[str, np.ndarray], dict | None]:
    """metric -> (value, std), the system's histograms, and its planted-gesture detail (None without one).


    truth_counts and truth_features: the ground truth's histograms and FGD features, computed once.
    """
    nan = math.nan
    out: dict[str, tuple[float, float]] = {}
    out["jerk"] = over_sequences([average_jerk(data.positions[c], fps) for c in clips])
    out["acceleration"] = over_sequences([average_acceleration(data.positions[c], fps) for c in clips])
    counts, beyond = kinematic_histograms(data.positions, fps, bin_width, max_values)
    for kind in KINDS:
        out[f"hellinger_{kind}"] = (_hellinger_or_nan(counts[kind], truth_counts[kind]), nan)
        out[f"{kind}_beyond_bins"] = (beyond[kind], nan)
    with warnings.catch_warnings():
        # A system that holds still has a singular feature covariance; sqrtm warns, and frechet_distance checks
        # the root itself (finite, real), so the warning says nothing the result does not.
        warnings.simplefilter("ignore", LinAlgWarning)
        out["fgd"] = (fgd(truth_features, fgd_features), nan)
    all_tokens = np.concatenate([data.tokens[c] for c in clips])
    truth_tokens = np.concatenate([truth.tokens[c] for c in clips])
    p, q = token_histogram(all_tokens, codebook_size), token_histogram(truth_tokens, codebook_size)
    out["ppl_mt"] = (perplexity(p), nan)
    out["diversity"] = (diversity(p, q), nan)
    out["codes_used"] = (float(np.count_nonzero(p)), nan)
    bleu = [mean_bleu4([truth.tokens[c]], [data.tokens[c]]) for c in clips]
    out["bleu4"] = over_sequences(bleu)
    planted = None
    if relation is not None:
        planted = planted_rate(data.rotations, relation, fps, clips)
        out["planted_rate"] = (nan if planted["rate"] is None else float(planted["rate"]), nan)
    return out, counts, planted
