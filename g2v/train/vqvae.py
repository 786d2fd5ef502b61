"""Training loop for the sequence-level VQ-VAE (g2v.models.vqvae), chunking and tokenisation.

- make_chunks cuts a (frames, D) latent sequence into overlapping n-frame chunks.
- train_vqvae trains with Adam and early stopping on validation reconstruction, starts the
  codebook on encoder outputs (codebook_init "data"), re-seeds dead codes after each epoch when
  the config asks for it, and for quantizer "none" fits KMeans on the
  training posterior means afterwards so the VAE has tokens.
- tokenize (g2v.models.vqvae) maps chunks to token ids with a trained model.

Perplexity (eq. 9) is exp(entropy) of a token histogram. PPL_VQ, "the average codebook usage of
the VQ-VAE to encode the gesture at the training time", is the perplexity of the final model's
tokens over the whole training set (not per minibatch: a per-batch perplexity can never exceed
the batch size, while the paper reports 400-438 with batch 128). The curve's train_ppl is the
perplexity of the tokens the training passes of that epoch produced; for "none" both per-epoch
columns are NaN because tokens only exist after KMeans.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import torch
from sklearn.cluster import KMeans

from g2v.models.batches import iterate_minibatches
from g2v.models.vqvae import VQVAE, SoftQuantizer, VQVAEConfig, check_chunks, encode_all, tokenize
from g2v.train.common import resolve_device
from g2v.train.fit import fit


def make_chunks(latents: np.ndarray, n: int, stride: int) -> np.ndarray:
    """(F, D) -> (N, n, D) with chunk i = latents[i*stride : i*stride + n]; N = 0 when F < n."""
    latents = np.asarray(latents)
    if latents.ndim != 2:
        raise ValueError(f"latents: expected shape (frames, dim), got {latents.shape}")
    if n < 1 or stride < 1:
        raise ValueError(f"chunk length and stride must be >= 1, got n={n}, stride={stride}")
    frames, dim = latents.shape
    if frames < n:
        return np.empty((0, n, dim), dtype=latents.dtype)
    count = (frames - n) // stride + 1
    starts = np.arange(count) * stride
    return latents[starts[:, None] + np.arange(n)[None, :]]


def velocity_scale(chunks: np.ndarray) -> float:
    """Variance of the chunks' values over the mean squared frame-to-frame difference: VQVAEConfig.velocity_scale,
    which makes a velocity_weight of 1 weigh velocity errors as much as frame errors, relative to their sizes."""
    chunks = np.asarray(chunks, dtype=np.float64)
    if chunks.ndim != 3 or chunks.shape[1] < 2 or len(chunks) == 0:
        return 1.0
    step = float((np.diff(chunks, axis=1) ** 2).mean())
    spread = float(chunks.reshape(-1, chunks.shape[-1]).var(axis=0).mean())
    return spread / step if step > 0 and spread > 0 else 1.0


def token_perplexity(tokens: np.ndarray | torch.Tensor, codebook_size: int) -> float:
    """exp(-sum p log p) of the token histogram: 1 = one code used, K = all used equally."""
    tokens = torch.as_tensor(tokens).flatten().cpu()
    tokens = tokens[tokens >= 0]
    if tokens.numel() == 0:
        return float("nan")
    p = torch.bincount(tokens, minlength=codebook_size).double()
    p = p[p > 0] / p.sum()
    return math.exp(-(p * p.log()).sum().item())


@torch.no_grad()
def evaluate(model: VQVAE, chunks: torch.Tensor, batch_size: int, token_mse: bool = True,
             tokens: torch.Tensor | None = None) -> tuple[float, float, torch.Tensor]:
    """(reconstruction MSE via the quantised latent, MSE via decode_tokens, tokens) in eval mode.

    The token MSE is what generation gets (the decoder sees a code vector, not a soft mixture);
    it is NaN for a VAE without centroids, and when token_mse is False (the per-epoch check,
    which needs only the first: a second decoder pass would cost a third of the evaluation).
    Its tokens are the encoder's (the training path, what the per-epoch monitor sees) unless
    `tokens` (N,) gives them, e.g. those of `tokenize` (what the later stages get).
    """
    model.eval()
    sq, sq_tok, chosen = 0.0, 0.0 if token_mse else float("nan"), []
    for idx in iterate_minibatches(len(chunks), batch_size, shuffle=False):
        x = chunks[idx]
        recon, tok, _ = model(x)
        sq += ((recon - x) ** 2).sum().item()
        if tokens is not None:
            tok = tokens[idx].to(x.device)
        if not token_mse:
            pass
        elif (tok >= 0).all():
            sq_tok += ((model.decode_tokens(tok) - x) ** 2).sum().item()
        else:
            sq_tok = float("nan")
        chosen.append(tok)
    return sq / chunks.numel(), sq_tok / chunks.numel(), torch.cat(chosen)


def _reseed_dead(model: VQVAE, epoch_tokens: torch.Tensor, x_train: torch.Tensor,
                 batch_size: int, generator: torch.Generator) -> int:
    """Move codes no training chunk chose this epoch onto random encoder outputs; return how many."""
    K = model.config.codebook_size
    dead = torch.bincount(epoch_tokens.cpu(), minlength=K) == 0
    n_dead = int(dead.sum())
    if n_dead == 0:
        return 0
    picks = torch.randint(len(x_train), (n_dead,), generator=generator)
    samples = encode_all(model, x_train[picks.to(x_train.device)], batch_size)
    model.reseed_codes(dead.to(samples.device), samples, generator=generator)
    return n_dead


def train_vqvae(train_chunks: np.ndarray, val_chunks: np.ndarray, config: VQVAEConfig, *,
                epochs: int, batch_size: int, lr: float = 1e-3,
                betas: tuple[float, float] = (0.9, 0.999), grad_clip: float | None = None,
                patience: int | None, seed: int, device: str | torch.device = "cpu",
                kmeans_n_init: int = 3,
                progress: bool = False) -> tuple[VQVAE, pd.DataFrame, dict[str, float]]:
    """Train a VQ-VAE (or the VAE ablation) on (N, n, D) chunks of DAE codes.

    Returns (best model on CPU in eval mode, curve, metrics). Curve columns: epoch, train_recon,
    val_recon, train_ppl, val_ppl, train_aux (VQ terms or KL), codes_used (this epoch's training
    tokens), reseeded (codes moved after this epoch). Metrics: val_recon_mse (decoder on the
    quantised latent), val_token_recon_mse (decoder on the token's code vector, as in
    generation), mean_chunk_val_mse (predicting the mean training chunk), ratio =
    val_recon_mse / mean_chunk_val_mse, token_ratio likewise, ppl_vq and codes_used over the
    training set, val_ppl, codebook_size, best_epoch, epochs_run, reseeded_total.
    """
    train = np.asarray(train_chunks, dtype=np.float32)
    val = np.asarray(val_chunks, dtype=np.float32)
    check_chunks("train chunks", train, config)
    check_chunks("val chunks", val, config)
    if epochs < 1:
        raise ValueError(f"epochs must be >= 1, got {epochs}")
    if config.quantizer == "none" and len(train) < config.codebook_size:
        raise ValueError(f"KMeans with {config.codebook_size} clusters needs at least that many "
                         f"training chunks, got {len(train)}")
    dev = resolve_device(device) if isinstance(device, str) else device
    K = config.codebook_size
    vq = config.quantizer != "none"

    x_train = torch.from_numpy(train).to(dev)
    x_val = torch.from_numpy(val).to(dev)
    epoch_tokens: list[torch.Tensor] = []       # the tokens the training passes chose, this epoch
    sums = {"recon": 0.0, "aux": 0.0}
    reseeded_total = 0

    def start_codebook(model: VQVAE, generator: torch.Generator) -> None:
        if vq and config.codebook_init == "data":
            picks = (torch.randperm(len(x_train), generator=generator)[:K] if len(x_train) >= K
                     else torch.randint(len(x_train), (K,), generator=generator))
            model.init_codebook(encode_all(model, x_train[picks.to(dev)], batch_size), generator)

    def start_epoch(model: VQVAE, epoch: int) -> None:
        if isinstance(model.quantizer, SoftQuantizer) and config.anneal_to != 1.0:
            frac = min(1.0, epoch / max(1.0, 0.7 * (epochs - 1)))
            model.quantizer.sharpness.fill_(config.anneal_to ** frac)
        epoch_tokens.clear()
        sums.update(recon=0.0, aux=0.0)

    def train_loss(model: VQVAE, idx: torch.Tensor, _generator) -> torch.Tensor:
        _, tokens, losses = model(x_train[idx.to(dev)])
        sums["recon"] += losses["recon"].item() * len(idx)
        aux = losses["codebook"] + losses["commit"] if vq else losses["kl"]
        sums["aux"] += aux.item() * len(idx)
        epoch_tokens.append(tokens.detach())
        return losses["total"]

    def end_epoch(model: VQVAE, epoch: int, _train_loss: float) -> tuple[float, dict]:
        tokens = torch.cat(epoch_tokens)
        val_recon, val_token_recon, val_tokens = evaluate(model, x_val, batch_size, token_mse=vq)
        return val_token_recon if vq else val_recon, {
            "epoch": epoch,
            "train_recon": sums["recon"] / len(x_train),
            "val_recon": val_recon,
            "val_token_recon": val_token_recon,
            "train_ppl": token_perplexity(tokens, K) if vq else float("nan"),
            "val_ppl": token_perplexity(val_tokens, K) if vq else float("nan"),
            "train_aux": sums["aux"] / len(x_train),
            "codes_used": int(torch.unique(tokens).numel()) if vq else 0,
        }

    def reseed(model: VQVAE, epoch: int, stopping: bool, generator: torch.Generator) -> dict:
        nonlocal reseeded_total
        n = 0
        if vq and config.reseed_dead_codes and not stopping and epoch + 1 < epochs:
            n = _reseed_dead(model, torch.cat(epoch_tokens), x_train, batch_size, generator)
            reseeded_total += n
        return {"reseeded": n}

    fitted = fit(lambda: VQVAE(config), train_loss, end_epoch, n_train=len(x_train), epochs=epochs,
                 batch_size=batch_size, seed=seed, lr=lr, betas=betas, grad_clip=grad_clip, patience=patience,
                 device=dev, desc=f"VQ-VAE ({config.quantizer})", show_progress=progress, on_start=start_codebook,
                 on_epoch=start_epoch, after_epoch=reseed)
    model, rows = fitted.model, fitted.rows
    x_train, x_val = x_train.cpu(), x_val.cpu()
    if not vq:
        mu = encode_all(model, x_train, batch_size).numpy().astype(np.float64)
        kmeans = KMeans(n_clusters=K, n_init=kmeans_n_init, random_state=seed).fit(mu)
        model.set_centroids(torch.from_numpy(kmeans.cluster_centers_).float())

    val_recon, val_token_recon, val_tokens = evaluate(
        model, x_val, batch_size, tokens=torch.from_numpy(tokenize(model, val, batch_size)))
    # Tokens only (`tokenize`, which decodes the K codes, not the chunks): decoding every training chunk
    # twice for nothing was a fifth of a short run's time (bench/train.py).
    train_tokens = torch.from_numpy(tokenize(model, train, batch_size))
    mean_chunk_mse = float(((val - train.mean(axis=0)) ** 2).mean())
    metrics = {
        "val_recon_mse": val_recon,
        "val_token_recon_mse": val_token_recon,
        "mean_chunk_val_mse": mean_chunk_mse,
        "ratio": val_recon / mean_chunk_mse if mean_chunk_mse > 0 else float("inf"),
        "token_ratio": val_token_recon / mean_chunk_mse if mean_chunk_mse > 0 else float("inf"),
        "ppl_vq": token_perplexity(train_tokens, K),
        "codes_used": int(torch.unique(train_tokens).numel()),
        "val_ppl": token_perplexity(val_tokens, K),
        "codebook_size": K,
        "best_epoch": int(fitted.best_epoch),
        "epochs_run": len(rows),
        "reseeded_total": reseeded_total,
    }
    columns = ["epoch", "train_recon", "val_recon", "val_token_recon", "train_ppl", "val_ppl", "train_aux",
               "codes_used", "reseeded"]
    return model, pd.DataFrame(rows, columns=columns), metrics
