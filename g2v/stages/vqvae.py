"""vqvae: the sequence-level VQ-VAE over n-frame chunks of DAE latents (the gesture codebook).

Reads:  encode (latents.parquet); params `vqvae`.
Writes: model.pt       {"config", "state_dict"} of g2v.models.vqvae.VQVAE (KMeans centres included for the
                       "none" quantiser)
        curve.parquet  epoch, train_recon, val_recon, train_ppl, val_ppl, ...
Training chunks are cut with `vqvae.stride` inside each clip (never across clips); validation chunks likewise
from the validation clips.
"""
from __future__ import annotations

import numpy as np

from g2v.models.vqvae import VQVAEConfig
from g2v.tables import clip_rows, read_vectors
from g2v.train.common import save_model
from g2v.train.vqvae import make_chunks, train_vqvae


def clip_chunks(meta, z: np.ndarray, split: str, n: int, stride: int) -> np.ndarray:
    """Chunks of every clip of one split, cut inside each clip."""
    out = [make_chunks(z[rows], n, stride) for _, _, rows in clip_rows(meta, split)]
    return np.concatenate(out) if out else np.zeros((0, n, z.shape[1]), np.float32)


def run(ctx) -> dict:
    p = ctx.params["vqvae"]
    meta, z = read_vectors(ctx.input("encode") / "latents.parquet", "latent")
    n = p["chunk_len"]
    train = clip_chunks(meta, z, "train", n, p["stride"])
    val = clip_chunks(meta, z, "val", n, p["stride"])
    if len(val) == 0:
        raise ValueError(f"vqvae: no validation chunks of {n} frames; set data.val to a longer clip")
    config = VQVAEConfig(input_dim=z.shape[1], chunk_len=n, hidden=p["hidden"], latent_dim=p["latent_dim"],
                         codebook_size=p["codebook_size"], quantizer=p["quantizer"], beta=p["beta"],
                         kl_weight=p["kl_weight"], reseed_dead_codes=p["reseed_dead_codes"])
    model, curve, metrics = train_vqvae(train, val, config, epochs=p["epochs"], batch_size=p["batch_size"],
                                        lr=p["lr"], patience=p["patience"], seed=p["seed"], device=ctx.device,
                                        progress=ctx.show_progress)
    save_model(ctx.out / "model.pt", model, config)
    curve.to_parquet(ctx.out / "curve.parquet", index=False)
    ctx.table("curve", curve.round(6).to_dict("records"))
    return {"train_chunks": int(len(train)), "val_chunks": int(len(val)),
            **{k: float(v) for k, v in metrics.items()}}
