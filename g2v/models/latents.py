"""The DAE as the frame codec between 135-D features and the latents the VQ-VAE sees.

With the DAE disabled (the paper's "without DAE" ablation) the codec is the identity, so every later stage
handles both cases through these two functions.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from g2v.models.checkpoint import load_model
from g2v.models.dae import DAE, DAEConfig


def load_frame_codec(dae_dir: Path) -> DAE | None:
    if (dae_dir / "disabled.json").is_file():
        return None
    model = load_model(dae_dir / "model.pt", DAE, DAEConfig)
    model.eval()
    return model


@torch.no_grad()
def encode_frames(codec: DAE | None, x: np.ndarray, batch_size: int = 4096) -> np.ndarray:
    if codec is None:
        return np.asarray(x, dtype=np.float32)
    out = [codec.encode(torch.from_numpy(np.ascontiguousarray(x[i:i + batch_size], dtype=np.float32)))
           for i in range(0, len(x), batch_size)]
    return torch.cat(out).numpy() if out else np.zeros((0, codec.config.latent_dim), np.float32)


@torch.no_grad()
def decode_frames(codec: DAE | None, z: np.ndarray, batch_size: int = 4096) -> np.ndarray:
    if codec is None:
        return np.asarray(z, dtype=np.float32)
    out = [codec.decode(torch.from_numpy(np.ascontiguousarray(z[i:i + batch_size], dtype=np.float32)))
           for i in range(0, len(z), batch_size)]
    return torch.cat(out).numpy() if out else np.zeros((0, codec.config.input_dim), np.float32)
