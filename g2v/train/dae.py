"""Training of the frame-level DAE (g2v.models.dae): MSE reconstruction through g2v.train.fit (Adam, early
stopping).

Defaults follow the paper (lr 1e-3). The released code's recipe is reachable through the arguments:
lr=5e-4, betas=(0.5, 0.999), grad_clip=5.0, epochs=20, batch_size=128, with
DAEConfig(activation="relu", noise="dropout", dropout=0.0).
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import torch
from torch.nn import functional as F

from g2v.models.batches import iterate_minibatches
from g2v.models.dae import DAE, DAEConfig
from g2v.train.common import resolve_device
from g2v.train.fit import fit


def check_frames(name: str, frames: np.ndarray, dim: int) -> None:
    """Raise ValueError unless frames is a finite (N, dim) array with N >= 1."""
    if frames.ndim != 2 or frames.shape[1] != dim:
        raise ValueError(f"{name}: expected an array of shape (N, {dim}), got {frames.shape}")
    if frames.shape[0] == 0:
        raise ValueError(f"{name}: no frames")
    bad = ~np.isfinite(frames).all(axis=1)
    if bad.any():
        raise ValueError(f"{name}: frame {int(np.argmax(bad))} has non-finite values")


@torch.no_grad()
def evaluate_mse(model: DAE, frames: torch.Tensor, batch_size: int) -> float:
    """Mean squared reconstruction error of the model in eval mode (no corruption)."""
    model.eval()
    total = 0.0
    for idx in iterate_minibatches(frames.shape[0], batch_size, shuffle=False):
        x = frames[idx]
        total += F.mse_loss(model(x), x, reduction="sum").item()
    return total / frames.numel()


def train_dae(train: np.ndarray, val: np.ndarray, config: DAEConfig, *, epochs: int,
              batch_size: int, lr: float = 1e-3, betas: tuple[float, float] = (0.9, 0.999),
              grad_clip: float | None = None, patience: int | None, seed: int,
              device: str | torch.device = "cpu",
              progress: bool = False) -> tuple[DAE, pd.DataFrame, dict[str, float]]:
    """Train a DAE on standardised frames; return (best model on CPU in eval mode, curve, metrics).

    curve columns: epoch, train_loss (the noisy training objective), val_loss (clean val MSE).
    metrics: val_mse of the restored best model, mean_frame_val_mse (MSE of predicting the mean
    training frame for every val frame), ratio = val_mse / mean_frame_val_mse, best_epoch,
    epochs_run.
    """
    train = np.asarray(train, dtype=np.float32)
    val = np.asarray(val, dtype=np.float32)
    check_frames("train frames", train, config.input_dim)
    check_frames("val frames", val, config.input_dim)
    if epochs < 1:
        raise ValueError(f"epochs must be >= 1, got {epochs}")
    dev = resolve_device(device) if isinstance(device, str) else device

    x_train = torch.from_numpy(train).to(dev)
    x_val = torch.from_numpy(val).to(dev)

    def build() -> DAE:
        model = DAE(config)
        model.set_data_std(torch.from_numpy(train.std(axis=0)))
        return model

    def train_loss(model: DAE, idx: torch.Tensor, _generator) -> torch.Tensor:
        x = x_train[idx.to(dev)]
        return F.mse_loss(model(x), x)

    def end_epoch(model: DAE, epoch: int, train_loss: float) -> tuple[float, dict]:
        val_loss = evaluate_mse(model, x_val, batch_size)
        return val_loss, {"epoch": epoch, "train_loss": train_loss, "val_loss": val_loss}

    fitted = fit(build, train_loss, end_epoch, n_train=len(x_train), epochs=epochs, batch_size=batch_size,
                 seed=seed, lr=lr, betas=betas, grad_clip=grad_clip, patience=patience, device=dev, desc="DAE",
                 show_progress=progress)
    model, rows = fitted.model, fitted.rows
    val_mse = evaluate_mse(model, torch.from_numpy(val), batch_size)
    mean_frame_mse = float(((val - train.mean(axis=0)) ** 2).mean())
    metrics = {
        "val_mse": val_mse,
        "mean_frame_val_mse": mean_frame_mse,
        "ratio": val_mse / mean_frame_mse if mean_frame_mse > 0 else float("inf"),
        "best_epoch": int(fitted.best_epoch),
        "epochs_run": len(rows),
    }
    return model, pd.DataFrame(rows, columns=["epoch", "train_loss", "val_loss"]), metrics
