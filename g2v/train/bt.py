"""Training for the text baseline BT (g2v.models.bt, Yoon et al. 2019).

Samples (`BTSample`): windows of config.n_frames (30) standardised poses taken every
config.stride (20) frames from a clip, with the words overlapping the window (a word's
[start, end) overlaps the window's span, g2v.text.timing); the first
config.n_seed (10) frames serve as the seed.

Loss over the predicted frames 1..n_frames-1 (frame 0 is a copy of the seed), weights from the
config (the released baseline's 5 / 0.1 / 0.5):
    loss = loss_l1 * L1(pred, target)
         + loss_continuity * continuity
         - loss_variance * variance
- continuity, "velocity": mean |diff(pred) - diff(target)| over consecutive frames;
  "smoothness" (the released code): mean |diff(pred)|, which penalises motion itself.
- variance (the released code's term): for every sequence and dimension the L2 norm over time of
  the prediction, summed and divided by the number of predicted values. On standardised poses it
  grows with the distance from the mean pose, so subtracting it pushes away from the static mean
  pose that plain L1 regression collapses to.

Generation (`generate_bt`, in g2v.models.bt) covers a clip with consecutive windows at stride n_frames - n_seed;
each window is seeded with the last n_seed frames produced so far (the first with the given
mean pose) and its prediction of those n_seed frames is cross-faded into what is already there
with linear weights (j + 1) / (n_seed + 1), j = 0..n_seed-1.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pandas as pd
import torch
from torch.nn import functional as F

from g2v.models.batches import iterate_minibatches
from g2v.models.bt import BT, BTConfig, clip_words, encode_words
from g2v.text.vocab import Vocab
from g2v.train.common import resolve_device
from g2v.train.fit import fit

CURVE_COLUMNS = ["epoch", "train_loss", "val_loss", "val_l1"]


@dataclass
class BTSample:
    words: list[str]
    poses: np.ndarray  # (n_frames, pose_dim) float32, standardised; the first n_seed are the seed


def bt_samples(poses: np.ndarray, words: Sequence[str], starts: Sequence[float],
               ends: Sequence[float], config: BTConfig, fps: float = 20.0,
               min_words: int = 0) -> list[BTSample]:
    """Cut one clip (poses (N, pose_dim), timed words in seconds) into BT training windows.

    min_words defaults to 0: generation runs over silent stretches too, so the model should
    see windows without words in training.
    """
    poses = np.asarray(poses, dtype=np.float32)
    if poses.ndim != 2 or poses.shape[1] != config.pose_dim:
        raise ValueError(f"poses: expected shape (N, {config.pose_dim}), got {poses.shape}")
    if fps <= 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    clip = clip_words(words, starts, ends)
    out = []
    for f0 in range(0, poses.shape[0] - config.n_frames + 1, config.stride):
        ws, _, _ = clip.overlapping(f0 / fps, (f0 + config.n_frames) / fps)
        if len(ws) >= min_words:
            out.append(BTSample(ws, poses[f0:f0 + config.n_frames].copy()))
    return out


def bt_loss(pred: torch.Tensor, target: torch.Tensor,
            config: BTConfig) -> tuple[torch.Tensor, dict[str, float]]:
    """The weighted loss of the module docstring on frames 1.. of (B, N, P) windows, and its
    unweighted parts {"l1", "continuity", "variance"}."""
    p, t = pred[:, 1:], target[:, 1:]
    l1 = F.l1_loss(p, t)
    dp = p[:, 1:] - p[:, :-1]
    if config.continuity == "velocity":
        continuity = F.l1_loss(dp, t[:, 1:] - t[:, :-1])
    else:
        continuity = dp.abs().mean()
    variance = torch.linalg.vector_norm(p, dim=1).sum() / p.numel()
    loss = (config.loss_l1 * l1 + config.loss_continuity * continuity
            - config.loss_variance * variance)
    return loss, {"l1": l1.item(), "continuity": continuity.item(), "variance": variance.item()}


@dataclass
class _SampleTensors:
    words: torch.Tensor    # (N, L)
    lengths: torch.Tensor  # (N,)
    poses: torch.Tensor    # (N, n_frames, P)

    def batch(self, idx: torch.Tensor, device: torch.device) -> "_SampleTensors":
        lengths = self.lengths[idx]
        L = max(int(lengths.max()), 1)
        return _SampleTensors(self.words[idx, :L].to(device), lengths.to(device),
                              self.poses[idx].to(device))


def _encode_samples(samples: Sequence[BTSample], vocab: Vocab, config: BTConfig,
                    what: str) -> _SampleTensors:
    shape = (config.n_frames, config.pose_dim)
    for i, s in enumerate(samples):
        if np.shape(s.poses) != shape:
            raise ValueError(f"{what} {i}: poses have shape {np.shape(s.poses)}, expected {shape}")
        if not np.isfinite(s.poses).all():
            raise ValueError(f"{what} {i}: poses contain non-finite values")
    words, lengths = encode_words([s.words for s in samples], vocab)
    poses = torch.from_numpy(np.stack([np.asarray(s.poses, dtype=np.float32) for s in samples]))
    return _SampleTensors(words, lengths, poses)


@torch.no_grad()
def _evaluate(model: BT, data: _SampleTensors, batch_size: int,
              device: torch.device) -> tuple[float, float]:
    """(mean loss, L1 over the generated frames n_seed..) in eval mode."""
    model.eval()
    S = model.config.n_seed
    loss_sum, l1_sum, n = 0.0, 0.0, 0
    for idx in iterate_minibatches(len(data.lengths), batch_size, shuffle=False):
        b = data.batch(idx, device)
        pred = model(b.words, b.lengths, b.poses[:, :S])
        loss_sum += bt_loss(pred, b.poses, model.config)[0].item() * len(idx)
        l1_sum += F.l1_loss(pred[:, S:], b.poses[:, S:]).item() * len(idx)
        n += len(idx)
    return loss_sum / n, l1_sum / n


def train_bt(train_samples: Sequence[BTSample], val_samples: Sequence[BTSample], vocab: Vocab,
             vectors: np.ndarray | None, config: BTConfig, *, epochs: int, batch_size: int,
             lr: float = 5e-4, patience: int | None = None, seed: int = 0,
             device: str | torch.device = "cpu", grad_clip: float | None = 5.0,
             progress: bool = False) -> tuple[BT, pd.DataFrame, dict[str, float]]:
    """Train BT; return (best model on CPU in eval mode, curve, metrics).

    curve columns: epoch, train_loss, val_loss, val_l1 (L1 on the generated frames).
    metrics: val_l1; mean_pose_l1 and hold_l1, the same L1 for predicting the mean training
    pose and for holding the last seed pose (what the model must beat); best_epoch, epochs_run.
    """
    if epochs < 1:
        raise ValueError(f"epochs must be >= 1, got {epochs}")
    if config.vocab_size != len(vocab):
        raise ValueError(f"config.vocab_size = {config.vocab_size} but the vocabulary has {len(vocab)} words")
    if not train_samples or not val_samples:
        raise ValueError(f"need training and validation samples, got {len(train_samples)} "
                         f"and {len(val_samples)}")
    train_t = _encode_samples(train_samples, vocab, config, "train sample")
    val_t = _encode_samples(val_samples, vocab, config, "val sample")
    dev = resolve_device(device) if isinstance(device, str) else device
    S = config.n_seed

    def build() -> BT:
        model = BT(config)
        if vectors is not None:
            model.load_word_vectors(vectors)
        return model

    def train_loss(model: BT, idx: torch.Tensor, _generator) -> torch.Tensor:
        b = train_t.batch(idx, dev)
        return bt_loss(model(b.words, b.lengths, b.poses[:, :S]), b.poses, config)[0]

    def end_epoch(model: BT, epoch: int, train_loss: float) -> tuple[float, dict]:
        val_loss, val_l1 = _evaluate(model, val_t, batch_size, dev)
        return val_loss, {"epoch": epoch, "train_loss": train_loss, "val_loss": val_loss, "val_l1": val_l1}

    fitted = fit(build, train_loss, end_epoch, n_train=len(train_samples), epochs=epochs, batch_size=batch_size,
                 seed=seed, lr=lr, grad_clip=grad_clip, patience=patience, device=dev, desc="BT",
                 show_progress=progress)
    model, rows = fitted.model, fitted.rows
    _, val_l1 = _evaluate(model, val_t, batch_size, torch.device("cpu"))
    target = val_t.poses[:, S:]
    mean_pose = train_t.poses.reshape(-1, config.pose_dim).mean(dim=0)
    metrics = {
        "val_l1": val_l1,
        "mean_pose_l1": float((target - mean_pose).abs().mean()),
        "hold_l1": float((target - val_t.poses[:, S - 1:S]).abs().mean()),
        "best_epoch": int(fitted.best_epoch),
        "epochs_run": len(rows),
    }
    return model, pd.DataFrame(rows, columns=CURVE_COLUMNS), metrics


