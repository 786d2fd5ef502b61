"""Training of the words -> gesture-token translator (g2v.models.translator).

A sample is a `TranslatorWindow` (g2v.models.translation, where decoding lives too): the words overlapping a
window, their start times relative to it, and the window's T gesture tokens.

Training (g2v.train.fit): cross-entropy over the scored positions (1..T-1 with first_token="given", all T
with "predict"), Adam, gradient-norm clipping, early stopping on the teacher-forced validation loss,
the best epoch's weights restored. Validation accuracy and BLEU-4 are measured the way the model
is used: free-running greedy decoding (the true first token given in "given" mode), over the
scored positions only, so a given token never counts as a correct prediction.
"""
from __future__ import annotations

from collections import Counter
from typing import Any, Sequence

import numpy as np
import pandas as pd
import torch

from g2v.metrics.bleu import mean_bleu4
from g2v.models.batches import iterate_minibatches
from g2v.models.translation import WindowTensors, as_window, encode_windows
from g2v.models.translator import Translator, TranslatorConfig
from g2v.text.vocab import PAD, UNK, Vocab
from g2v.train.common import resolve_device
from g2v.train.fit import fit

CURVE_COLUMNS = ["epoch", "train_loss", "val_loss", "val_token_acc", "val_bleu4"]
MONITORS = ("val_loss", "val_token_acc", "last")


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

    train_targets = None if targets is None else targets.to(dev)

    def build() -> Translator:
        model = Translator(config)
        if vectors is not None:
            model.load_word_vectors(vectors)
        return model

    def train_loss(model: Translator, idx: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        b = train_t.batch(idx, dev)
        if word_dropout > 0:
            # Unknown words now and then: the model cannot learn a window by its exact wording.
            drop = (torch.rand(b.words.shape, generator=generator) < word_dropout).to(dev) & (b.words != PAD)
            b.words = torch.where(drop, torch.full_like(b.words, UNK), b.words)
        logits = model(b.words, b.lengths, b.tokens, teacher_forcing_ratio=teacher_forcing,
                       generator=generator, times=b.times)
        return model.sequence_loss(logits, b.tokens, train_targets)

    def end_epoch(model: Translator, epoch: int, train_loss: float) -> tuple[float | None, dict]:
        val_loss = _validation_loss(model, val_t, batch_size, dev)
        acc, bleu = _scores(model, _greedy(model, val_t, batch_size, dev), val_t.tokens)
        watched = None if monitor == "last" else val_loss if monitor == "val_loss" else -acc
        return watched, {"epoch": epoch, "train_loss": train_loss, "val_loss": val_loss, "val_token_acc": acc,
                         "val_bleu4": bleu}

    fitted = fit(build, train_loss, end_epoch, n_train=len(train_w), epochs=epochs, batch_size=batch_size,
                 seed=seed, lr=lr, grad_clip=grad_clip, patience=patience, device=dev, desc="translator",
                 show_progress=progress)
    model, rows = fitted.model, fitted.rows
    cpu = torch.device("cpu")
    acc, bleu = _scores(model, _greedy(model, val_t, batch_size, cpu), val_t.tokens)
    s = model.first_scored_step
    majority = Counter(train_t.tokens[:, s:].reshape(-1).tolist()).most_common(1)[0][0]
    metrics = {
        "val_token_acc": acc,
        "majority_acc": float((val_t.tokens[:, s:] == majority).float().mean()),
        "val_bleu4": bleu,
        "val_loss": _validation_loss(model, val_t, batch_size, cpu),
        "best_epoch": int(fitted.best_epoch) if monitor != "last" else len(rows) - 1,
        "epochs_run": len(rows),
    }
    return model, pd.DataFrame(rows, columns=CURVE_COLUMNS), metrics


