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
from g2v.train.common import EarlyStopping, resolve_device, seed_everything
from g2v.train.common import progress as progress_bar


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

    Returns (model with the best-validation weights, on `device`, in eval mode;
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

    seed_everything(seed)
    dev = resolve_device(device)
    config = FGDExtractorConfig(n_joints=Wt.shape[2] // 3, window=Wt.shape[1],
                                feature_dim=feature_dim)
    model = FGDExtractor(config)
    mean, std = window_statistics(Wt, std_floor)
    model.set_normalisation(torch.from_numpy(mean), torch.from_numpy(std))
    model.to(dev)
    optimiser = torch.optim.Adam(model.parameters(), lr=lr)
    shuffle_gen = torch.Generator().manual_seed(seed)
    xt = torch.from_numpy(np.ascontiguousarray(Wt, dtype=np.float32))
    xv = torch.from_numpy(np.ascontiguousarray(Wv, dtype=np.float32))

    start = time.perf_counter()
    initial_val = evaluate_loss(model, xv)
    stopper = EarlyStopping(patience=None)
    rows = []
    for epoch in progress_bar(range(1, epochs + 1), "fgd extractor", progress, total=epochs):
        model.train()
        loss_sum, seen = 0.0, 0
        for idx in iterate_minibatches(xt.shape[0], batch_size, shuffle=True,
                                       generator=shuffle_gen):
            if len(idx) < 2:
                continue  # batch norm cannot train on a single window; it is reshuffled next epoch
            x = xt[idx].to(dev)
            recon, _ = model(x)
            loss = reconstruction_loss(recon, model.normalise(x))
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            loss_sum += loss.item() * len(idx)
            seen += len(idx)
        val = evaluate_loss(model, xv)
        rows.append({"epoch": epoch, "train_loss": loss_sum / seen, "val_loss": val})
        stopper.step(val, model, epoch)
    stopper.restore(model)
    model.eval()

    curve = pd.DataFrame(rows, columns=["epoch", "train_loss", "val_loss"])
    metrics = {
        "initial_val_loss": initial_val,
        "final_val_loss": rows[-1]["val_loss"],
        "best_val_loss": stopper.best_loss,
        "best_epoch": stopper.best_epoch,
        "epochs": epochs,
        "n_train_windows": int(Wt.shape[0]),
        "n_val_windows": int(Wv.shape[0]),
        "n_parameters": sum(p.numel() for p in model.parameters()),
        "train_seconds": time.perf_counter() - start,
    }
    return model, curve, metrics
