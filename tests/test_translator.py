"""Tests for the vocabulary, the seq2seq translator and its training/decoding loops.

Learning tests use a synthetic corpus with a planted relation: a chunk containing the word
"alpha" has token 3, one containing "beta" token 7, any other chunk a random token in 10..19.
"""
from __future__ import annotations

import json
import random

import numpy as np
import pytest
import torch

from g2v.errors import InputError
from g2v.models.translator import (GenerationContext, Translator, TranslatorConfig,
                                   choose_tokens)
from g2v.text.vocab import PAD, UNK, Vocab
from g2v.models.checkpoint import load_model, save_model
from g2v.models.translation import TranslatorWindow, encode_windows, translate_clip, translate_windows
from g2v.train.translator import train_translator
from conftest import SHARED_DATA

FILLER = [f"w{i}" for i in range(20)]
T = 6
K = 20


def planted_windows(n: int, seed: int, per_chunk: tuple[int, int] = (2, 2)) -> list[TranslatorWindow]:
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        words: list[str] = []
        starts: list[float] = []
        tokens = []
        for c in range(T):
            k = rng.randint(*per_chunk)
            ws = [rng.choice(FILLER) for _ in range(k)]
            r = rng.random()
            if r < 0.25:
                ws[rng.randrange(k)] = "alpha"
                tokens.append(3)
            elif r < 0.5:
                ws[rng.randrange(k)] = "beta"
                tokens.append(7)
            else:
                tokens.append(rng.randint(10, 19))
            words += ws
            starts += sorted(c + 0.95 * rng.random() for _ in range(k))
        out.append(TranslatorWindow(words, starts, tokens))
    return out


@pytest.fixture(scope="module")
def corpus():
    train, val = planted_windows(300, seed=0), planted_windows(100, seed=1)
    vocab = Vocab.build([w.words for w in train])
    vectors = np.random.default_rng(0).normal(size=(len(vocab), 16)).astype(np.float32)
    return train, val, vocab, vectors


def tiny_config(vocab: Vocab, **kw) -> TranslatorConfig:
    base = dict(vocab_size=len(vocab), embed_dim=16, hidden=32, n_tokens=K, token_embed=16,
                dropout=0.1, n_chunks=T)
    base.update(kw)
    return TranslatorConfig(**base)


def batch(windows, vocab, config):
    return encode_windows(windows, vocab, config)


# --- vocabulary -----------------------------------------------------------------------------

def test_vocab_build_orders_by_count_then_alphabet_and_applies_min_count():
    v = Vocab.build([["b", "a", "c", "a"], ["c", "d", "a"]], min_count=2)
    assert v.words == ("<pad>", "<unk>", "a", "c")
    assert v.encode(["c", "a", "zzz", "b"]) == [3, 2, UNK, UNK]
    assert v.id("<pad>") == PAD and len(v) == 4 and "a" in v and "b" not in v
    assert v.decode([2, 3]) == ["a", "c"]
    assert Vocab.build([["x", "y", "x", "z"]], max_size=3).words == ("<pad>", "<unk>", "x")


def test_vocab_json_round_trip_and_bad_input():
    v = Vocab.build([["hello", "world", "hello"]])
    again = Vocab.from_dict(json.loads(json.dumps(v.to_dict())))
    assert again == v
    with pytest.raises(InputError, match="vocab.json.*format"):
        Vocab.from_dict({"words": ["<pad>", "<unk>"]}, path="vocab.json")
    with pytest.raises(InputError, match="repeats 'a'"):
        Vocab.from_dict({"format": "g2v-vocab", "version": 1, "words": ["<pad>", "<unk>", "a", "a"]})
    with pytest.raises(ValueError, match="min_count"):
        Vocab.build([], min_count=0)


# --- helpers --------------------------------------------------------------------------------

def test_word_times_are_in_chunks_from_the_window_start(corpus):
    _, _, vocab, _ = corpus
    cfg = tiny_config(vocab, chunk_seconds=0.5)
    b = encode_windows([TranslatorWindow(["alpha", "beta"], [-0.25, 1.2], [0] * T, [0.25, 1.5]),
                        TranslatorWindow(["beta"], [0.1], [0] * T)], vocab, cfg)
    assert b.times.shape == (2, 2, 2)
    assert torch.allclose(b.times[0], torch.tensor([[-0.5, 0.5], [2.4, 3.0]]))
    # Without end times a word is an instant at its onset.
    assert torch.allclose(b.times[1, 0], torch.tensor([0.2, 0.2]))
    with pytest.raises(ValueError, match="1 words but 2 end times"):
        encode_windows([TranslatorWindow(["alpha"], [0.1], [0] * T, [0.2, 0.3])], vocab, cfg)


def test_config_and_window_validation(corpus):
    _, _, vocab, _ = corpus
    with pytest.raises(ValueError, match="first_token"):
        tiny_config(vocab, first_token="guess")
    with pytest.raises(ValueError, match="n_chunks >= 2"):
        tiny_config(vocab, n_chunks=1)
    cfg = tiny_config(vocab)
    with pytest.raises(ValueError, match="window 0: 2 tokens"):
        encode_windows([TranslatorWindow(["alpha"], [0.1], [1, 2])], vocab, cfg)
    with pytest.raises(ValueError, match=r"window 0: tokens must lie in \[0, 20\)"):
        encode_windows([TranslatorWindow(["alpha"], [0.1], [0, 1, 2, 3, 4, 20])], vocab, cfg)


def test_choose_tokens_topk1_equals_greedy_and_sampling_is_seeded():
    logits = torch.randn(64, K, generator=torch.Generator().manual_seed(0))
    greedy = choose_tokens(logits, "greedy")
    g = torch.Generator().manual_seed(1)
    assert torch.equal(choose_tokens(logits, "sample", top_k=1, generator=g), greedy)
    a = choose_tokens(logits, "sample", generator=torch.Generator().manual_seed(5))
    b = choose_tokens(logits, "sample", generator=torch.Generator().manual_seed(5))
    assert torch.equal(a, b) and not torch.equal(a, greedy)
    # top_k=3 never picks a token outside each row's top 3.
    s = choose_tokens(logits, "sample", top_k=3, generator=g)
    assert (torch.topk(logits, 3).indices == s[:, None]).any(dim=1).all()


# --- model ----------------------------------------------------------------------------------

@pytest.mark.parametrize("mode", ["given", "predict"])
def test_shapes_and_step_convention(corpus, mode):
    train, _, vocab, vectors = corpus
    cfg = tiny_config(vocab, first_token=mode)
    torch.manual_seed(0)
    model = Translator(cfg).eval()
    model.load_word_vectors(vectors)
    b = batch(train[:5], vocab, cfg)
    logits = model(b.words, b.lengths, b.tokens, times=b.times)
    assert logits.shape == (5, T, K)
    out = model.generate(b.words, b.lengths, T, times=b.times, first_token=b.tokens[:, 0])
    assert out.shape == (5, T) and out.dtype == torch.int64
    if mode == "given":
        # Position 0 is the given token, not a prediction; the loss skips it.
        assert torch.equal(logits[:, 0].argmax(-1), b.tokens[:, 0])
        assert torch.equal(out[:, 0], b.tokens[:, 0])
        manual = torch.nn.functional.cross_entropy(logits[:, 1:].reshape(-1, K), b.tokens[:, 1:].reshape(-1))
        assert torch.allclose(model.sequence_loss(logits, b.tokens), manual)
    else:
        manual = torch.nn.functional.cross_entropy(logits.reshape(-1, K), b.tokens.reshape(-1))
        assert torch.allclose(model.sequence_loss(logits, b.tokens), manual)


@pytest.mark.parametrize("mode", ["given", "predict"])
def test_free_running_forward_matches_greedy_generation(corpus, mode):
    train, _, vocab, vectors = corpus
    cfg = tiny_config(vocab, first_token=mode)
    torch.manual_seed(1)
    model = Translator(cfg).eval()
    b = batch(train[:8], vocab, cfg)
    logits = model(b.words, b.lengths, b.tokens, teacher_forcing_ratio=0.0, times=b.times)
    first = b.tokens[:, 0] if mode == "given" else None  # in "predict" mode it would force token 0
    out = model.generate(b.words, b.lengths, T, times=b.times, first_token=first)
    s = model.first_scored_step
    assert torch.equal(logits[:, s:].argmax(-1), out[:, s:])


def test_padding_and_garbage_past_length_do_not_change_outputs(corpus):
    train, _, vocab, vectors = corpus
    cfg = tiny_config(vocab, timing="chunk")
    torch.manual_seed(2)
    model = Translator(cfg).eval()
    model.load_word_vectors(vectors)
    b = batch(train[:4], vocab, cfg)
    ref = model(b.words, b.lengths, b.tokens, times=b.times)
    extra = 7
    words = torch.cat([b.words, torch.randint(2, len(vocab), (4, extra))], dim=1)
    times = torch.cat([b.times, T * torch.rand(4, extra, 2)], dim=1)
    # Fill the already padded tails with real word ids too: only `lengths` may decide.
    mask = torch.arange(words.shape[1])[None] >= b.lengths[:, None]
    words = torch.where(mask, torch.randint(2, len(vocab), words.shape), words)
    got = model(words, b.lengths, b.tokens, times=times)
    assert torch.allclose(got, ref, atol=1e-6)
    # Each window alone (no padding at all) gives the same logits as in the batch.
    for i in range(4):
        n = int(b.lengths[i])
        alone = model(b.words[i:i + 1, :n], b.lengths[i:i + 1], b.tokens[i:i + 1],
                      times=b.times[i:i + 1, :n])
        assert torch.allclose(alone, ref[i:i + 1], atol=1e-5)


def test_empty_window_and_word_times_required(corpus):
    _, _, vocab, _ = corpus
    cfg = tiny_config(vocab, first_token="predict", timing="chunk")
    model = Translator(cfg).eval()
    b = encode_windows([TranslatorWindow([], [], [0] * T)], vocab, cfg)
    assert model.generate(b.words, b.lengths, T, times=b.times).shape == (1, T)
    with pytest.raises(ValueError, match="word times"):
        model.generate(b.words, b.lengths, T)


def test_generation_greedy_deterministic_sampling_seeded_and_context(corpus):
    train, _, vocab, _ = corpus
    cfg = tiny_config(vocab)
    torch.manual_seed(3)
    model = Translator(cfg).train()  # generate must switch dropout off by itself
    b = batch(train[:16], vocab, cfg)
    first = b.tokens[:, 0]
    g1 = model.generate(b.words, b.lengths, T, times=b.times, first_token=first)
    g2 = model.generate(b.words, b.lengths, T, times=b.times, first_token=first)
    assert torch.equal(g1, g2) and model.training
    top1 = model.generate(b.words, b.lengths, T, times=b.times, first_token=first, strategy="sample", top_k=1,
                          generator=torch.Generator().manual_seed(9))
    assert torch.equal(top1, g1)
    s1 = model.generate(b.words, b.lengths, T, times=b.times, first_token=first, strategy="sample",
                        temperature=5.0, generator=torch.Generator().manual_seed(4))
    s2 = model.generate(b.words, b.lengths, T, times=b.times, first_token=first, strategy="sample",
                        temperature=5.0, generator=torch.Generator().manual_seed(4))
    assert torch.equal(s1, s2) and not torch.equal(s1, g1)
    out, ctx = model.generate(b.words, b.lengths, T, times=b.times, first_token=first, return_context=True)
    assert torch.equal(ctx.last_token, out[:, -1])
    nxt = model.generate(b.words, b.lengths, T, times=b.times, context=ctx)
    assert torch.equal(nxt[:, 0], out[:, -1])
    with pytest.raises(ValueError, match="first_token"):
        model.generate(b.words, b.lengths, T, times=b.times)
    pm = Translator(tiny_config(vocab, first_token="predict")).eval()
    forced = pm.generate(b.words, b.lengths, T, times=b.times, context=GenerationContext(torch.full((16,), 5)))
    assert (forced[:, 0] == 5).all()


# --- training -------------------------------------------------------------------------------

def test_training_is_deterministic_for_a_seed(corpus):
    train, val, vocab, vectors = corpus
    cfg = tiny_config(vocab)
    kw = dict(epochs=2, batch_size=64, lr=3e-3, teacher_forcing=0.5)
    m1, c1, _ = train_translator(train[:64], val[:32], vocab, vectors, cfg, seed=11, **kw)
    m2, c2, _ = train_translator(train[:64], val[:32], vocab, vectors, cfg, seed=11, **kw)
    m3, c3, _ = train_translator(train[:64], val[:32], vocab, vectors, cfg, seed=12, **kw)
    assert c1.equals(c2)
    for (k, a), (_, b) in zip(m1.state_dict().items(), m2.state_dict().items()):
        assert torch.equal(a, b), k
    assert not c1["train_loss"].equals(c3["train_loss"])


@pytest.mark.parametrize("mode", ["given", "predict"])
def test_translator_learns_planted_relation(corpus, mode):
    train, val, vocab, vectors = corpus
    cfg = tiny_config(vocab, first_token=mode)
    model, curve, metrics = train_translator(train, val, vocab, vectors, cfg, epochs=14,
                                             batch_size=32, lr=5e-3, patience=4, seed=0)
    assert list(curve.columns) == ["epoch", "train_loss", "val_loss", "val_token_acc", "val_bleu4"]
    assert curve["train_loss"].iloc[-1] < curve["train_loss"].iloc[0]
    # Ceiling ~0.55 (half the chunks are planted, the rest 1-in-10 random); majority ~0.25.
    assert metrics["majority_acc"] < 0.32
    assert metrics["val_token_acc"] > metrics["majority_acc"] + 0.15, metrics
    assert metrics["epochs_run"] == len(curve) and 0 <= metrics["best_epoch"] < len(curve)
    assert not model.training

    # The planted words decode to their tokens.
    out = translate_windows(model, val, vocab)
    hits = [(o[c] == w.tokens[c]) for w, o in zip(val, out) for c in range(model.first_scored_step, T)
            if w.tokens[c] in (3, 7)]
    assert np.mean(hits) > 0.8


def test_frozen_embeddings_stay_put_and_save_load_round_trip(corpus, tmp_path):
    train, val, vocab, vectors = corpus
    cfg = tiny_config(vocab, freeze_embeddings=True)
    model, _, _ = train_translator(train[:64], val[:32], vocab, vectors, cfg, epochs=1,
                                   batch_size=32, seed=0)
    expected = vectors.copy()
    expected[PAD] = 0.0
    assert np.array_equal(model.encoder.embedding.weight.detach().numpy(), expected)
    save_model(tmp_path / "translator.pt", model, cfg)
    again = load_model(tmp_path / "translator.pt", Translator, TranslatorConfig).eval()
    assert translate_windows(again, val[:10], vocab) == translate_windows(model, val[:10], vocab)


def test_translate_clip_covers_the_clip_with_overlapping_windows(corpus):
    _, _, vocab, _ = corpus
    torch.manual_seed(4)
    model = Translator(tiny_config(vocab, timing="chunk")).eval()
    words = ["alpha", "w1", "beta", "w2", "alpha"]
    starts = [0.2, 1.5, 4.1, 7.3, 12.0]
    ends = [s + 0.3 for s in starts]
    for n in (1, 5, 6, 7, 11, 16):
        tokens = translate_clip(model, vocab, words, starts, ends, n, first_token=2)
        assert len(tokens) == n and tokens[0] == 2
    # The second window (chunks 5..10) starts with the first window's last token.
    full = translate_clip(model, vocab, words, starts, ends, 11, first_token=2)
    first = translate_windows(model, [TranslatorWindow(words[:3], starts[:3], [2] * T, ends[:3])], vocab)[0]
    assert full[:T] == first
    second = TranslatorWindow(["w2"], [7.3 - 5.0], [first[-1]] * T, [7.6 - 5.0])
    assert full[T - 1:] == translate_windows(model, [second], vocab)[0]


def test_real_transcript_and_glove_vectors_plumbing():
    """A real Google-ASR transcript and real GloVe rows through vocab, embedding and decoding."""
    from g2v.text.transcripts import read_google_json, words_table
    from g2v.text.vectors import load_vectors

    data = SHARED_DATA
    json_path = data / "genea2020_json" / "jeremy_howard.json"
    glove_path = data / "glove" / "glove.6B.50d.top5000+transcripts.txt"
    if not (json_path.exists() and glove_path.exists()):
        pytest.skip("shared data samples not available")
    table = words_table("jeremy_howard", read_google_json(json_path))
    words = table["norm"].tolist()
    vocab = Vocab.build([words])
    vectors, found = load_vectors(f"fasttext:{glove_path}", list(vocab.words))
    assert found[2:].mean() > 0.9  # the normalised words of a talk are nearly all in GloVe
    cfg = TranslatorConfig(vocab_size=len(vocab), embed_dim=vectors.shape[1], hidden=16,
                           n_tokens=K, token_embed=8, timing="chunk")
    torch.manual_seed(0)
    model = Translator(cfg).eval()
    model.load_word_vectors(vectors)
    the = vocab.id("the")
    assert the != UNK
    assert np.allclose(model.encoder.embedding.weight[the].detach().numpy(), vectors[the])
    n_chunks = int(np.ceil(table["end"].max() / cfg.chunk_seconds))
    tokens = translate_clip(model, vocab, words, table["start"].tolist(), table["end"].tolist(),
                            n_chunks, first_token=0)
    assert len(tokens) == n_chunks and all(0 <= t < K for t in tokens)
