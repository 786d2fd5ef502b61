"""The FGD feature extractor: a 1-D convolutional autoencoder over short windows of upper-body
joint positions, in the shape the field uses for the Frechet Gesture Distance (Yoon et al. 2020,
GENEA 2020): conv 32-64-64-32 over time, then dense 256-128 to a 32-D feature, and a decoder
that mirrors it. Only the encoder is used for FGD; the decoder exists to train it.

The per-channel normalisation (mean and std of the training windows) lives in buffers, so it is
saved in the state dict and every system's motion is encoded with the same statistics. Callers
pass raw positions (cm) to `encode` and `forward`; normalisation happens inside.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from g2v.models.batches import iterate_minibatches


@dataclass
class FGDExtractorConfig:
    n_joints: int
    window: int = 30          # frames per window (T)
    feature_dim: int = 32     # size of the FGD feature
    batch_norm: bool = True
    negative_slope: float = 0.2  # LeakyReLU

    @property
    def n_channels(self) -> int:
        return self.n_joints * 3

    @property
    def reduced_window(self) -> int:
        # The one stride-2 convolution (kernel 3, padding 1) halves time, rounding up.
        return (self.window + 1) // 2


def _conv_block(cin: int, cout: int, cfg: FGDExtractorConfig, stride: int = 1) -> nn.Sequential:
    layers: list[nn.Module] = [nn.Conv1d(cin, cout, kernel_size=3, stride=stride, padding=1)]
    if cfg.batch_norm:
        layers.append(nn.BatchNorm1d(cout))
    layers.append(nn.LeakyReLU(cfg.negative_slope))
    return nn.Sequential(*layers)


def _dense_block(din: int, dout: int, cfg: FGDExtractorConfig) -> nn.Sequential:
    layers: list[nn.Module] = [nn.Linear(din, dout)]
    if cfg.batch_norm:
        layers.append(nn.BatchNorm1d(dout))
    layers.append(nn.LeakyReLU(cfg.negative_slope))
    return nn.Sequential(*layers)


class FGDExtractor(nn.Module):
    def __init__(self, config: FGDExtractorConfig):
        super().__init__()
        if config.n_joints < 1 or config.window < 2 or config.feature_dim < 1:
            raise ValueError(f"invalid FGD extractor config: {config}")
        self.config = cfg = config
        C, T2 = cfg.n_channels, cfg.reduced_window
        self.register_buffer("mean", torch.zeros(C))
        self.register_buffer("std", torch.ones(C))

        self.enc_conv = nn.Sequential(
            _conv_block(C, 32, cfg),
            _conv_block(32, 64, cfg),
            _conv_block(64, 64, cfg, stride=2),
            _conv_block(64, 32, cfg),
        )
        self.enc_dense = nn.Sequential(
            _dense_block(32 * T2, 256, cfg),
            _dense_block(256, 128, cfg),
            nn.Linear(128, cfg.feature_dim),
        )
        self.dec_dense = nn.Sequential(
            _dense_block(cfg.feature_dim, 128, cfg),
            _dense_block(128, 256, cfg),
            _dense_block(256, 32 * T2, cfg),
        )
        self.dec_conv = nn.Sequential(
            _conv_block(32, 64, cfg),
            _conv_block(64, 64, cfg),
            _conv_block(64, 32, cfg),
            nn.Conv1d(32, C, kernel_size=3, padding=1),
        )

    def set_normalisation(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Store per-channel statistics (C,) of the training windows."""
        C = self.config.n_channels
        mean = torch.as_tensor(mean, dtype=self.mean.dtype).reshape(-1)
        std = torch.as_tensor(std, dtype=self.std.dtype).reshape(-1)
        if mean.shape != (C,) or std.shape != (C,):
            raise ValueError(f"normalisation must have {C} channels, got {tuple(mean.shape)}, "
                             f"{tuple(std.shape)}")
        if not (std > 0).all():
            raise ValueError("normalisation std must be positive")
        self.mean.copy_(mean)
        self.std.copy_(std)

    def normalise(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std      # (B, T, C)

    def _check_input(self, x: torch.Tensor) -> None:
        cfg = self.config
        if x.ndim != 3 or x.shape[1] != cfg.window or x.shape[2] != cfg.n_channels:
            raise ValueError(f"expected windows of shape (B, {cfg.window}, {cfg.n_channels}), "
                             f"got {tuple(x.shape)}")

    def encode_normalised(self, xn: torch.Tensor) -> torch.Tensor:
        """Normalised windows (B, T, C) -> features (B, feature_dim)."""
        h = self.enc_conv(xn.transpose(1, 2))  # (B, 32, T2)
        return self.enc_dense(h.flatten(1))     # (B, D)

    def decode_normalised(self, z: torch.Tensor) -> torch.Tensor:
        """Features (B, D) -> reconstructed normalised windows (B, T, C)."""
        cfg = self.config
        h = self.dec_dense(z).view(z.shape[0], 32, cfg.reduced_window)            # (B, 32, T2)
        h = F.interpolate(h, size=cfg.window, mode="linear", align_corners=False)  # (B, 32, T)
        return self.dec_conv(h).transpose(1, 2)                                  # (B, T, C)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """Raw windows (B, T, J*3) in cm -> FGD features (B, feature_dim)."""
        self._check_input(x)
        return self.encode_normalised(self.normalise(x))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Raw windows (B, T, C) -> (reconstruction (B, T, C), features (B, D)).

        The reconstruction is in normalised units: compare it with self.normalise(x).
        """
        z = self.encode(x)
        return self.decode_normalised(z), z


# --- inference: windows of positions and their features, what evaluate needs of a trained extractor ---

def make_windows(P: np.ndarray, window: int = 30, stride: int = 10) -> np.ndarray:
    """Cut positions (F, J, 3) into float32 windows (N, window, J*3), N = 1 + (F - window) // stride
    (0 when F < window)."""
    P = np.asarray(P)
    if P.ndim != 3 or P.shape[2] != 3:
        raise ValueError(f"expected joint positions of shape (F, J, 3), got {P.shape}")
    if window < 1 or stride < 1:
        raise ValueError(f"window and stride must be positive, got {window}, {stride}")
    F_, J = P.shape[0], P.shape[1]
    flat = P.reshape(F_, J * 3).astype(np.float32)
    if F_ < window:
        return np.zeros((0, window, J * 3), dtype=np.float32)
    starts = range(0, F_ - window + 1, stride)
    return np.stack([flat[s:s + window] for s in starts])


@torch.no_grad()
def extract_features(model: FGDExtractor, P_list: Sequence[np.ndarray], window: int | None = None,
                     stride: int = 10, batch_size: int = 512) -> np.ndarray:
    """FGD features (N, feature_dim) of all windows of all position sequences (F, J, 3).


    window defaults to (and must equal) the model's window; sequences shorter than it add none.
    """
    cfg = model.config
    window = cfg.window if window is None else window
    if window != cfg.window:
        raise ValueError(f"the extractor was trained on {cfg.window}-frame windows, not {window}")
    parts = []
    for i, P in enumerate(P_list):
        w = make_windows(P, window, stride)
        if w.shape[2] != cfg.n_channels:
            raise ValueError(f"sequence {i} has {w.shape[2] // 3} joints, the extractor expects "
                             f"{cfg.n_joints}")
        parts.append(w)
    W = np.concatenate(parts) if parts else np.zeros((0, window, cfg.n_channels), np.float32)
    if W.shape[0] == 0:
        raise ValueError(f"no sequence is at least {window} frames long: no windows to encode")
    model.eval()
    device = next(model.parameters()).device
    x = torch.from_numpy(W)
    feats = [model.encode(x[idx].to(device)).cpu()
             for idx in iterate_minibatches(x.shape[0], batch_size, shuffle=False)]
    return torch.cat(feats).numpy()
