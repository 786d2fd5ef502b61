"""chunk: the (text, token) dataset of the paper's section III.C.

Reads:  ingest (words.parquet), encode (latents.parquet), vqvae (model.pt: its chunk length and codebook); params
        `chunk`, `preprocess.fps`.
Writes: chunks.parquet   clip, split, mirrored, chunk, start_frame, end_frame, start_s, end_s,
                         words (list<str>: normalised words overlapping [start_s, end_s)), token
        windows.parquet  clip, split, mirrored, window, start_frame, start_s, end_s, words (list<str>),
                         word_starts, word_ends (list<double>, seconds from the clip start), tokens (list<int>:
                         one per n-frame chunk of the window)
        tokens.json      codebook_size, chunk_len, fps, chunk_seconds, window_chunks: what the tokens are
        token_distances.npy  (K, K) mean squared difference between two tokens' decoded chunks
Chunks are the non-overlapping n-frame pieces of each clip; windows (translator samples) are
`chunk.window_frames` long, every `chunk.window_stride` frames, and keep only those with at least
`chunk.min_words` words.
"""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import torch

from g2v import sizing
from g2v.models.checkpoint import load_model
from g2v.models.vqvae import VQVAE, VQVAEConfig, tokenize
from g2v.tables import clip_rows, read_vectors
from g2v.text.timing import ClipWords, source_clip


def run(ctx) -> dict:
    c = ctx.params["chunk"]
    fps = float(ctx.params["preprocess"]["fps"])
    model = load_model(ctx.input("vqvae", "model"), VQVAE, VQVAEConfig)
    n = model.config.chunk_len
    W = c["window_frames"]
    if W % n:
        raise ValueError(f"chunk.window_frames ({W}) must be a multiple of vqvae.chunk_len ({n})")
    meta, z = read_vectors(ctx.input("encode", "latents"), "latent")
    stride = sizing.resolve(ctx, "chunk", "window_stride", c["window_stride"],
                            sizing.chunk_stride(sizing.training_chunk_count(meta, n), n, "chunk",
                                                min_frames=max(1, round(fps / 4))))
    words = pd.read_parquet(ctx.input("ingest", "words"))
    by_clip = {clip: ClipWords.from_table(rows) for clip, rows in words.groupby("clip")}

    chunk_rows, chunk_x, win_rows, win_x = [], [], [], []
    for clip, split, rows in clip_rows(meta):
        zc = z[rows]
        cw = by_clip.get(source_clip(clip), ClipWords.empty())
        mirrored = bool(meta["mirrored"].iloc[rows[0]])
        for j in range(len(zc) // n):
            s0, s1 = j * n / fps, (j + 1) * n / fps
            chunk_rows.append({"clip": clip, "split": split, "mirrored": mirrored, "chunk": j,
                               "start_frame": j * n, "end_frame": (j + 1) * n, "start_s": s0, "end_s": s1,
                               "words": cw.overlapping(s0, s1)[0]})
            chunk_x.append(zc[j * n:(j + 1) * n])
        for w, start in enumerate(range(0, len(zc) - W + 1, stride)):
            s0, s1 = start / fps, (start + W) / fps
            ws, starts, ends = cw.overlapping(s0, s1)
            if len(ws) < c["min_words"]:
                continue
            win_rows.append({"clip": clip, "split": split, "mirrored": mirrored, "window": w,
                             "start_frame": start, "start_s": s0, "end_s": s1, "words": ws,
                             "word_starts": starts, "word_ends": ends})
            win_x.append(zc[start:start + W].reshape(W // n, n, -1))

    chunks = pd.DataFrame(chunk_rows)
    chunks["token"] = tokenize(model, np.stack(chunk_x)) if chunk_x else np.zeros(0, np.int64)
    windows = pd.DataFrame(win_rows)
    if win_x:
        tokens = tokenize(model, np.concatenate(win_x)).reshape(len(win_x), W // n)
        windows["tokens"] = [list(map(int, t)) for t in tokens]
    else:
        windows = pd.DataFrame(columns=["clip", "split", "mirrored", "window", "start_frame", "start_s", "end_s",
                                        "words", "word_starts", "word_ends", "tokens"])
    chunks.to_parquet(ctx.output("chunks"), index=False)
    windows.to_parquet(ctx.output("windows"), index=False)
    # How alike the tokens' motions are: the mean squared difference between two tokens' decoded chunks.
    with torch.no_grad():
        decoded = model.decode_tokens(torch.arange(model.config.codebook_size)).flatten(1)  # (K, n * D)
        np.save(ctx.output("token_distances"), (torch.cdist(decoded, decoded) ** 2 / decoded.shape[1]).numpy())
    # What the tokens are, read by the translator from here rather than from params (auto sizes included).
    ctx.output("tokens").write_text(json.dumps({
        "codebook_size": int(model.config.codebook_size), "chunk_len": n, "fps": fps,
        "chunk_seconds": n / fps, "window_chunks": W // n}, indent=1))
    counts = windows["split"].value_counts().to_dict() if len(windows) else {}
    used = chunks["token"].nunique() if len(chunks) else 0
    return {"chunks": int(len(chunks)), "windows": int(len(windows)), "train_windows": counts.get("train", 0),
            "val_windows": counts.get("val", 0), "test_windows": counts.get("test", 0),
            "tokens_used": int(used)}
