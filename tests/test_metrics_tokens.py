"""Tests of the token metrics (g2v/metrics/tokens.py); BLEU-4 is checked against sacrebleu."""
from __future__ import annotations

import math

import numpy as np
import pytest
import sacrebleu

from g2v.metrics.bleu import bleu4, mean_bleu4
from g2v.metrics.tokens import diversity, perplexity, token_histogram


def test_token_histogram_counts_and_flattens():
    p = token_histogram([0, 0, 1, 3], k=5)
    assert np.allclose(p, [0.5, 0.25, 0.0, 0.25, 0.0])
    assert np.allclose(token_histogram(np.array([[2, 2], [2, 0]]), 3), [0.25, 0.0, 0.75])


def test_token_histogram_rejects_bad_tokens():
    with pytest.raises(ValueError, match=r"\[0, 4\)"):
        token_histogram([0, 4], k=4)
    with pytest.raises(ValueError, match=r"\[0, 4\)"):
        token_histogram([-1, 2], k=4)
    with pytest.raises(ValueError, match="integers"):
        token_histogram([0.5, 1.0], k=4)
    with pytest.raises(ValueError, match="no tokens"):
        token_histogram([], k=4)


@pytest.mark.parametrize("k", [1, 7, 300, 512])
def test_perplexity_of_uniform_histogram_is_k(k):
    assert perplexity(np.full(k, 1.0 / k)) == pytest.approx(k)
    # Unused codes do not count (0 log 0 = 0): uniform over k of 2k codes is still k.
    assert perplexity(np.concatenate([np.full(k, 1.0 / k), np.zeros(k)])) == pytest.approx(k)


def test_perplexity_known_value_and_counts():
    p = np.array([0.5, 0.25, 0.25])
    expected = math.exp(-(0.5 * math.log(0.5) + 0.5 * math.log(0.25)))
    assert perplexity(p) == pytest.approx(expected)
    assert perplexity([2, 1, 1]) == pytest.approx(expected)
    assert perplexity([0, 0, 5]) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        perplexity([0, 0])


def test_diversity_is_hellinger_of_usage():
    truth = token_histogram([0, 1, 2, 3], 8)
    assert diversity(truth, truth) == 0.0
    assert diversity(token_histogram([4, 5], 8), truth) == pytest.approx(1.0)


def _sacrebleu(ref: list[int], hyp: list[int], smooth: str) -> float:
    score = sacrebleu.sentence_bleu(" ".join(map(str, hyp)), [" ".join(map(str, ref))],
                                    smooth_method=smooth, tokenize="none",
                                    use_effective_order=False)
    return score.score / 100.0


def test_bleu_known_values():
    assert bleu4([1, 2, 3, 4, 5], [1, 2, 3, 4, 5]) == pytest.approx(1.0)
    assert bleu4([1, 2, 3, 4, 5], [5, 4, 3, 2, 1]) == 0.0  # no bigram match, unsmoothed
    assert bleu4([1, 2, 3], [1, 2, 3]) == 0.0             # too short for a 4-gram
    # hyp = ref[:4] of a 6-token reference: all precisions 1, brevity penalty exp(1 - 6/4).
    assert bleu4([1, 2, 3, 4, 5, 6], [1, 2, 3, 4]) == pytest.approx(math.exp(-0.5))
    # Clipping: a repeated hypothesis token counts only as often as the reference has it.
    ref, hyp = [7, 1, 2, 3, 4, 5, 6, 8], [7, 7, 1, 2, 3, 4, 5, 6]
    p = [7 / 8, 6 / 7, 5 / 6, 4 / 5]
    assert bleu4(ref, hyp) == pytest.approx(math.exp(sum(map(math.log, p)) / 4))


@pytest.mark.parametrize("smooth", ["none", "exp", "floor", "add-k"])
def test_bleu_matches_sacrebleu_on_random_token_sequences(smooth):
    rng = np.random.default_rng(123)
    n_zero_4gram = 0
    for case in range(300):
        vocab = int(rng.integers(2, 12))  # small vocabularies give partial n-gram matches
        ref = rng.integers(0, vocab, size=int(rng.integers(1, 16))).tolist()
        if case % 3 == 0:  # a perturbed copy of the reference: many high-order matches
            hyp = [t if rng.random() < 0.8 else int(rng.integers(0, vocab)) for t in ref]
            hyp = hyp[: max(1, len(hyp) - int(rng.integers(0, 3)))]
        else:
            hyp = rng.integers(0, vocab, size=int(rng.integers(1, 16))).tolist()
        ours = bleu4(ref, hyp, smooth=smooth)
        assert ours == pytest.approx(_sacrebleu(ref, hyp, smooth), abs=1e-9), (ref, hyp)
        hyp4 = {tuple(hyp[i:i + 4]) for i in range(len(hyp) - 3)}
        ref4 = {tuple(ref[i:i + 4]) for i in range(len(ref) - 3)}
        n_zero_4gram += not (hyp4 & ref4)
    assert n_zero_4gram > 50  # the cases include many with zero 4-gram matches


def test_mean_bleu_is_mean_of_sentence_scores():
    refs = [[1, 2, 3, 4, 5, 6], [1, 1, 2, 2, 3, 3], [9, 8, 7, 6]]
    hyps = [[1, 2, 3, 4, 5, 0], [3, 3, 2, 2, 1, 1], [9, 8, 7, 6]]
    expected = np.mean([bleu4(r, h) for r, h in zip(refs, hyps)])
    assert mean_bleu4(refs, hyps) == pytest.approx(expected)
    # precisions 5/6 4/5 3/4 2/3 -> (1/3)^(1/4); no trigram match -> 0; identical -> 1
    assert mean_bleu4(refs, hyps) == pytest.approx(((1 / 3) ** 0.25 + 0 + 1) / 3)
    with pytest.raises(ValueError, match="references"):
        mean_bleu4(refs, hyps[:2])


def test_bleu_rejects_bad_input():
    with pytest.raises(ValueError, match="smoothing"):
        bleu4([1, 2], [1, 2], smooth="laplace")
    with pytest.raises(ValueError, match="integers"):
        bleu4([1.5, 2.0], [1, 2])
