"""encode: every frame of every clip through the DAE encoder.

Reads:  preprocess (frames.parquet), dae (model.pt, or disabled.json); params `encode`.
Writes: latents.parquet  clip, split, mirrored, frame, latent (40 x float32; the 135-D features themselves when
                         the DAE is disabled)
"""
from __future__ import annotations

from g2v.models.latents import encode_frames, load_frame_codec
from g2v.tables import read_vectors, write_vectors


def run(ctx) -> dict:
    meta, x = read_vectors(ctx.input("preprocess", "frames"), "centred")
    codec = load_frame_codec(ctx.input("dae"))
    z = encode_frames(codec, x, batch_size=ctx.params["encode"]["batch_size"])
    write_vectors(ctx.output("latents"), meta[["clip", "split", "mirrored", "frame"]], "latent", z)
    return {"frames": int(len(z)), "latent_dim": int(z.shape[1]), "dae": codec is not None}
