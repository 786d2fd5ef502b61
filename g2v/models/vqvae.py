"""Sequence-level autoencoder over n-frame chunks of DAE codes (Gesture2Vec Sec. III-B, IV-B),
with the paper's three bottlenecks (Table III):

- "soft": soft VQ (the proposed model). The codebook mu_1..mu_K and one learned log-variance per
  code define a Gaussian mixture; p_k(z_e) ~ N(z_e; mu_k, sigma_k^2 I); z_q = sum_k p_k mu_k (eq. 4);
  token = argmax_k p_k.
- "hard": nearest-code VQ (eq. 3), the paper's "w/o SoftVQ".
- "none": a plain VAE (mu / log-variance heads, reparameterisation, KL); tokens come from KMeans
  centres fitted afterwards on the training latents (the paper's "w/o VQ"), stored in the
  `centroids` buffer by g2v.train.vqvae.

Loss for soft and hard (eq. 5): MSE(x_hat, x) + MSE(z_q, sg[z_e]) + beta * MSE(z_e, sg[z_q]); the
decoder gets z_e + sg[z_q - z_e] so the reconstruction gradient reaches the encoder (straight
through). The two latent terms are means over latent dimensions (as in the released code) rather
than the paper's summed squared norms, so beta and the reconstruction term stay on one scale
whatever latent_dim is.

Choices the paper leaves open, and the released code's alternatives as options:
- Encoder: Linear(input_dim -> hidden) (input_linear, as released) then an encoder_layers-deep
  bi-GRU; the latent is the concatenated final forward and backward states of one GRU layer
  (latent_layer: -1 = the last layer, the natural reading of "stacking"; the released code uses 0).
  With latent_dim == 2 * hidden (400 = 2 * 200, as in the paper) that concatenation is the latent;
  otherwise a Linear maps it to latent_dim.
- Soft-VQ temperature (soft_scale): the exact density in d = latent_dim dimensions has log-odds
  that scale with d, so at d = 400 p is one-hot for all practical purposes and soft VQ degenerates
  into hard VQ, losing the paper's stated point (every code gets gradient). "per_dim" (default)
  uses the density's d-th root: logit_k = -0.5 * ||z - mu_k||^2 / d / sigma_k^2 - log sigma_k,
  i.e. temperature d; this is the released code's division of the squared distance by the
  dimension. "full" is the exact density. (The released code multiplies by sigma_k instead of
  dividing: it has the normaliser upside down; we use the Gaussian's.)
- Decoder: the latent sets the initial hidden state of a decoder_layers-deep GRU whose input at
  every step is a projection of the latent plus a learned per-step embedding. It is
  bidirectional by default, as the paper says, which is sound here because decoding is not
  autoregressive: every step sees the whole latent.
- Codebook start (codebook_init): "uniform" is the released code's U(-1/K, 1/K), with every
  log-variance at init_logvar. With it, all codes start at one point, so p is uniform, z_q is the
  same for every input, and at the paper's sizes the decoder learns only the mean chunk (measured:
  see bench/vqvae_dead_codes.py). "data" (default) puts the codes on the encoder outputs of K
  random training chunks before the first step and, for soft VQ, sets every log-variance to the
  log of the median per-dimension squared distance between neighbouring codes, so the mixture
  starts neither uniform nor one-hot. The training loop does this via `init_codebook`.
- Dead codes (reseed_dead_codes): codes unused during a training epoch are moved onto random
  encoder outputs (plus noise of reseed_noise times the per-dimension std of those outputs).
  The reseeding itself is done by the training loop via `reseed_codes`. Default on: it raised
  PPL_VQ and lowered reconstruction error on the tiny clustered test data and, given enough steps,
  at the paper's sizes (figures: bench/vqvae_dead_codes.py).
- A chunk's token after training (assign, used by `tokenize`): "encoder" is eq. 3, the code nearest the
  encoder output; "decoded" (default) is the code whose decoding lies nearest the chunk, which is the error
  generation pays and what a token's retrieved chunks should share. Training is the same either way.
- Reconstruction error (velocity_weight, `chunk_error`): the paper's is the MSE of the frames. A weight w adds
  w times the MSE of the frame differences, scaled by the data's value variance over its mean squared frame
  difference (velocity_scale) so that w = 1 weighs the two alike on any corpus. Quick oscillations (a nod, a
  shake) and a gesture's timing change a chunk's frames little but its frame differences much; the same error
  decides `assign`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from g2v.models.batches import iterate_minibatches

QUANTIZERS = ("soft", "hard", "none")
SOFT_SCALES = ("per_dim", "full")
ASSIGNS = ("decoded", "encoder")
CODEBOOK_INITS = ("data", "uniform")


@dataclass
class VQVAEConfig:
    input_dim: int = 40
    chunk_len: int = 20
    hidden: int = 200
    latent_dim: int = 400
    codebook_size: int = 512
    quantizer: str = "soft"          # soft | hard | none (VAE + KMeans)
    beta: float = 0.25               # commitment weight
    encoder_layers: int = 2
    decoder_layers: int = 2
    input_linear: bool = True        # Linear(input_dim -> hidden) before the encoder GRU
    latent_layer: int = -1           # encoder GRU layer whose final states form the latent
    decoder_bidirectional: bool = True
    gru_dropout: float = 0.0         # between stacked GRU layers
    soft_scale: str = "per_dim"      # soft-VQ temperature: per_dim (T = latent_dim) | full (T = 1)
    codebook_init: str = "data"      # data (codes on encoder outputs) | uniform (released code)
    init_logvar: float = -4.0        # initial per-code log-variance (soft, codebook_init uniform)
    kl_weight: float = 1e-3          # VAE ("none") only; KL summed over latent dims, mean over batch
    reseed_dead_codes: bool = True
    reseed_noise: float = 0.01
    soft_decode: str = "code"        # soft VQ: what the decoder sees in training: code (argmax) | mixture (eq. 4)
    soft_codebook_loss: str = "expected"  # expected: sum_k p_k |mu_k - sg z_e|^2 | mixture: MSE(sum_k p_k mu_k, sg z_e)
    anneal_to: float = 1.0           # soft VQ: final logit sharpness (1 = no annealing)
    assign: str = "decoded"          # tokenize: decoded (code whose decoding is nearest) | encoder (eq. 3)
    velocity_weight: float = 0.0     # weight of the frame-difference error beside the frame error (0 = paper)
    velocity_scale: float = 1.0      # the data's value variance / mean squared frame difference (set by training)

    def __post_init__(self) -> None:
        if self.quantizer not in QUANTIZERS:
            raise ValueError(f"VQVAEConfig.quantizer must be one of {QUANTIZERS}, "
                             f"got {self.quantizer!r}")
        if self.soft_scale not in SOFT_SCALES:
            raise ValueError(f"VQVAEConfig.soft_scale must be one of {SOFT_SCALES}, "
                             f"got {self.soft_scale!r}")
        if self.velocity_weight < 0 or self.velocity_scale <= 0:
            raise ValueError(f"VQVAEConfig: need velocity_weight >= 0 and velocity_scale > 0, got "
                             f"{self.velocity_weight} and {self.velocity_scale}")
        if self.assign not in ASSIGNS:
            raise ValueError(f"VQVAEConfig.assign must be one of {ASSIGNS}, got {self.assign!r}")
        if self.codebook_init not in CODEBOOK_INITS:
            raise ValueError(f"VQVAEConfig.codebook_init must be one of {CODEBOOK_INITS}, "
                             f"got {self.codebook_init!r}")
        for name in ("input_dim", "chunk_len", "hidden", "latent_dim", "codebook_size",
                     "encoder_layers", "decoder_layers"):
            if getattr(self, name) < 1:
                raise ValueError(f"VQVAEConfig.{name} must be >= 1, got {getattr(self, name)}")
        if not -self.encoder_layers <= self.latent_layer < self.encoder_layers:
            raise ValueError(f"VQVAEConfig.latent_layer {self.latent_layer} out of range for "
                             f"{self.encoder_layers} encoder layers")


class ChunkEncoder(nn.Module):
    """(B, n, D) chunk -> (B, 2 * hidden) final forward/backward states of one bi-GRU layer."""

    def __init__(self, c: VQVAEConfig):
        super().__init__()
        self.layers = c.encoder_layers
        self.latent_layer = c.latent_layer % c.encoder_layers
        self.proj = nn.Linear(c.input_dim, c.hidden) if c.input_linear else nn.Identity()
        self.gru = nn.GRU(c.hidden if c.input_linear else c.input_dim, c.hidden, c.encoder_layers,
                          batch_first=True, bidirectional=True,
                          dropout=c.gru_dropout if c.encoder_layers > 1 else 0.0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B = x.shape[0]
        _, h_n = self.gru(self.proj(x))                    # (layers * 2, B, H)
        h_n = h_n.view(self.layers, 2, B, -1)[self.latent_layer]  # (2, B, H): forward, backward
        return torch.cat([h_n[0], h_n[1]], dim=-1)         # (B, 2H)


class ChunkDecoder(nn.Module):
    """(B, latent) -> (B, n, D): latent -> initial states and per-step input of a GRU."""

    def __init__(self, c: VQVAEConfig):
        super().__init__()
        self.layers = c.decoder_layers
        self.dirs = 2 if c.decoder_bidirectional else 1
        self.hidden = c.hidden
        self.chunk_len = c.chunk_len
        self.to_state = nn.Linear(c.latent_dim, c.decoder_layers * self.dirs * c.hidden)
        self.to_input = nn.Linear(c.latent_dim, c.hidden)
        # Without a per-step signal the GRU would have to invent time from its own recurrence.
        self.step_embedding = nn.Parameter(torch.zeros(c.chunk_len, c.hidden))
        nn.init.normal_(self.step_embedding, std=0.1)
        self.gru = nn.GRU(c.hidden, c.hidden, c.decoder_layers, batch_first=True,
                          bidirectional=c.decoder_bidirectional,
                          dropout=c.gru_dropout if c.decoder_layers > 1 else 0.0)
        self.out = nn.Linear(self.dirs * c.hidden, c.input_dim)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        B = z.shape[0]
        h0 = torch.tanh(self.to_state(z))                              # (B, layers*dirs*H)
        h0 = h0.view(B, self.layers * self.dirs, self.hidden).transpose(0, 1).contiguous()
        steps = self.to_input(z).unsqueeze(1) + self.step_embedding    # (B, n, H)
        out, _ = self.gru(steps, h0)                                   # (B, n, dirs*H)
        return self.out(out)                                           # (B, n, D)


def squared_distances(z: torch.Tensor, codebook: torch.Tensor) -> torch.Tensor:
    # (B, d), (K, d) -> (B, K); each row depends on its own z only
    d2 = (z * z).sum(-1, keepdim=True) - 2.0 * z @ codebook.t() + (codebook * codebook).sum(-1)
    return d2.clamp_min(0.0)


def vq_losses(z_e: torch.Tensor, z_q: torch.Tensor, beta: float) -> tuple[torch.Tensor, torch.Tensor]:
    """(codebook term MSE(z_q, sg z_e), commitment term beta * MSE(z_e, sg z_q))."""
    return F.mse_loss(z_q, z_e.detach()), beta * F.mse_loss(z_e, z_q.detach())


def chunk_error(recon: torch.Tensor, x: torch.Tensor, c: VQVAEConfig) -> torch.Tensor:
    """Reconstruction loss of (B, n, D) chunks: MSE of the frames plus velocity_weight times the MSE of the
    frame differences, scaled by velocity_scale so that the weight means the same on any data."""
    loss = F.mse_loss(recon, x)
    if c.velocity_weight > 0 and x.shape[1] > 1:
        loss = loss + c.velocity_weight * c.velocity_scale * F.mse_loss(recon.diff(dim=1), x.diff(dim=1))
    return loss


def chunk_features(x: torch.Tensor, c: VQVAEConfig) -> torch.Tensor:
    """(B, n, D) -> (B, F): squared distances between these rows are chunk_error's sum over a chunk, up to
    a constant factor, so the nearest decoded code under it is the nearest in the training loss."""
    B, n, D = x.shape
    feats = [x.reshape(B, -1) / math.sqrt(n * D)]
    if c.velocity_weight > 0 and n > 1:
        scale = math.sqrt(c.velocity_weight * c.velocity_scale / ((n - 1) * D))
        feats.append(x.diff(dim=1).reshape(B, -1) * scale)
    return torch.cat(feats, dim=1)


class SoftQuantizer(nn.Module):
    """Gaussian-mixture soft VQ: z_q = sum_k p_k(z) mu_k with learned per-code log-variance."""

    def __init__(self, c: VQVAEConfig):
        super().__init__()
        K, d = c.codebook_size, c.latent_dim
        self.codebook = nn.Parameter(torch.empty(K, d).uniform_(-1.0 / K, 1.0 / K))
        self.logvar = nn.Parameter(torch.full((K,), float(c.init_logvar)))
        self.temperature = float(d) if c.soft_scale == "per_dim" else 1.0
        self.dim = d
        # Multiplies the logits; the training loop raises it to anneal soft assignments towards hard.
        self.register_buffer("sharpness", torch.tensor(1.0))

    def log_probs(self, z: torch.Tensor) -> torch.Tensor:
        # (B, d) -> (B, K) log p_k(z): Gaussian log-densities (up to a shared constant) / temperature
        d2 = squared_distances(z, self.codebook)                    # (B, K)
        log_density = -0.5 * d2 * torch.exp(-self.logvar) - 0.5 * self.dim * self.logvar
        logits = log_density * (self.sharpness / self.temperature)
        return logits - torch.logsumexp(logits, dim=-1, keepdim=True)

    def forward(self, z_e: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        # (B, d) -> z_q (B, d), tokens (B,), probs (B, K)
        probs = self.log_probs(z_e).exp()                           # (B, K)
        z_q = probs @ self.codebook                                 # (B, d)
        return z_q, probs.argmax(-1), probs


class HardQuantizer(nn.Module):
    """Nearest-code VQ (van den Oord et al.)."""

    def __init__(self, c: VQVAEConfig):
        super().__init__()
        K, d = c.codebook_size, c.latent_dim
        self.codebook = nn.Parameter(torch.empty(K, d).uniform_(-1.0 / K, 1.0 / K))

    def forward(self, z_e: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, None]:
        # (B, d) -> z_q (B, d), tokens (B,), no probabilities
        tokens = squared_distances(z_e, self.codebook).argmin(-1)  # (B,)
        return self.codebook[tokens], tokens, None


class VQVAE(nn.Module):
    def __init__(self, config: VQVAEConfig):
        super().__init__()
        c = self.config = config
        self.encoder = ChunkEncoder(c)
        if c.quantizer == "none":
            self.to_mu = nn.Linear(2 * c.hidden, c.latent_dim)
            self.to_logvar = nn.Linear(2 * c.hidden, c.latent_dim)
            self.quantizer = None
            self.register_buffer("centroids", torch.zeros(c.codebook_size, c.latent_dim))
            self.register_buffer("centroids_fitted", torch.tensor(False))
        else:
            same = c.latent_dim == 2 * c.hidden
            self.to_latent = nn.Identity() if same else nn.Linear(2 * c.hidden, c.latent_dim)
            self.quantizer = SoftQuantizer(c) if c.quantizer == "soft" else HardQuantizer(c)
        self.decoder = ChunkDecoder(c)

    # --- codebook ---------------------------------------------------------------------------
    @property
    def codebook(self) -> torch.Tensor:
        """(K, latent) vectors that tokens stand for: VQ codes, or the KMeans centres for "none"."""
        if self.quantizer is not None:
            return self.quantizer.codebook
        if not bool(self.centroids_fitted):
            raise RuntimeError("VAE tokens need KMeans centroids: call set_centroids first")
        return self.centroids

    def set_centroids(self, centres: torch.Tensor) -> None:
        """Store KMeans centres (K, latent) for a "none" model."""
        if self.quantizer is not None:
            raise RuntimeError("set_centroids is only for quantizer 'none'")
        centres = torch.as_tensor(centres, dtype=self.centroids.dtype, device=self.centroids.device)
        if centres.shape != self.centroids.shape:
            raise ValueError(f"centroids must have shape {tuple(self.centroids.shape)}, "
                             f"got {tuple(centres.shape)}")
        self.centroids.copy_(centres)
        self.centroids_fitted.fill_(True)

    @torch.no_grad()
    def reseed_codes(self, dead: torch.Tensor, samples: torch.Tensor,
                     generator: torch.Generator | None = None) -> None:
        """Move the codes flagged in dead (K,) bool onto samples (n_dead, latent) plus noise."""
        if self.quantizer is None:
            raise RuntimeError("reseed_codes needs a VQ quantizer")
        idx = dead.nonzero().flatten()
        if len(idx) == 0:
            return
        if samples.shape != (len(idx), self.config.latent_dim):
            raise ValueError(f"need {len(idx)} samples of dim {self.config.latent_dim}, "
                             f"got {tuple(samples.shape)}")
        scale = samples.std(0, keepdim=True) if len(samples) > 1 else samples.abs().mean()
        noise = torch.randn(samples.shape, generator=generator).to(samples.device)
        self.quantizer.codebook[idx] = samples + self.config.reseed_noise * scale * noise
        if isinstance(self.quantizer, SoftQuantizer):
            live = ~dead
            # A reseeded code should compete at the spread the live codes have learned.
            fill = self.quantizer.logvar[live].mean() if live.any() else self.config.init_logvar
            self.quantizer.logvar[idx] = fill

    @torch.no_grad()
    def init_codebook(self, samples: torch.Tensor, generator: torch.Generator | None = None) -> None:
        """Put every code on one of samples (K, latent) (encoder outputs) plus reseed noise; for
        soft VQ set all log-variances to log(median per-dim squared distance to the nearest code)."""
        K = self.config.codebook_size
        self.reseed_codes(torch.ones(K, dtype=torch.bool, device=samples.device), samples, generator)
        if isinstance(self.quantizer, SoftQuantizer):
            codes = self.quantizer.codebook
            d2 = squared_distances(codes, codes) / self.config.latent_dim     # (K, K)
            d2.fill_diagonal_(float("inf"))
            nearest = d2.min(-1).values if K > 1 else torch.ones(1, device=codes.device)
            self.quantizer.logvar.fill_(float(nearest.median().clamp_min(1e-8).log()))

    # --- the four steps ---------------------------------------------------------------------
    def encode(self, x: torch.Tensor) -> torch.Tensor:
        # (B, n, D) -> z_e (B, latent); for the VAE, the posterior mean
        feat = self.encoder(x)                                      # (B, 2H)
        return self.to_mu(feat) if self.quantizer is None else self.to_latent(feat)

    def quantize(self, z_e: torch.Tensor
                 ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None, torch.Tensor]:
        """z_e (B, latent) -> (z_q, tokens (B,), probs (B, K) or None, vq_loss scalar).

        z_q is returned in straight-through form, z_e + sg[z_q - z_e]: its value is the quantised
        latent and its gradient flows to the encoder. vq_loss is the codebook plus commitment term
        of eq. (5). For "none", z_q = z_e, vq_loss = 0, and tokens are the nearest KMeans centre
        (all -1 before centroids are fitted).
        """
        if self.quantizer is None:
            zero = z_e.new_zeros(())
            if not bool(self.centroids_fitted):
                unknown = torch.full((z_e.shape[0],), -1, dtype=torch.long, device=z_e.device)
                return z_e, unknown, None, zero
            return z_e, squared_distances(z_e, self.centroids).argmin(-1), None, zero
        z_q, tokens, probs = self.quantizer(z_e)
        codebook_term, commit_term = vq_losses(z_e, z_q, self.config.beta)
        return z_e + (z_q - z_e).detach(), tokens, probs, codebook_term + commit_term

    def decode(self, z_q: torch.Tensor) -> torch.Tensor:
        # (B, latent) -> (B, n, D)
        return self.decoder(z_q)

    def decode_tokens(self, tokens: torch.Tensor) -> torch.Tensor:
        # (B,) int64 -> (B, n, D), decoding each token's code vector (or KMeans centre), as in
        # Algorithm 1
        return self.decoder(self.codebook[tokens])

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        """x (B, n, D) -> (recon (B, n, D), tokens (B,), losses dict with "total")."""
        if self.quantizer is None:
            return self._forward_vae(x)
        z_e = self.encode(x)                                        # (B, latent)
        z_q, tokens, probs = self.quantizer(z_e)                    # (B, latent), (B,)
        c = self.config
        if probs is not None and c.soft_decode == "code":
            hard = self.quantizer.codebook[tokens]
            if c.soft_codebook_loss == "expected":
                d2 = squared_distances(z_e.detach(), self.quantizer.codebook) / c.latent_dim  # (B, K)
                codebook_term = (probs * d2).sum(-1).mean()
            else:
                codebook_term = F.mse_loss(z_q, z_e.detach())
            commit_term = c.beta * F.mse_loss(z_e, hard.detach())
            recon = self.decode(z_e + (hard - z_e).detach())
        else:
            codebook_term, commit_term = vq_losses(z_e, z_q, self.config.beta)
            recon = self.decode(z_e + (z_q - z_e).detach())             # (B, n, D)
        recon_loss = F.mse_loss(recon, x)
        fit_loss = chunk_error(recon, x, c)
        losses = {"recon": recon_loss, "codebook": codebook_term, "commit": commit_term,
                  "total": fit_loss + codebook_term + commit_term}
        return recon, tokens, losses

    def _forward_vae(self, x: torch.Tensor
                     ) -> tuple[torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        feat = self.encoder(x)                                      # (B, 2H)
        mu, logvar = self.to_mu(feat), self.to_logvar(feat)         # (B, latent) each
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar) if self.training else mu
        recon = self.decode(z)
        _, tokens, _, _ = self.quantize(mu)
        recon_loss = F.mse_loss(recon, x)
        kl = (-0.5 * (1.0 + logvar - mu.pow(2) - logvar.exp()).sum(-1)).mean()
        losses = {"recon": recon_loss, "kl": kl,
                  "total": chunk_error(recon, x, self.config) + self.config.kl_weight * kl}
        return recon, tokens, losses


# --- inference: the stages that only use a trained model (chunk, evaluate) need nothing from train/ ---

def check_chunks(name: str, chunks: np.ndarray, config: VQVAEConfig) -> None:
    """Raise ValueError unless chunks is a finite (N, chunk_len, input_dim) array with N >= 1."""
    want = (config.chunk_len, config.input_dim)
    if chunks.ndim != 3 or chunks.shape[1:] != want:
        raise ValueError(f"{name}: expected shape (N, {want[0]}, {want[1]}), got {chunks.shape}")
    if chunks.shape[0] == 0:
        raise ValueError(f"{name}: no chunks")
    bad = ~np.isfinite(chunks).all(axis=(1, 2))
    if bad.any():
        raise ValueError(f"{name}: chunk {int(np.argmax(bad))} has non-finite values")


@torch.no_grad()
def encode_all(model: VQVAE, chunks: torch.Tensor, batch_size: int) -> torch.Tensor:
    """z_e (N, latent) for every chunk, in eval mode (the VAE's posterior means)."""
    model.eval()
    return torch.cat([model.encode(chunks[idx]) for idx in
                      iterate_minibatches(len(chunks), batch_size, shuffle=False)])


@torch.no_grad()
def tokenize(model: VQVAE, chunks: np.ndarray, batch_size: int = 256) -> np.ndarray:
    """Token id per chunk, (N, n, D) -> (N,) int64, with the model in eval mode.

    config.assign "encoder" is the paper's rule: the code nearest the chunk's encoder output (for soft VQ the
    most probable one). "decoded" takes the code whose decoding lies nearest the chunk itself, the error that
    generation pays when it decodes the token; the encoder's nearest code can be a poorer one, because the
    encoder is trained for the mixture and the decoder, not for the choice. Measured on the demo and the studio
    corpus, it keeps more of the low-energy gestures (a head nod or shake) in tokens of their own (README).
    """
    chunks = np.asarray(chunks, dtype=np.float32)
    if chunks.ndim == 3 and len(chunks) == 0:
        return np.empty(0, dtype=np.int64)
    check_chunks("chunks", chunks, model.config)
    model.eval()
    if model.quantizer is None and not bool(model.centroids_fitted):
        raise RuntimeError("this VAE has no KMeans centroids yet: it cannot tokenise")
    device = next(model.parameters()).device
    x = torch.from_numpy(chunks).to(device)
    decoded = None
    if model.config.assign == "decoded":
        K = model.config.codebook_size
        decoded = chunk_features(model.decode_tokens(torch.arange(K, device=device)), model.config)  # (K, F)
    out = []
    for idx in iterate_minibatches(len(x), batch_size, shuffle=False):
        if decoded is None:
            _, tokens, _, _ = model.quantize(model.encode(x[idx]))
        else:
            tokens = squared_distances(chunk_features(x[idx], model.config), decoded).argmin(-1)
        out.append(tokens.cpu())
    return torch.cat(out).numpy().astype(np.int64)
