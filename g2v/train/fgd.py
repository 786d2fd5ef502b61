"""Training of the FGD feature extractor (g2v/models/fgd.py, which also cuts windows and extracts features).

Windows: joint positions P (F, J, 3) in cm are cut into windows (N, T, J*3) of T frames every
`stride` frames. The extractor is trained on real training-set windows only, with the loss of
the field: L1 between reconstruction and input plus L1 between their time differences (both in
normalised units), Adam. The returned model carries the training windows' per-channel mean and
std, so any system's windows are encoded with the same statistics, and holds the weights of the
epoch with the lowest validation loss.
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np
import pandas as pd
import torch
import torch.nn.functional as F

from g2v.models.batches import iterate_minibatches
from g2v.models.fgd import FGDExtractor, FGDExtractorConfig
from g2v.train.common import resolve_device
from g2v.train.fit import fit


def window_statistics(windows: np.ndarray,
                      std_floor: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel mean and std (C,) over all windows and frames; std floored at std_floor (cm) so
    that a channel that never moves in training (e.g. a joint pinned to the root) is not divided
    by ~0."""
    W = _check_windows(windows, "windows")
    flat = W.reshape(-1, W.shape[2]).astype(np.float64)
    return flat.mean(axis=0), np.maximum(flat.std(axis=0), std_floor)


def reconstruction_loss(recon: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """L1 of positions + L1 of frame-to-frame differences, both (B, T, C) in normalised units."""
    velocity = F.l1_loss(recon[:, 1:] - recon[:, :-1], target[:, 1:] - target[:, :-1])
    return F.l1_loss(recon, target) + velocity


def _check_windows(windows: np.ndarray, what: str) -> np.ndarray:
    W = np.asarray(windows)
    if W.ndim != 3 or W.shape[2] % 3 != 0:
        raise ValueError(f"{what}: expected windows of shape (N, T, J*3), got {W.shape}")
    if W.shape[0] == 0:
        raise ValueError(f"{what}: no windows")
    if not np.isfinite(W).all():
        raise ValueError(f"{what}: windows contain NaN or inf")
    return W


@torch.no_grad()
def evaluate_loss(model: FGDExtractor, windows: torch.Tensor, batch_size: int = 256) -> float:
    """Mean reconstruction loss over windows (N, T, C), in eval mode."""
    model.eval()
    device = next(model.parameters()).device
    total = 0.0
    for idx in iterate_minibatches(windows.shape[0], batch_size, shuffle=False):
        x = windows[idx].to(device)
        recon, _ = model(x)
        # Every window has the same number of elements, so batch-size weighting gives the mean.
        total += float(reconstruction_loss(recon, model.normalise(x))) * len(idx)
    return total / windows.shape[0]


def train_fgd_extractor(windows_train: np.ndarray, windows_val: np.ndarray, *, epochs: int,
                        batch_size: int = 64, lr: float = 5e-4, seed: int,
                        device: str = "cpu", progress: bool = False,
                        feature_dim: int = 32, std_floor: float = 0.01,
                        ) -> tuple[FGDExtractor, pd.DataFrame, dict[str, Any]]:
    """Train the extractor on real windows (N, T, J*3) float32.

    Returns (model with the best-validation weights, on the CPU, in eval mode;
    curve DataFrame [epoch, train_loss, val_loss] for epochs 1..epochs, where train_loss is the
    mean over that epoch's batches in train mode; metrics dict).
    """
    Wt = _check_windows(windows_train, "training windows")
    Wv = _check_windows(windows_val, "validation windows")
    if Wt.shape[1:] != Wv.shape[1:]:
        raise ValueError(f"training windows {Wt.shape[1:]} and validation windows "
                         f"{Wv.shape[1:]} differ in shape")
    if Wt.shape[0] < 2:
        raise ValueError("need at least 2 training windows (batch norm needs batches of >= 2)")
    if epochs < 1:
        raise ValueError(f"epochs must be >= 1, got {epochs}")
    if batch_size < 2:
        raise ValueError(f"batch_size must be >= 2 for batch norm, got {batch_size}")

    dev = resolve_device(device)
    config = FGDExtractorConfig(n_joints=Wt.shape[2] // 3, window=Wt.shape[1],
                                feature_dim=feature_dim)
    xt = torch.from_numpy(np.ascontiguousarray(Wt, dtype=np.float32))
    xv = torch.from_numpy(np.ascontiguousarray(Wv, dtype=np.float32))

    def build() -> FGDExtractor:
        model = FGDExtractor(config)
        mean, std = window_statistics(Wt, std_floor)
        model.set_normalisation(torch.from_numpy(mean), torch.from_numpy(std))
        return model

    initial = []

    def measure_initial(model: FGDExtractor, _generator) -> None:
        initial.append(evaluate_loss(model, xv))

    def train_loss(model: FGDExtractor, idx: torch.Tensor, _generator) -> torch.Tensor:
        x = xt[idx].to(dev)
        recon, _ = model(x)
        return reconstruction_loss(recon, model.normalise(x))

    def end_epoch(model: FGDExtractor, epoch: int, train_loss: float) -> tuple[float, dict]:
        val = evaluate_loss(model, xv)
        # Epochs count from 1 in this curve (epoch 0 would be the untrained model: initial_val_loss).
        return val, {"epoch": epoch + 1, "train_loss": train_loss, "val_loss": val}

    start = time.perf_counter()
    # min_batch 2: batch norm cannot train on a single window; it is reshuffled next epoch.
    fitted = fit(build, train_loss, end_epoch, n_train=xt.shape[0], epochs=epochs, batch_size=batch_size,
                 seed=seed, lr=lr, patience=None, device=dev, desc="fgd extractor", show_progress=progress,
                 min_batch=2, on_start=measure_initial)
    model, rows = fitted.model, fitted.rows

    curve = pd.DataFrame(rows, columns=["epoch", "train_loss", "val_loss"])
    metrics = {
        "initial_val_loss": initial[0],
        "final_val_loss": rows[-1]["val_loss"],
        "best_val_loss": fitted.best_loss,
        "best_epoch": fitted.best_epoch + 1,
        "epochs": epochs,
        "n_train_windows": int(Wt.shape[0]),
        "n_val_windows": int(Wv.shape[0]),
        "n_parameters": sum(p.numel() for p in model.parameters()),
        "train_seconds": time.perf_counter() - start,
    }
    return model, curve, metrics
