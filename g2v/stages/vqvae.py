"""vqvae: the sequence-level VQ-VAE over n-frame chunks of DAE latents (the gesture codebook).

Reads:  encode (latents.parquet); params `vqvae`.
Writes: see WRITES["vqvae"] in g2v/pipeline.py (`g2v dag`); model.pt holds a g2v.models.vqvae.VQVAE (KMeans
        centres included for the "none" quantiser).
Training chunks are cut with `vqvae.stride` inside each clip (never across clips); validation chunks likewise
from the validation clips.
"""
from __future__ import annotations

import numpy as np

from g2v import sizing
from g2v.models.vqvae import VQVAEConfig
from g2v.tables import clip_rows, read_vectors
from g2v.train.fit import save_trained
from g2v.train.vqvae import make_chunks, train_vqvae, velocity_scale


def clip_chunks(meta, z: np.ndarray, split: str, n: int, stride: int) -> np.ndarray:
    """Chunks of every clip of one split, cut inside each clip."""
    out = [make_chunks(z[rows], n, stride) for _, _, rows in clip_rows(meta, split)]
    return np.concatenate(out) if out else np.zeros((0, n, z.shape[1]), np.float32)


def run(ctx) -> dict:
    p = ctx.params["vqvae"]
    meta, z = read_vectors(ctx.input("encode", "latents"), "latent")
    n = p["chunk_len"]
    N = sizing.training_chunk_count(meta, n)
    stride = sizing.resolve(ctx, "vqvae", "stride", p["stride"], sizing.chunk_stride(N, n, "vqvae"))
    train = clip_chunks(meta, z, "train", n, stride)
    val = clip_chunks(meta, z, "val", n, stride)
    if len(val) == 0:
        raise ValueError(f"vqvae: no validation chunks of {n} frames; set data.val to a longer clip")
    K = sizing.resolve(ctx, "vqvae", "codebook_size", p["codebook_size"], sizing.codebook_size(N))
    batch = sizing.resolve(ctx, "vqvae", "batch_size", p["batch_size"], sizing.batch_size(len(train), 16, 128))
    epochs = sizing.resolve(ctx, "vqvae", "epochs", p["epochs"], sizing.epochs(len(train), sizing.VQ_PASSES, 10, 100))
    config = VQVAEConfig(input_dim=z.shape[1], chunk_len=n, hidden=p["hidden"], latent_dim=p["latent_dim"],
                         codebook_size=K, quantizer=p["quantizer"], beta=p["beta"],
                         kl_weight=p["kl_weight"], reseed_dead_codes=p["reseed_dead_codes"],
                         velocity_scale=velocity_scale(train),
                         **{k: p[k] for k in ("soft_decode", "soft_codebook_loss", "anneal_to", "assign",
                                              "velocity_weight") if k in p})
    model, curve, metrics = train_vqvae(train, val, config, epochs=epochs, batch_size=batch,
                                        lr=p["lr"], patience=p["patience"], seed=p["seed"], device=ctx.device,
                                        progress=ctx.show_progress)
    save_trained(ctx, model, config, curve)
    return {"train_chunks": int(len(train)), "val_chunks": int(len(val)), "training_chunks_n": N,
            **{k: float(v) for k, v in metrics.items()}}
