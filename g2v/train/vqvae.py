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
from g2v.train import common
from g2v.train.common import EarlyStopping, resolve_device, seed_everything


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
def evaluate(model: VQVAE, chunks: torch.Tensor, batch_size: int,
             token_mse: bool = True) -> tuple[float, float, torch.Tensor]:
    """(reconstruction MSE via the quantised latent, MSE via decode_tokens, tokens) in eval mode.

    The token MSE is what generation gets (the decoder sees a code vector, not a soft mixture);
    it is NaN for a VAE without centroids, and when token_mse is False (the per-epoch check,
    which needs only the first: a second decoder pass would cost a third of the evaluation).
    """
    model.eval()
    sq, sq_tok, tokens = 0.0, 0.0 if token_mse else float("nan"), []
    for idx in iterate_minibatches(len(chunks), batch_size, shuffle=False):
        x = chunks[idx]
        recon, tok, _ = model(x)
        sq += ((recon - x) ** 2).sum().item()
        if not token_mse:
            pass
        elif (tok >= 0).all():
            sq_tok += ((model.decode_tokens(tok) - x) ** 2).sum().item()
        else:
            sq_tok = float("nan")
        tokens.append(tok)
    return sq / chunks.numel(), sq_tok / chunks.numel(), torch.cat(tokens)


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

    seed_everything(seed)
    generator = torch.Generator().manual_seed(seed)
    model = VQVAE(config).to(dev)
    optimizer = torch.optim.Adam(model.parameters(), lr=lr, betas=betas)
    stopper = EarlyStopping(patience)
    x_train = torch.from_numpy(train).to(dev)
    x_val = torch.from_numpy(val).to(dev)

    if vq and config.codebook_init == "data":
        picks = (torch.randperm(len(x_train), generator=generator)[:K] if len(x_train) >= K
                 else torch.randint(len(x_train), (K,), generator=generator))
        model.init_codebook(encode_all(model, x_train[picks.to(dev)], batch_size), generator)

    rows = []
    reseeded_total = 0
    for epoch in common.progress(range(epochs), f"VQ-VAE ({config.quantizer})", progress, total=epochs):
        model.train()
        if isinstance(model.quantizer, SoftQuantizer) and config.anneal_to != 1.0:
            frac = min(1.0, epoch / max(1.0, 0.7 * (epochs - 1)))
            model.quantizer.sharpness.fill_(config.anneal_to ** frac)
        recon_sum, aux_sum, epoch_tokens = 0.0, 0.0, []
        for idx in iterate_minibatches(len(x_train), batch_size, shuffle=True, generator=generator):
            x = x_train[idx.to(dev)]
            _, tokens, losses = model(x)
            optimizer.zero_grad(set_to_none=True)
            losses["total"].backward()
            if grad_clip is not None:
                torch.nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
            optimizer.step()
            recon_sum += losses["recon"].item() * len(idx)
            aux = losses["codebook"] + losses["commit"] if vq else losses["kl"]
            aux_sum += aux.item() * len(idx)
            epoch_tokens.append(tokens.detach())
        epoch_tokens = torch.cat(epoch_tokens)
        val_recon, val_token_recon, val_tokens = evaluate(model, x_val, batch_size, token_mse=vq)
        stop = stopper.step(val_token_recon if vq else val_recon, model, epoch)
        reseeded = 0
        if vq and config.reseed_dead_codes and not stop and epoch + 1 < epochs:
            reseeded = _reseed_dead(model, epoch_tokens, x_train, batch_size, generator)
            reseeded_total += reseeded
        rows.append({
            "epoch": epoch,
            "train_recon": recon_sum / len(x_train),
            "val_recon": val_recon,
            "val_token_recon": val_token_recon,
            "train_ppl": token_perplexity(epoch_tokens, K) if vq else float("nan"),
            "val_ppl": token_perplexity(val_tokens, K) if vq else float("nan"),
            "train_aux": aux_sum / len(x_train),
            "codes_used": int(torch.unique(epoch_tokens).numel()) if vq else 0,
            "reseeded": reseeded,
        })
        if stop:
            break

    stopper.restore(model)
    model.to("cpu").eval()
    x_train, x_val = x_train.cpu(), x_val.cpu()
    if not vq:
        mu = encode_all(model, x_train, batch_size).numpy().astype(np.float64)
        kmeans = KMeans(n_clusters=K, n_init=kmeans_n_init, random_state=seed).fit(mu)
        model.set_centroids(torch.from_numpy(kmeans.cluster_centers_).float())

    val_recon, val_token_recon, val_tokens = evaluate(model, x_val, batch_size)
    # Tokens only (encoder + quantiser): decoding every training chunk twice for nothing was a fifth of
    # a short run's time (bench/train.py).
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
        "best_epoch": int(stopper.best_epoch),
        "epochs_run": len(rows),
        "reseeded_total": reseeded_total,
    }
    columns = ["epoch", "train_recon", "val_recon", "val_token_recon", "train_ppl", "val_ppl", "train_aux",
               "codes_used", "reseeded"]
    return model, pd.DataFrame(rows, columns=columns), metrics
