"""Sizes chosen from the training data: the rules behind every `auto` in params.yaml.

The paper trains on Trinity, about 4 h of training motion, and its sizes (a 512-code book, the released
code's batch of 128 and 10 VQ-VAE epochs) suit that much data. On minutes of motion the same sizes fail:
a 512-code book over a few hundred chunks gives almost every chunk its own token, so no token is seen
often enough for the translator to learn which words go with it (measured on the demo corpus: 411 of 512
codes used by 413 training chunks, translator accuracy 0.013). Every rule here is anchored at the paper's
corpus and scales with one number, N: the non-overlapping `chunk_len`-frame chunks of training motion
(the corpus's own clips; mirrored copies add no new gesture and are not counted). Trinity's 244 minutes
at 20 fps in 20-frame chunks give N = 14,640, written PAPER_CHUNKS below.

- codebook_size: K = 512 * sqrt(N / PAPER_CHUNKS), rounded to the nearest power of two, within [16, 512].
  The square root keeps the average number of chunks per code growing with the corpus (about 28 at the
  paper's scale, about 4 on five minutes of motion) instead of fixed, which is what lets a small corpus
  still have a token for each gesture and its phase.
- vqvae.stride: chunk_len / 4 below N = 3,600 (one hour of training motion in the paper's 1-s chunks),
  chunk_len / 2 (the paper's 10 frames) above: a small corpus needs the extra, shifted chunks to see each gesture at many phases.
- vqvae.batch_size: a power of two near N_train / 32 (N_train: chunks at that stride), within [16, 128], so a
  small corpus still takes 32 optimiser steps an epoch and the paper's corpus gets the released 128.
- vqvae.epochs: enough epochs for VQ_PASSES chunk presentations, within [10, 100]; 10 (the released code)
  at the paper's scale. Early stopping (`patience`) ends training sooner when validation stops improving.
- chunk.window_stride: chunk_len / 4, and at least a quarter of a second, below one hour (every window is
  also a phase-shifted view of its gestures), chunk_len (the released code's 20 frames) above.
- translator.epochs: as for the VQ-VAE, over translator windows.

Every chosen value is recorded with its rule in the stage's manifest ("chosen"), shown by `g2v show` and in
the report. An explicit number in params.yaml or `--set` is always used as given.
"""
from __future__ import annotations

import math
from typing import Any

AUTO = "auto"
PAPER_CHUNKS = 14_640       # Trinity training set: 244 min x 60 s x 20 fps / 20 frames
PAPER_CODEBOOK = 512
MIN_CODEBOOK = 16
ONE_HOUR_CHUNKS = 3_600     # one hour of motion in the paper's 1-s chunks (20 frames at 20 fps)
VQ_PASSES = 30_000          # chunk presentations the VQ-VAE gets on a small corpus
TRANSLATOR_PASSES = 40_000  # window presentations the translator gets on a small corpus


def _pow2(x: float) -> int:
    return 2 ** int(round(math.log2(max(x, 1.0))))


def _clamp(v: int, lo: int, hi: int) -> int:
    return max(lo, min(hi, v))


def codebook_size(n_chunks: int) -> tuple[int, str]:
    k = _clamp(_pow2(PAPER_CODEBOOK * math.sqrt(n_chunks / PAPER_CHUNKS)), MIN_CODEBOOK, PAPER_CODEBOOK)
    return k, (f"512 * sqrt(N / {PAPER_CHUNKS}) to a power of two in [{MIN_CODEBOOK}, 512], "
               f"N = {n_chunks} training chunks")


def chunk_stride(n_chunks: int, chunk_len: int, what: str, min_frames: int = 1) -> tuple[int, str]:
    """min_frames: the finest stride worth taking (translator windows: a quarter of a second, since a
    window of 1-frame chunks shifted by one frame shows its gestures at no phase it has not shown)."""
    small = n_chunks < ONE_HOUR_CHUNKS
    if what == "vqvae":
        stride = max(1, chunk_len // 4) if small else max(1, chunk_len // 2)
    else:
        stride = max(min_frames, chunk_len // 4) if small else chunk_len
    floor = f", at least {min_frames} frames" if small and min_frames > 1 else ""
    return stride, (f"{'chunk_len / 4' if small else ('chunk_len / 2' if what == 'vqvae' else 'chunk_len')}"
                    f"{floor}: N = {n_chunks} training chunks is {'under' if small else 'over'} {ONE_HOUR_CHUNKS} "
                    "(one hour in the paper's 1-s chunks)")


def batch_size(n_samples: int, lo: int, hi: int) -> tuple[int, str]:
    b = _clamp(_pow2(n_samples / 32), lo, hi)
    return b, f"a power of two near {n_samples} samples / 32 steps, in [{lo}, {hi}]"


def epochs(n_samples: int, passes: int, lo: int, hi: int) -> tuple[int, str]:
    e = _clamp(math.ceil(passes / max(n_samples, 1)), lo, hi)
    return e, f"{passes} presentations / {n_samples} samples, in [{lo}, {hi}]"


def resolve(ctx: Any, section: str, key: str, value: Any, choose: tuple[int, str]) -> int:
    """The param's own value, or (for `auto`) the rule's choice, recorded in the manifest."""
    if value != AUTO:
        return int(value)
    chosen, rule = choose
    return ctx.choose(f"{section}.{key}", int(chosen), rule)


def training_chunk_count(meta, n: int) -> int:
    """N of the rules above: non-overlapping n-frame chunks of the training clips (mirrored copies not counted)."""
    own = meta[(meta["split"] == "train") & ~meta["mirrored"].astype(bool)]
    return int(sum(len(rows) // n for _, rows in own.groupby("clip").indices.items()))
