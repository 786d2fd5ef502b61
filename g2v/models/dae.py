"""Frame-level denoising autoencoder (Gesture2Vec Sec. III-A, IV-A): one 135-D pose -> 40-D code.

Encoder: Linear(input_dim -> latent_dim) + activation; decoder: Linear(latent_dim -> input_dim).

Training-time corruption (`noise`):
- "gaussian" (the paper, eq. 1): x + N(0, (noise_rho * sigma)^2) per dimension, where sigma is the
  per-dimension std of the training data, held in the `data_std` buffer (set it with
  `set_data_std` before training; it is saved with the weights). rho = 0.1 gives the paper's
  "Gaussian noise of standard deviation 0.1" on unit-scale data.
- "dropout" (the released code): Dropout(input_dropout) on the input.

The paper also says "the dropout rate was set to 0.2" without saying where. We read it as
dropout on the bottleneck code (after the activation): the input already has its own corruption,
and dropping code units keeps the decoder from leaning on any single one of the 40 units. Set
dropout=0.0 for the released code's model (which has no bottleneck dropout).

Neither noise nor dropout acts in eval mode, and `encode` never adds noise.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

ACTIVATIONS = ("tanh", "relu")
NOISES = ("gaussian", "dropout")


@dataclass
class DAEConfig:
    input_dim: int = 135
    latent_dim: int = 40
    activation: str = "tanh"      # paper: tanh; released code: relu
    noise: str = "gaussian"       # paper: additive gaussian; released code: input dropout
    noise_rho: float = 0.1        # gaussian noise std as a fraction of each dimension's std
    input_dropout: float = 0.2    # input drop rate when noise == "dropout"
    dropout: float = 0.2          # bottleneck dropout (our reading of the paper's "dropout 0.2")

    def __post_init__(self) -> None:
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"DAEConfig.activation must be one of {ACTIVATIONS}, "
                             f"got {self.activation!r}")
        if self.noise not in NOISES:
            raise ValueError(f"DAEConfig.noise must be one of {NOISES}, got {self.noise!r}")
        if self.input_dim < 1 or self.latent_dim < 1:
            raise ValueError(f"DAEConfig dims must be positive, got input_dim {self.input_dim}, "
                             f"latent_dim {self.latent_dim}")
        for name in ("input_dropout", "dropout"):
            p = getattr(self, name)
            if not 0.0 <= p < 1.0:
                raise ValueError(f"DAEConfig.{name} must be in [0, 1), got {p}")
        if self.noise_rho < 0:
            raise ValueError(f"DAEConfig.noise_rho must be >= 0, got {self.noise_rho}")


class DAE(nn.Module):
    def __init__(self, config: DAEConfig):
        super().__init__()
        self.config = config
        self.encoder = nn.Linear(config.input_dim, config.latent_dim)
        self.activation = nn.Tanh() if config.activation == "tanh" else nn.ReLU()
        self.bottleneck_dropout = nn.Dropout(config.dropout)
        self.input_dropout = nn.Dropout(config.input_dropout)
        self.decoder = nn.Linear(config.latent_dim, config.input_dim)
        self.register_buffer("data_std", torch.ones(config.input_dim))

    def set_data_std(self, std: torch.Tensor) -> None:
        """Set the per-dimension std that scales the gaussian corruption."""
        std = torch.as_tensor(std, dtype=self.data_std.dtype, device=self.data_std.device)
        if std.shape != self.data_std.shape:
            raise ValueError(f"data std must have shape {tuple(self.data_std.shape)}, "
                             f"got {tuple(std.shape)}")
        self.data_std.copy_(std)

    def corrupt(self, x: torch.Tensor) -> torch.Tensor:
        """The training-time input corruption (identity in eval mode)."""
        if not self.training:
            return x
        if self.config.noise == "gaussian":
            return x + torch.randn_like(x) * (self.config.noise_rho * self.data_std)
        return self.input_dropout(x)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        # (B, input_dim) -> (B, latent_dim); clean input, no dropout: the code other stages use
        return self.activation(self.encoder(x))

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        # (B, latent_dim) -> (B, input_dim)
        return self.decoder(z)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # (B, input_dim) -> reconstruction (B, input_dim); corrupted input only in training mode
        z = self.activation(self.encoder(self.corrupt(x)))  # (B, latent_dim)
        z = self.bottleneck_dropout(z)
        return self.decoder(z)
