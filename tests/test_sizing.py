"""The rules behind `auto` sizes (g2v/sizing.py): anchored at the paper's corpus, scaled for small ones."""
from __future__ import annotations

import pytest

from g2v import sizing


def test_codebook_reaches_the_papers_512_at_trinity_scale_and_shrinks_with_the_corpus():
    assert sizing.codebook_size(sizing.PAPER_CHUNKS)[0] == 512
    assert sizing.codebook_size(4 * sizing.PAPER_CHUNKS)[0] == 512      # never above the paper's
    assert sizing.codebook_size(210)[0] == 64                            # five minutes of training motion
    assert sizing.codebook_size(20)[0] == sizing.MIN_CODEBOOK
    sizes = [sizing.codebook_size(n)[0] for n in (50, 200, 800, 3200, 12800)]
    assert sizes == sorted(sizes) and all(k & (k - 1) == 0 for k in sizes)  # powers of two, growing
    assert "N = 210" in sizing.codebook_size(210)[1]


def test_strides_are_finer_below_one_hour():
    assert sizing.chunk_stride(1000, 20, "vqvae")[0] == 5
    assert sizing.chunk_stride(sizing.PAPER_CHUNKS, 20, "vqvae")[0] == 10   # the paper's stride
    assert sizing.chunk_stride(1000, 20, "chunk")[0] == 5
    assert sizing.chunk_stride(sizing.PAPER_CHUNKS, 20, "chunk")[0] == 20   # the released code's windows
    assert sizing.chunk_stride(10, 2, "vqvae")[0] == 1
    # Windows of 1-frame chunks still move by a quarter of a second, not by one frame.
    assert sizing.chunk_stride(1000, 1, "chunk", min_frames=5)[0] == 5
    assert sizing.chunk_stride(1000, 20, "chunk", min_frames=5)[0] == 5


def test_epochs_and_batches():
    assert sizing.epochs(57_600, sizing.VQ_PASSES, 10, 100)[0] == 10       # released code at Trinity scale
    assert sizing.epochs(800, sizing.VQ_PASSES, 10, 100)[0] == 38
    assert sizing.epochs(5, sizing.VQ_PASSES, 10, 100)[0] == 100
    assert sizing.batch_size(57_600, 16, 128)[0] == 128
    assert sizing.batch_size(800, 16, 128)[0] == 32
    assert sizing.batch_size(10, 16, 128)[0] == 16


class Ctx:
    def __init__(self):
        self.chosen = {}

    def choose(self, param, value, rule):
        self.chosen[param] = {"value": value, "rule": rule}
        return value


def test_resolve_records_auto_choices_and_honours_explicit_values():
    ctx = Ctx()
    assert sizing.resolve(ctx, "vqvae", "codebook_size", "auto", sizing.codebook_size(210)) == 64
    assert ctx.chosen["vqvae.codebook_size"]["value"] == 64
    assert sizing.resolve(ctx, "vqvae", "epochs", 7, (99, "ignored")) == 7
    assert "vqvae.epochs" not in ctx.chosen
