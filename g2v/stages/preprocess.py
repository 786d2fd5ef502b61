"""preprocess: raw motion -> the model's frames: 15 joints as 3x3 matrices at the target fps, standardised.

Reads:  ingest (clips.parquet, motion/<clip>.parquet, skeletons.json); params `preprocess`.
Writes: frames.parquet     clip, split, mirrored, frame, time, features (135 x float32, standardised), centred
                           (the same with each clip's posture moved to the training mean, preprocess.posture:
                           what the models learn; g2v/motion/posture.py)
        posture.json       the posture method and its window in frames
        positions.parquet  clip, split, mirrored, frame, positions (3 x J float32: canonical joints the skeleton
                           has, in the file's units, root at the origin) for the kinematic metrics
        clips.parquet      clip, split, mirrored, skeleton, frames, duration (at the target fps)
        standardiser.npz   method, mean, scale (fitted on the training split)
        joint_map.json     {"maps": skeleton id -> resolved joint map, "positions_joints": [...]}
Mirrored copies (preprocess.mirror) are added for training clips only, as clips named "<clip>~mirror".
"""
from __future__ import annotations

import json

import numpy as np
import pandas as pd

from g2v.motion.posture import centre_clip
from g2v.motion.standardise import Standardiser
from g2v.perclip import specs_from_ingest
from g2v.tables import write_vectors


def run(ctx) -> dict:
    p = ctx.params["preprocess"]
    ing = ctx.input("ingest")
    clips = pd.read_parquet(ctx.input("ingest", "clips"))
    fps = float(p["fps"])

    # Each clip's resampling, features and positions are a unit (g2v/perclip.py), keyed by its ingest unit's
    # key and the per-clip params; this stage merges them: the standardiser, posture, tables.
    specs = specs_from_ingest(ing, p)
    units = ctx.clip_units(specs)
    rows, feats, pos, pos_rows, maps = [], [], [], [], {}
    for c in clips.itertuples(index=False):
        unit = units[c.clip]
        info = json.loads((unit / "info.json").read_text())
        if c.skeleton not in maps:
            for message in info["log"]:
                ctx.log(message)
            maps[c.skeleton] = info
        variants = [(c.clip, False, "")]
        if p["mirror"] and c.split == "train":
            variants.append((f"{c.clip}~mirror", True, "mirror_"))
        for name, mirrored, prefix in variants:
            f = np.load(unit / f"{prefix}features.npy")
            n = f.shape[0]
            meta = pd.DataFrame({"clip": name, "split": c.split, "mirrored": mirrored,
                                 "frame": np.arange(n, dtype=np.int32), "time": np.arange(n) / fps})
            rows.append({"clip": name, "split": c.split, "mirrored": mirrored, "skeleton": c.skeleton,
                         "frames": n, "duration": n / fps})
            feats.append((meta, f))
            pos.append(np.load(unit / f"{prefix}positions.npy"))
            pos_rows.append(meta)

    meta = pd.concat([m for m, _ in feats], ignore_index=True)
    x = np.concatenate([f for _, f in feats]).astype(np.float64)
    train = (meta["split"] == "train").to_numpy()
    std = Standardiser.fit(x[train], p["normalisation"])
    features = std.apply(x)
    window = max(1, int(round(float(p["posture_seconds"]) * fps)))
    centred = np.empty_like(features)
    for _, idx in meta.groupby("clip", sort=False).indices.items():
        centred[idx] = centre_clip(features[idx], p["posture"], window)
    write_vectors(ctx.output("frames"), meta, "features", features, extra={"centred": centred})
    ctx.output("posture").write_text(json.dumps({"method": p["posture"], "window_frames": window}))
    widths = {P.shape[1] for P in pos}
    if len(widths) != 1:
        raise ValueError("clips have different sets of canonical joints; use one skeleton per corpus")
    write_vectors(ctx.output("positions"), pd.concat(pos_rows, ignore_index=True), "positions",
                  np.concatenate(pos))
    pd.DataFrame(rows).to_parquet(ctx.output("clips"), index=False)
    std.save(ctx.output("standardiser"))
    first = next(iter(maps.values()))
    ctx.output("joint_map").write_text(json.dumps({
        "maps": {sid: info["joint_map"] for sid, info in maps.items()},
        "positions_joints": first["positions_joints"]}, indent=1))
    return {"frames": int(len(meta)), "train_frames": int(train.sum()), "fps": fps,
            "clips": len(rows), "joint_map": first["joint_map"]["name"],
            "missing_joints": list(first["joint_map"]["missing"])}
