"""The on-disk model format, for every model of the pipeline (the FGD extractor's included).

A checkpoint is a plain dict {"config": asdict(config), "state_dict": tensors} written with torch.save, so
loading needs no pickled classes (weights_only=True) and survives refactors of the module code as long as
parameter names stay the same. Buffers (the FGD extractor's normalisation, the VAE's KMeans centroids) are in
the state dict, so nothing else travels beside the weights.

It lives under models/, not train/: the stages and services that only use a model (chunk, evaluate,
`g2v generate`) load it from here without importing any training code.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, TypeVar

import torch
from torch import nn

M = TypeVar("M", bound=nn.Module)


def state_dict_to_cpu(model: nn.Module) -> dict[str, torch.Tensor]:
    """A detached CPU copy of the model's state dict (safe to keep while training goes on)."""
    return {k: v.detach().to("cpu", copy=True) for k, v in model.state_dict().items()}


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
