"""Does re-seeding dead codes (and starting the codebook on encoder outputs) help the VQ-VAE?

Trains each quantizer with and without reseeding, for each codebook start, at the paper's sizes
(hidden 200, latent 400, codebook 512, chunk 20) on a synthetic stream of 40-D "DAE codes" and
prints PPL_VQ (training-set token perplexity) and validation reconstruction figures: val_recon
decodes the quantised latent, token_recon decodes the token's code vector alone (as generation
does); the ratios divide them by the MSE of predicting the mean training chunk.

The stream concatenates motion primitives drawn from a fixed library (smooth low-rank
trajectories, varied in duration and amplitude, with rests between them and frame noise), so
chunks have real structure but no fixed cluster count. No real Trinity motion is available here.

    PYTHONPATH=. python bench/vqvae_dead_codes.py --frames 30000 --epochs 10 --stride 10
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from g2v.models.vqvae import VQVAEConfig
from g2v.train.vqvae import make_chunks, train_vqvae


def primitive_stream(frames: int, dim: int, n_primitives: int, seed: int) -> np.ndarray:
    """(frames, dim) latent stream built from a library of n_primitives smooth trajectories."""
    rng = np.random.default_rng(seed)
    rank = 6
    mixing = rng.standard_normal((n_primitives, rank, dim)) / np.sqrt(rank)
    freqs = rng.uniform(0.3, 2.5, (n_primitives, rank))
    phases = rng.uniform(0, 2 * np.pi, (n_primitives, rank))
    rest = 0.1 * rng.standard_normal(dim)
    out, total = [], 0
    while total < frames:
        k = rng.integers(n_primitives)
        length = int(rng.integers(15, 45))
        t = np.linspace(0, 1, length)[:, None]
        basis = np.sin(2 * np.pi * freqs[k] * t + phases[k])              # (length, rank)
        segment = rest + rng.uniform(0.6, 1.2) * 0.5 * basis @ mixing[k]  # (length, dim)
        pause = np.repeat(rest[None], int(rng.integers(0, 10)), axis=0)
        out += [segment, pause]
        total += len(segment) + len(pause)
    stream = np.concatenate(out)[:frames]
    stream += 0.03 * rng.standard_normal(stream.shape)
    return np.tanh(stream).astype(np.float32)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=30000)
    ap.add_argument("--epochs", type=int, default=15)
    ap.add_argument("--stride", type=int, default=10, help="chunk stride (the paper: 10 frames)")
    ap.add_argument("--quantizers", default="soft,hard")
    ap.add_argument("--inits", default="data,uniform", help="codebook_init values to try")
    ap.add_argument("--batch-size", type=int, default=128)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    stream = primitive_stream(args.frames, 40, n_primitives=300, seed=args.seed)
    split = int(0.9 * len(stream))
    train = make_chunks(stream[:split], 20, args.stride)
    val = make_chunks(stream[split:], 20, args.stride)
    print(f"{len(train)} train chunks, {len(val)} val chunks")
    print("quantizer init    reseed  ppl_vq codes_used val_recon token_recon ratio token_ratio "
          "reseeded  time")
    runs = [(q, i, r) for q in args.quantizers.split(",") for i in args.inits.split(",")
            for r in (False, True)]
    for quantizer, init, reseed in runs:
        config = VQVAEConfig(quantizer=quantizer, codebook_init=init, reseed_dead_codes=reseed)
        start = time.perf_counter()
        _, _, m = train_vqvae(train, val, config, epochs=args.epochs,
                              batch_size=args.batch_size, lr=1e-3, patience=None, seed=args.seed)
        print(f"{quantizer:9} {init:7} {str(reseed):6} {m['ppl_vq']:7.1f} {m['codes_used']:10d} "
              f"{m['val_recon_mse']:9.4f} {m['val_token_recon_mse']:11.4f} {m['ratio']:5.3f} "
              f"{m['token_ratio']:11.3f} "
              f"{m['reseeded_total']:8d} {time.perf_counter() - start:5.0f}s", flush=True)


if __name__ == "__main__":
    main()
