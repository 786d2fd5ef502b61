"""Utilities every training loop shares: seeding, devices, minibatches, early stopping,
progress bars and the on-disk model format.

The model format is a plain dict {"config": asdict(config), "state_dict": tensors} written with
torch.save, so loading needs no pickled classes (weights_only=True) and survives refactors of the
module code as long as parameter names stay the same.
"""
from __future__ import annotations

import copy
import dataclasses
import random
import sys
from pathlib import Path
from typing import Any, Iterable, Iterator, TypeVar

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

T = TypeVar("T")
M = TypeVar("M", bound=nn.Module)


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


def iterate_minibatches(n: int, batch_size: int, shuffle: bool,
                        generator: torch.Generator | None = None) -> Iterator[torch.Tensor]:
    """Yield int64 index tensors covering range(n) once, in batches of at most batch_size.

    The last batch may be smaller; nothing is dropped, so every sample counts in every epoch.
    """
    if batch_size <= 0:
        raise ValueError(f"batch_size must be positive, got {batch_size}")
    order = torch.randperm(n, generator=generator) if shuffle else torch.arange(n)
    for start in range(0, n, batch_size):
        yield order[start:start + batch_size]


def state_dict_to_cpu(model: nn.Module) -> dict[str, torch.Tensor]:
    """A detached CPU copy of the model's state dict (safe to keep while training goes on)."""
    return {k: v.detach().to("cpu", copy=True) for k, v in model.state_dict().items()}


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


def save_model(path: str | Path, model: nn.Module, config: Any) -> None:
    """Write {"config": asdict(config), "state_dict": CPU tensors} to path."""
    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        raise TypeError(f"config must be a dataclass instance, got {type(config).__name__}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"config": dataclasses.asdict(config), "state_dict": state_dict_to_cpu(model)}
    # Write then rename so a crash never leaves a truncated model behind a valid name.
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)


def load_model(path: str | Path, cls: type[M], config_cls: type,
               map_location: str | torch.device = "cpu") -> M:
    """Rebuild cls(config_cls(**saved_config)), load the saved weights (weights_only) and return
    the model in eval mode (call .train() to fine-tune it)."""
    path = Path(path)
    payload = torch.load(path, map_location=map_location, weights_only=True)
    if not isinstance(payload, dict) or "config" not in payload or "state_dict" not in payload:
        raise ValueError(f"{path}: not a saved model (expected keys 'config' and 'state_dict')")
    known = {f.name for f in dataclasses.fields(config_cls)}
    saved = payload["config"]
    unknown = sorted(set(saved) - known)
    if unknown:
        raise ValueError(f"{path}: config keys {unknown} unknown to {config_cls.__name__}")
    config = config_cls(**saved)
    model = cls(config)
    model.load_state_dict(payload["state_dict"])
    return model.eval()

