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
import warnings

import numpy as np
import pandas as pd

from g2v.motion.canonical import canonical_positions, features_from_rotations
from g2v.motion.mirror import mirror_rotations
from g2v.motion.posture import centre_clip
from g2v.motion.resample import resample_rotations
from g2v.motion.skeleton import CANONICAL_JOINTS, guess_joint_map, resolve_joint_map
from g2v.motion.standardise import Standardiser
from g2v.motion.table import read_motion_table, skeleton_from_dict
from g2v.tables import write_vectors


def _joint_map_spec(p: dict, names: list[str], where: str):
    spec = p["joint_map"]
    if spec == "custom":
        return dict(p["custom_joint_map"])
    if spec == "auto":
        return guess_joint_map(names, where)
    return spec


def run(ctx) -> dict:
    p = ctx.params["preprocess"]
    ing = ctx.input("ingest")
    clips = pd.read_parquet(ing / "clips.parquet")
    skeletons = json.loads((ing / "skeletons.json").read_text())
    fps = float(p["fps"])

    rows, feats, pos, pos_rows, maps = [], [], [], [], {}
    for c in clips.itertuples(index=False):
        skeleton = skeleton_from_dict(skeletons[c.skeleton])
        motion = read_motion_table(ing / "motion" / f"{c.clip}.parquet", skeleton)
        if c.skeleton not in maps:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                jm = resolve_joint_map(skeleton.names, _joint_map_spec(p, skeleton.names, c.motion_file),
                                       c.motion_file)
            for w in caught:
                ctx.log(str(w.message))
            maps[c.skeleton] = (jm, skeleton)
        jm, _ = maps[c.skeleton]
        # Only the canonical joints are converted (15 of Trinity's 69); missing ones come back as identity.
        R = motion.rotations(list(jm.source))                                 # (F_src, 15, 3, 3)
        R = resample_rotations(R, motion.fps, fps, method=p["resample"])       # (F, 15, 3, 3)
        variants = [(c.clip, False, R)]
        if p["mirror"] and c.split == "train":
            variants.append((f"{c.clip}~mirror", True, mirror_rotations(R, list(CANONICAL_JOINTS),
                                                                        p["mirror_axis"])))
        for name, mirrored, Rv in variants:
            n = Rv.shape[0]
            meta = pd.DataFrame({"clip": name, "split": c.split, "mirrored": mirrored,
                                 "frame": np.arange(n, dtype=np.int32), "time": np.arange(n) / fps})
            rows.append({"clip": name, "split": c.split, "mirrored": mirrored, "skeleton": c.skeleton,
                         "frames": n, "duration": n / fps})
            feats.append((meta, features_from_rotations(Rv)))
            P, joints = canonical_positions(skeleton, jm, Rv)
            pos.append(P.reshape(n, -1))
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
    write_vectors(ctx.out / "frames.parquet", meta, "features", features, extra={"centred": centred})
    (ctx.out / "posture.json").write_text(json.dumps({"method": p["posture"], "window_frames": window}))
    widths = {P.shape[1] for P in pos}
    if len(widths) != 1:
        raise ValueError("clips have different sets of canonical joints; use one skeleton per corpus")
    write_vectors(ctx.out / "positions.parquet", pd.concat(pos_rows, ignore_index=True), "positions",
                  np.concatenate(pos))
    pd.DataFrame(rows).to_parquet(ctx.out / "clips.parquet", index=False)
    std.save(ctx.out / "standardiser.npz")
    first_map, first_skel = next(iter(maps.values()))
    _, pos_joints = canonical_positions(first_skel, first_map, np.broadcast_to(np.eye(3), (1, 15, 3, 3)))
    (ctx.out / "joint_map.json").write_text(json.dumps({
        "maps": {sid: {"name": jm.name, "source": list(jm.source), "missing": list(jm.missing)}
                 for sid, (jm, _) in maps.items()},
        "positions_joints": pos_joints}, indent=1))
    return {"frames": int(len(meta)), "train_frames": int(train.sum()), "fps": fps,
            "clips": len(rows), "joint_map": first_map.name, "missing_joints": list(first_map.missing)}
