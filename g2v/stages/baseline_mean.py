"""baseline_mean: the mean training pose held still for every frame of every test clip (a floor for the
metrics: no motion at all, but the right average posture).

Reads:  ingest (clips.parquet, skeletons.json, motion/<clip>.parquet for the root position);
        preprocess (frames.parquet, clips.parquet, standardiser.npz, joint_map.json); params `baseline_mean`
        (empty).
Writes: the system layout of g2v.systems:
        bvh/<clip>.bvh   one per test clip
        poses.parquet    clip, frame, time, rotations (135 x float32)
The mean is taken over the un-standardised features of every training frame (mirrored copies too, when
preprocess made them), then each joint's mean matrix is projected onto SO(3).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from g2v.motion.canonical import rotations_from_features
from g2v.motion.rotations import project_to_so3
from g2v.motion.standardise import Standardiser
from g2v.systems import load_corpus_context, write_system
from g2v.tables import read_vectors


def mean_pose(frames_path: Path, standardiser: Standardiser) -> np.ndarray:
    """(15, 3, 3): the training frames' mean rotation matrices, projected onto SO(3)."""
    _, x = read_vectors(frames_path, "features", filters=[("split", "==", "train")])
    if not len(x):
        raise ValueError(f"{frames_path}: no training frames to average")
    mean = standardiser.invert(x).mean(axis=0)                 # (135,)
    return project_to_so3(rotations_from_features(mean[None]))[0]


def run(ctx) -> dict:
    pre = ctx.input("preprocess")
    corpus = load_corpus_context(ctx.input("ingest"), pre)
    pose = mean_pose(ctx.input("preprocess", "frames"), corpus.standardiser)
    clips = corpus.test_clips()
    motions = {c: np.broadcast_to(pose, (corpus.clip(c).frames, 15, 3, 3)) for c in clips}
    ctx.log(f"mean training pose for {len(clips)} test clips")
    ctx.table("clips", [{"clip": c, "frames": corpus.clip(c).frames} for c in clips])
    return write_system(ctx.out, "baseline_mean", motions, corpus, corpus.fps)
