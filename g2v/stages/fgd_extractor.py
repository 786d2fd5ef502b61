"""fgd_extractor: the feature extractor of the Frechet Gesture Distance, trained once on real motion.

Reads:  preprocess (positions.parquet: clip, split, mirrored, frame, positions[3*J] in the file's units, root at
        the origin); params `fgd_extractor`.
Writes: model.pt       {"config", "state_dict"} of g2v.models.fgd.FGDExtractor, the training windows' per-channel
                       mean and std included (buffers of the state dict, g2v.models.checkpoint)
        curve.parquet  epoch, train_loss, val_loss (L1 + velocity L1, normalised units)
Windows of `window` frames every `stride` frames are cut inside each clip, never across two: training windows
from the training split (mirrored copies too, they are real motion), validation windows from the validation
split. Its key depends only on preprocess and these params, so every evaluation reuses one extractor and FGDs
of different runs stay comparable.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from g2v.models.fgd import make_windows
from g2v.tables import clip_rows, read_vectors
from g2v.train.fgd import train_fgd_extractor
from g2v.train.fit import save_trained


def split_windows(meta: pd.DataFrame, positions: np.ndarray, split: str, window: int,
                  stride: int) -> np.ndarray:
    """Windows (N, window, J*3) of every clip of one split; rows of a clip are in frame order."""
    parts = []
    for _, _, rows in clip_rows(meta, split):
        order = rows[np.argsort(meta["frame"].to_numpy()[rows], kind="stable")]
        P = positions[order].reshape(len(order), -1, 3)
        parts.append(make_windows(P, window, stride))
    if not parts:
        return np.zeros((0, window, positions.shape[1]), np.float32)
    return np.concatenate(parts)


def run(ctx) -> dict:
    p = ctx.params["fgd_extractor"]
    meta, positions = read_vectors(ctx.input("preprocess", "positions"), "positions")
    window, stride = int(p["window"]), int(p["stride"])
    train = split_windows(meta, positions, "train", window, stride)
    val = split_windows(meta, positions, "val", window, stride)
    for name, w in (("training", train), ("validation", val)):
        if len(w) < 2:
            raise ValueError(f"fgd_extractor: {len(w)} {name} windows of {window} frames; the {name} split "
                             f"needs clips of at least {window} frames (or lower fgd_extractor.window)")
    model, curve, metrics = train_fgd_extractor(
        train, val, epochs=int(p["epochs"]), batch_size=int(p["batch_size"]), lr=float(p["lr"]),
        seed=int(p["seed"]), device=ctx.device, progress=ctx.show_progress, feature_dim=int(p["feature_dim"]))
    save_trained(ctx, model, model.config, curve)
    ctx.log(f"{metrics['n_train_windows']} training windows, best validation loss "
            f"{metrics['best_val_loss']:.4f} at epoch {metrics['best_epoch']}")
    return {k: (float(v) if isinstance(v, float) else int(v)) for k, v in metrics.items()}
