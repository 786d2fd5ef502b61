"""Utilities every training loop shares: seeding, devices, early stopping and progress bars.

Minibatches (g2v.models.batches) and the model format (g2v.models.checkpoint) live under models/: inference
uses them too.
"""
from __future__ import annotations

import copy
import random
import sys
from typing import Iterable, TypeVar

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from g2v.models.checkpoint import state_dict_to_cpu

T = TypeVar("T")


def seed_everything(seed: int) -> None:
    """Seed python, numpy and torch so a CPU training run is repeatable."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    if torch.cuda.is_available():
        torch.cuda.manual_seed_all(seed)


def resolve_device(spec: str) -> torch.device:
    """Map "auto" | "cpu" | "cuda" (or "cuda:N") to a torch.device.

    Asking for CUDA on a machine without it is an error rather than a silent CPU fallback: a
    run that was meant for the GPU should not take hours without saying so.
    """
    spec = spec.strip().lower()
    if spec == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if spec == "cpu":
        return torch.device("cpu")
    if spec == "cuda" or spec.startswith("cuda:"):
        if not torch.cuda.is_available():
            raise ValueError(f"device {spec!r} requested but CUDA is not available")
        return torch.device(spec)
    raise ValueError(f"unknown device {spec!r}: expected 'auto', 'cpu' or 'cuda'")


class EarlyStopping:
    """Track the best validation loss, keep a copy of the best weights, say when to stop.

    An epoch counts as an improvement when loss < best - min_delta. After `patience` epochs
    without one, `step` returns True. patience=None never stops early but still keeps the best.
    """

    def __init__(self, patience: int | None, min_delta: float = 0.0):
        if patience is not None and patience < 1:
            raise ValueError(f"patience must be >= 1 or None, got {patience}")
        self.patience = patience
        self.min_delta = min_delta
        self.best_loss = float("inf")
        self.best_epoch = -1
        self.best_state: dict[str, torch.Tensor] | None = None
        self.bad_epochs = 0

    def step(self, loss: float, model: nn.Module, epoch: int) -> bool:
        """Record one epoch's validation loss; return True when training should stop."""
        if loss < self.best_loss - self.min_delta:
            self.best_loss = float(loss)
            self.best_epoch = epoch
            self.best_state = state_dict_to_cpu(model)
            self.bad_epochs = 0
        else:
            self.bad_epochs += 1
        return self.patience is not None and self.bad_epochs >= self.patience

    def restore(self, model: nn.Module) -> None:
        """Load the best weights seen back into the model (no-op if none recorded)."""
        if self.best_state is not None:
            model.load_state_dict(copy.deepcopy(self.best_state))


def progress(iterable: Iterable[T], desc: str, enabled: bool,
             total: int | None = None) -> Iterable[T]:
    """Wrap an iterable in a tqdm bar on stderr when enabled; otherwise return it unchanged."""
    if not enabled:
        return iterable
    return tqdm(iterable, desc=desc, total=total, file=sys.stderr, leave=False,
                dynamic_ncols=True)
