"""Tests for the text baseline BT (Yoon et al. 2019): model, loss, samples, training, generation.

The learning test plants a relation: after the seed, pose dimension 0 ramps up to +1.5 when the
window's words include "alpha" and down to -1.5 when they include "beta".
"""
from __future__ import annotations

import math
import random

import numpy as np
import pytest
import torch

from g2v.models.bt import BT, BTConfig
from g2v.text.vocab import Vocab
from g2v.models.bt import generate_bt
from g2v.train.bt import BTSample, bt_loss, bt_samples, train_bt

P = 6
FILLER = [f"w{i}" for i in range(10)]


def planted_samples(n: int, seed: int) -> list[BTSample]:
    rng = random.Random(seed)
    t = np.arange(30)[:, None] / 20.0
    out = []
    for _ in range(n):
        alpha = rng.random() < 0.5
        words = [rng.choice(FILLER) for _ in range(rng.randint(1, 4))]
        words.insert(rng.randrange(len(words) + 1), "alpha" if alpha else "beta")
        poses = 0.5 * np.sin(2 * np.pi * t + rng.random() * 6.28 + np.arange(P)[None])
        poses[10:, 0] += (1.5 if alpha else -1.5) * np.minimum(1.0, np.arange(20) / 10.0)
        out.append(BTSample(words, poses.astype(np.float32)))
    return out


def tiny_config(vocab: Vocab, **kw) -> BTConfig:
    base = dict(vocab_size=len(vocab), embed_dim=8, hidden=32, encoder_layers=1,
                decoder_layers=1, pose_dim=P)
    base.update(kw)
    return BTConfig(**base)


@pytest.fixture(scope="module")
def trained():
    torch.set_num_threads(1)
    train, val = planted_samples(160, 0), planted_samples(40, 1)
    vocab = Vocab.build([s.words for s in train])
    cfg = tiny_config(vocab)
    model, curve, metrics = train_bt(train, val, vocab, None, cfg, epochs=8, batch_size=32,
                                     lr=3e-3, patience=3, seed=0)
    return model, curve, metrics, vocab


def test_config_validation():
    with pytest.raises(ValueError, match="n_seed"):
        BTConfig(vocab_size=5, n_frames=10, n_seed=10)
    with pytest.raises(ValueError, match="continuity"):
        BTConfig(vocab_size=5, continuity="jerk")
    assert BTConfig(vocab_size=5).stride == 20


def test_forward_shapes_seed_copy_and_padding():
    vocab = Vocab.build([FILLER])
    cfg = tiny_config(vocab)
    torch.manual_seed(0)
    model = BT(cfg).eval()
    words = torch.tensor([[2, 3, 4, 0, 0], [5, 0, 0, 0, 0]])
    lengths = torch.tensor([3, 1])
    seed = torch.randn(2, cfg.n_seed, P)
    out = model(words, lengths, seed)
    assert out.shape == (2, 30, P)
    assert torch.equal(out[:, 0], seed[:, 0])
    garbage = torch.where(words == 0, torch.randint(2, len(vocab), words.shape), words)
    assert torch.allclose(model(garbage, lengths, seed), out, atol=1e-6)
    assert torch.allclose(model(words[1:, :1], lengths[1:], seed[1:]), out[1:], atol=1e-5)


def test_loss_known_answers():
    cfg = BTConfig(vocab_size=5, pose_dim=P)
    target = torch.randn(3, 30, P)
    loss, parts = bt_loss(target.clone(), target, cfg)
    assert parts["l1"] == 0.0 and parts["continuity"] == 0.0
    # Constant prediction 1: each (sequence, dim) has norm sqrt(29) over frames 1..29.
    ones = torch.ones(3, 30, P)
    zeros = torch.zeros(3, 30, P)
    loss, parts = bt_loss(ones, zeros, cfg)
    assert parts["variance"] == pytest.approx(1 / math.sqrt(29), rel=1e-5)
    assert parts["l1"] == pytest.approx(1.0)
    assert loss.item() == pytest.approx(5.0 - 0.5 / math.sqrt(29), rel=1e-5)
    # A ramp against a flat target: velocity mismatch 0.1 per step; "smoothness" sees the same.
    ramp = (torch.arange(30, dtype=torch.float32) * 0.1)[None, :, None].expand(1, 30, P)
    for mode in ("velocity", "smoothness"):
        _, parts = bt_loss(ramp, torch.zeros(1, 30, P), BTConfig(vocab_size=5, pose_dim=P, continuity=mode))
        assert parts["continuity"] == pytest.approx(0.1, rel=1e-5)
    # A ramp against the same ramp shifted: velocity term 0, smoothness term still 0.1.
    shifted = ramp + 1.0
    _, v = bt_loss(ramp, shifted, BTConfig(vocab_size=5, pose_dim=P, continuity="velocity"))
    _, s = bt_loss(ramp, shifted, BTConfig(vocab_size=5, pose_dim=P, continuity="smoothness"))
    assert v["continuity"] == pytest.approx(0.0, abs=1e-6) and s["continuity"] == pytest.approx(0.1, rel=1e-5)


def test_bt_samples_windows_and_words():
    cfg = BTConfig(vocab_size=5, pose_dim=P)
    poses = np.arange(75 * P, dtype=np.float32).reshape(75, P)
    words, starts, ends = ["a", "b", "c"], [0.1, 1.45, 3.2], [0.4, 1.6, 3.3]
    samples = bt_samples(poses, words, starts, ends, cfg, fps=20.0)
    assert len(samples) == 3  # windows start at frames 0, 20, 40 (60 + 30 > 75)
    assert np.array_equal(samples[1].poses, poses[20:50])
    # Window spans: [0, 1.5), [1, 2.5), [2, 3.5) seconds.
    assert [s.words for s in samples] == [["a", "b"], ["b"], ["c"]]
    assert len(bt_samples(poses, words, starts, ends, cfg, min_words=1)) == 3
    with pytest.raises(ValueError, match="poses"):
        bt_samples(poses[:, :3], words, starts, ends, cfg)


def test_training_lowers_loss_and_the_planted_word_matters(trained):
    model, curve, metrics, vocab = trained
    assert list(curve.columns) == ["epoch", "train_loss", "val_loss", "val_l1"]
    assert curve["train_loss"].iloc[-1] < curve["train_loss"].iloc[0]
    assert curve["val_loss"].min() < curve["val_loss"].iloc[0]
    assert metrics["val_l1"] < 0.5 * metrics["hold_l1"], metrics
    assert metrics["val_l1"] < 0.5 * metrics["mean_pose_l1"], metrics
    words = torch.tensor([[vocab.id("w1"), vocab.id("alpha"), vocab.id("w2")],
                          [vocab.id("w1"), vocab.id("beta"), vocab.id("w2")]])
    seed = torch.zeros(1, 10, P).expand(2, 10, P)
    out = model(words, torch.tensor([3, 3]), seed)
    # The targets differ by about 2.2 on average over frames 10..29 (ramps to +-1.5).
    gap = (out[0, 10:, 0] - out[1, 10:, 0]).mean().item()
    assert gap > 1.0, gap
    rest = (out[0, 10:, 1:] - out[1, 10:, 1:]).abs().mean().item()
    assert rest < gap / 3


def test_training_is_deterministic():
    train, val = planted_samples(48, 2), planted_samples(16, 3)
    vocab = Vocab.build([s.words for s in train])
    cfg = tiny_config(vocab)
    runs = [train_bt(train, val, vocab, None, cfg, epochs=2, batch_size=16, seed=s)[1] for s in (5, 5, 6)]
    assert runs[0].equals(runs[1]) and not runs[0].equals(runs[2])


def test_generate_bt_lengths_seed_and_stitching(trained):
    model, _, _, vocab = trained
    seed_pose = np.full(P, 0.25, dtype=np.float32)
    words, starts, ends = ["alpha", "w1", "beta"], [0.2, 1.2, 2.1], [0.5, 1.5, 2.4]
    for n in (0, 1, 9, 10, 29, 30, 31, 50, 51, 97):
        out = generate_bt(model, vocab, words, starts, ends, n, seed_pose)
        assert out.shape == (n, P) and np.isfinite(out).all()
    out = generate_bt(model, vocab, words, starts, ends, 50, seed_pose)
    assert np.allclose(out[0], seed_pose)  # frame 0 of a window is its seed frame 0

    # Recompute the two windows by hand: [0, 30) with words in [0, 1.5) s, [20, 50) with words
    # in [1, 2.5) s seeded by frames 20..29 of the first; frames 20..29 cross-faded.
    def run(ws, seed):
        ids = torch.tensor([vocab.encode(ws)])
        return model(ids, torch.tensor([len(ws)]), torch.as_tensor(seed)[None])[0].detach().numpy()
    fade = (np.arange(1, 11) / 11.0)[:, None]
    p1 = run(["alpha", "w1"], np.tile(seed_pose, (10, 1)))
    first = p1.copy()
    first[:10] = (1 - fade) * seed_pose + fade * p1[:10]
    p2 = run(["w1", "beta"], first[20:30])
    assert np.allclose(out[:20], first[:20], atol=1e-5)
    assert np.allclose(out[20:30], (1 - fade) * first[20:30] + fade * p2[:10], atol=1e-5)
    assert np.allclose(out[30:50], p2[10:30], atol=1e-5)
