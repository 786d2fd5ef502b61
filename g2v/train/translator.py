"""Training and decoding for the words -> gesture-token translator (g2v.models.translator).

A sample is a `TranslatorWindow`: the (normalised) words overlapping a window, their start times
in seconds relative to the window start (negative for a word that began before it), and the
window's T gesture tokens (T = config.n_chunks, 6 for 120-frame windows of 20-frame chunks).

Training: cross-entropy over the scored positions (1..T-1 with first_token="given", all T with
"predict"), Adam, gradient-norm clipping, early stopping on the teacher-forced validation loss,
the best epoch's weights restored. Validation accuracy and BLEU-4 are measured the way the model
is used: free-running greedy decoding (the true first token given in "given" mode), over the
scored positions only, so a given token never counts as a correct prediction.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import pandas as pd
import torch

from g2v.metrics.tokens import mean_bleu4
from g2v.models.translator import GenerationContext, Translator, TranslatorConfig
from g2v.text.timing import ClipWords
from g2v.text.vocab import PAD, UNK, Vocab
from g2v.train import common
from g2v.train.common import EarlyStopping, iterate_minibatches, resolve_device, seed_everything

CURVE_COLUMNS = ["epoch", "train_loss", "val_loss", "val_token_acc", "val_bleu4"]
MONITORS = ("val_loss", "val_token_acc", "last")


@dataclass
class TranslatorWindow:
    words: list[str]
    starts: list[float]   # seconds from the window start, one per word
    tokens: list[int]     # the window's gesture tokens (may be empty when only translating)
    ends: list[float] | None = None  # seconds from the window start; None = words without duration


def as_window(item: Any) -> TranslatorWindow:
    """Accept a TranslatorWindow, a (words, starts, tokens[, ends]) tuple or a dict with those keys."""
    if isinstance(item, TranslatorWindow):
        return item
    if isinstance(item, dict):
        ends = item.get("ends")
        return TranslatorWindow(list(item["words"]), list(item["starts"]), list(item.get("tokens", [])),
                                None if ends is None else list(ends))
    words, starts, tokens, *rest = item
    return TranslatorWindow(list(words), list(starts), list(tokens), list(rest[0]) if rest else None)


@dataclass
class WindowTensors:
    words: torch.Tensor    # (N, L) int64, PAD-filled
    lengths: torch.Tensor  # (N,) int64
    times: torch.Tensor    # (N, L, 2) float32: word onset and end in chunks from the window start
    tokens: torch.Tensor | None  # (N, T) int64

    def batch(self, idx: torch.Tensor, device: torch.device) -> "WindowTensors":
        """Rows idx, trimmed to the longest window among them, on device."""
        lengths = self.lengths[idx]
        L = max(int(lengths.max()), 1)
        return WindowTensors(self.words[idx, :L].to(device), lengths.to(device),
                             self.times[idx, :L].to(device),
                             None if self.tokens is None else self.tokens[idx].to(device))


def encode_windows(windows: Sequence[TranslatorWindow], vocab: Vocab, config: TranslatorConfig,
                   with_tokens: bool = True, what: str = "window") -> WindowTensors:
    """Pad the windows into tensors, checking every window's shape and token range."""
    n = len(windows)
    L = max([len(w.words) for w in windows] + [1])
    words = torch.full((n, L), PAD, dtype=torch.int64)
    times = torch.zeros((n, L, 2), dtype=torch.float32)
    lengths = torch.zeros(n, dtype=torch.int64)
    tokens = torch.zeros((n, config.n_chunks), dtype=torch.int64) if with_tokens else None
    for i, w in enumerate(windows):
        if len(w.starts) != len(w.words):
            raise ValueError(f"{what} {i}: {len(w.words)} words but {len(w.starts)} start times")
        if w.ends is not None and len(w.ends) != len(w.words):
            raise ValueError(f"{what} {i}: {len(w.words)} words but {len(w.ends)} end times")
        k = len(w.words)
        lengths[i] = k
        if k:
            words[i, :k] = torch.tensor(vocab.encode(w.words), dtype=torch.int64)
            times[i, :k, 0] = torch.tensor(w.starts, dtype=torch.float32) / config.chunk_seconds
            times[i, :k, 1] = torch.tensor(w.starts if w.ends is None else w.ends,
                                           dtype=torch.float32) / config.chunk_seconds
        if tokens is not None:
            if len(w.tokens) != config.n_chunks:
                raise ValueError(f"{what} {i}: {len(w.tokens)} tokens, expected "
                                 f"config.n_chunks = {config.n_chunks}")
            t = torch.tensor(w.tokens, dtype=torch.int64)
            if (t < 0).any() or (t >= config.n_tokens).any():
                raise ValueError(f"{what} {i}: tokens must lie in [0, {config.n_tokens}), "
                                 f"got {w.tokens}")
            tokens[i] = t
    return WindowTensors(words, lengths, times, tokens)


def token_targets(distances: np.ndarray, smoothing: float) -> torch.Tensor:
    """(K, K) training targets: row y keeps 1 - smoothing on y and spreads `smoothing` over the other tokens
    by how alike their decoded motion is to y's, exp(-d / tau) with tau the median distance from a token to
    its nearest other token. With hundreds of tokens several decode to nearly the same gesture; plain
    cross-entropy punishes predicting one of them as much as predicting a token that moves nothing alike."""
    d = np.asarray(distances, dtype=np.float64)
    K = d.shape[0]
    if d.shape != (K, K):
        raise ValueError(f"token distances must be square, got {d.shape}")
    if not 0.0 <= smoothing < 1.0:
        raise ValueError(f"smoothing must be in [0, 1), got {smoothing}")
    off = d + np.diag(np.full(K, np.inf))
    tau = max(float(np.median(off.min(axis=1))), 1e-12) if K > 1 else 1.0
    w = np.exp(-(off - off.min(axis=1, keepdims=True)) / tau)
    w[~np.isfinite(off)] = 0.0
    w /= np.maximum(w.sum(axis=1, keepdims=True), 1e-12)
    q = smoothing * w
    q[np.arange(K), np.arange(K)] = 1.0 - smoothing if K > 1 else 1.0
    return torch.as_tensor(q, dtype=torch.float32)


@torch.no_grad()
def _validation_loss(model: Translator, data: WindowTensors, batch_size: int,
                     device: torch.device) -> float:
    model.eval()
    total, count = 0.0, 0
    for idx in iterate_minibatches(len(data.lengths), batch_size, shuffle=False):
        b = data.batch(idx, device)
        logits = model(b.words, b.lengths, b.tokens, teacher_forcing_ratio=1.0, times=b.times)
        total += model.sequence_loss(logits, b.tokens).item() * len(idx)
        count += len(idx)
    return total / count


@torch.no_grad()
def _greedy(model: Translator, data: WindowTensors, batch_size: int,
            device: torch.device) -> torch.Tensor:
    out = []
    for idx in iterate_minibatches(len(data.lengths), batch_size, shuffle=False):
        b = data.batch(idx, device)
        first = b.tokens[:, 0] if model.config.first_token == "given" else None
        out.append(model.generate(b.words, b.lengths, b.tokens.shape[1], first_token=first,
                                  times=b.times).cpu())
    return torch.cat(out)


def _scores(model: Translator, predicted: torch.Tensor, truth: torch.Tensor) -> tuple[float, float]:
    """(token accuracy, mean BLEU-4) over the scored positions."""
    s = model.first_scored_step
    p, t = predicted[:, s:], truth[:, s:]
    acc = float((p == t).float().mean())
    bleu = mean_bleu4(t.tolist(), p.tolist())
    return acc, bleu


def train_translator(train_windows: Sequence[Any], val_windows: Sequence[Any], vocab: Vocab,
                     vectors: np.ndarray | None, config: TranslatorConfig, *, epochs: int,
                     batch_size: int, lr: float = 1e-3, teacher_forcing: float = 1.0,
                     patience: int | None = None, seed: int = 0,
                     device: str | torch.device = "cpu", grad_clip: float | None = 5.0,
                     monitor: str = "val_loss", progress: bool = False,
                     targets: torch.Tensor | None = None, word_dropout: float = 0.0
                     ) -> tuple[Translator, pd.DataFrame, dict[str, float]]:
    """Train a translator; return (best model on CPU in eval mode, curve, metrics).

    vectors: (len(vocab), config.embed_dim) float32 initial word embeddings, or None for random.
    monitor: what early stopping and the restored "best" epoch go by: "val_loss" (teacher-forced
    CE, lower is better), "val_token_acc" (free-running greedy accuracy, higher is better) or
    "last" (no early stopping: all epochs, the last one kept, as the released code trains).
    Where many tokens cannot be predicted from the words (idle motion spread over several codes)
    the CE is lowest while the model still predicts the marginal token distribution and rises as
    it becomes sure of the predictable ones.
    curve columns: epoch, train_loss, val_loss (teacher-forced CE), val_token_acc, val_bleu4.
    metrics: val_token_acc, majority_acc (always predicting the most frequent training token),
    val_bleu4, val_loss, best_epoch, epochs_run.
    """
    if monitor not in MONITORS:
        raise ValueError(f"monitor must be one of {MONITORS}, got {monitor!r}")
    if epochs < 1:
        raise ValueError(f"epochs must be >= 1, got {epochs}")
    if not 0.0 <= teacher_forcing <= 1.0:
        raise ValueError(f"teacher_forcing must be in [0, 1], got {teacher_forcing}")
    if config.vocab_size != len(vocab):
        raise ValueError(f"config.vocab_size = {config.vocab_size} but the vocabulary has {len(vocab)} words")
    train_w = [as_window(w) for w in train_windows]
    val_w = [as_window(w) for w in val_windows]
    if not train_w or not val_w:
        raise ValueError(f"need training and validation windows, got {len(train_w)} and {len(val_w)}")
    train_t = encode_windows(train_w, vocab, config, what="train window")
    val_t = encode_windows(val_w, vocab, config, what="val window")
    dev = resolve_device(device) if isinstance(device, str) else device

    seed_everything(seed)
    generator = torch.Generator().manual_seed(seed)
    model = Translator(config)
    if vectors is not None:
        model.load_word_vectors(vectors)
    model.to(dev)
    optimizer = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=lr)
    stopper = EarlyStopping(patience)
    train_targets = None if targets is None else targets.to(dev)

    rows = []
    for epoch in common.progress(range(epochs), "translator", progress, total=epochs):
        model.train()
        total = 0.0
        for idx in iterate_minibatches(len(train_w), batch_size, shuffle=True, generator=generator):
            b = train_t.batch(idx, dev)
            if word_dropout > 0:
                # Unknown words now and then: the model cannot learn a window by its exact wording.
                drop = (torch.rand(b.words.shape, generator=generator) < word_dropout).to(dev) & (b.words != PAD)
                b.words = torch.where(drop, torch.full_like(b.words, UNK), b.words)
            logits = model(b.words, b.lengths, b.tokens, teacher_forcing_ratio=teacher_forcing,
                           generator=generator, times=b.times)
            loss = model.sequence_loss(logits, b.tokens, train_targets)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if grad_clip is not None:
                torch.nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
            optimizer.step()
            total += loss.item() * len(idx)
        val_loss = _validation_loss(model, val_t, batch_size, dev)
        acc, bleu = _scores(model, _greedy(model, val_t, batch_size, dev), val_t.tokens)
        rows.append({"epoch": epoch, "train_loss": total / len(train_w), "val_loss": val_loss,
                     "val_token_acc": acc, "val_bleu4": bleu})
        if monitor != "last" and stopper.step(val_loss if monitor == "val_loss" else -acc, model, epoch):
            break

    stopper.restore(model)
    model.to("cpu").eval()
    cpu = torch.device("cpu")
    acc, bleu = _scores(model, _greedy(model, val_t, batch_size, cpu), val_t.tokens)
    s = model.first_scored_step
    majority = Counter(train_t.tokens[:, s:].reshape(-1).tolist()).most_common(1)[0][0]
    metrics = {
        "val_token_acc": acc,
        "majority_acc": float((val_t.tokens[:, s:] == majority).float().mean()),
        "val_bleu4": bleu,
        "val_loss": _validation_loss(model, val_t, batch_size, cpu),
        "best_epoch": int(stopper.best_epoch) if monitor != "last" else len(rows) - 1,
        "epochs_run": len(rows),
    }
    return model, pd.DataFrame(rows, columns=CURVE_COLUMNS), metrics


def translate_windows(model: Translator, windows: Sequence[Any], vocab: Vocab, *,
                      first_tokens: Sequence[int] | None = None, strategy: str = "greedy",
                      temperature: float = 1.0, top_k: int = 0, seed: int = 0,
                      batch_size: int = 256) -> list[list[int]]:
    """Tokens (T = config.n_chunks each) for every window, decoded independently.

    In "given" mode token 0 comes from first_tokens, else from each window's own tokens[0].
    seed drives sampling (strategy="sample"); greedy decoding ignores it.
    """
    config = model.config
    wins = [as_window(w) for w in windows]
    if not wins:
        return []
    data = encode_windows(wins, vocab, config, with_tokens=False)
    if config.first_token == "given":
        if first_tokens is None:
            if any(not w.tokens for w in wins):
                raise ValueError('first_token="given": pass first_tokens or windows with tokens')
            first_tokens = [w.tokens[0] for w in wins]
        if len(first_tokens) != len(wins):
            raise ValueError(f"{len(first_tokens)} first tokens for {len(wins)} windows")
    first = None if first_tokens is None else torch.as_tensor(list(first_tokens), dtype=torch.int64)
    device = next(model.parameters()).device
    generator = torch.Generator(device=device).manual_seed(seed)
    out: list[list[int]] = []
    for idx in iterate_minibatches(len(wins), batch_size, shuffle=False):
        b = data.batch(idx, device)
        tokens = model.generate(b.words, b.lengths, config.n_chunks,
                                first_token=None if first is None else first[idx].to(device),
                                strategy=strategy, temperature=temperature, top_k=top_k,
                                generator=generator, times=b.times)
        out.extend(tokens.cpu().tolist())
    return out


def translate_clip(model: Translator, vocab: Vocab, words: Sequence[str], starts: Sequence[float],
                   ends: Sequence[float], n_chunks: int, *, first_token: int | None = None,
                   strategy: str = "greedy", temperature: float = 1.0, top_k: int = 0,
                   seed: int = 0) -> list[int]:
    """Tokens for a whole clip of n_chunks chunks from its timed words (seconds from the clip
    start; a word belongs to a window when it overlaps it, g2v.text.timing), covered by windows of T = config.n_chunks chunks with stride T - 1: each window's
    token 0 is the previous window's last token (GenerationContext). The first window's token 0
    is first_token in "given" mode (required there) and predicted in "predict" mode.
    """
    config = model.config
    T = config.n_chunks
    if not len(words) == len(starts) == len(ends):
        raise ValueError(f"{len(words)} words, {len(starts)} starts and {len(ends)} ends")
    if n_chunks < 1:
        return []
    if config.first_token == "given" and first_token is None:
        raise ValueError('first_token="given": pass the first token of the clip')
    if T < 2:
        raise ValueError("covering a clip needs windows of at least 2 tokens")
    clip = ClipWords(list(words), np.asarray(starts, dtype=float), np.asarray(ends, dtype=float))
    device = next(model.parameters()).device
    generator = torch.Generator(device=device).manual_seed(seed)
    context: GenerationContext | None = None
    first = None if first_token is None else torch.tensor([first_token], dtype=torch.int64)
    out: list[int] = []
    chunk0 = 0
    while True:
        t0 = chunk0 * config.chunk_seconds
        ws, ss, es = clip.overlapping(t0, t0 + T * config.chunk_seconds)
        window = TranslatorWindow(ws, [s - t0 for s in ss], [], [e - t0 for e in es])
        b = encode_windows([window], vocab, config, with_tokens=False).batch(torch.tensor([0]), device)
        tokens, context = model.generate(b.words, b.lengths, T,
                                         first_token=None if first is None else first.to(device),
                                         strategy=strategy, temperature=temperature, top_k=top_k,
                                         generator=generator, context=context,
                                         times=b.times, return_context=True)
        row = tokens[0].tolist()
        out.extend(row if not out else row[1:])  # token 0 repeats the previous window's last
        if len(out) >= n_chunks:
            return out[:n_chunks]
        chunk0 += T - 1
