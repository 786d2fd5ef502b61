"""baseline_bt: the text baseline "BT" of the paper's Table I (Yoon et al. 2019): words -> poses frame by frame.

Reads:  ingest (words.parquet; clips.parquet, skeletons.json, motion/<clip>.parquet for writing BVH);
        preprocess (frames.parquet, clips.parquet, standardiser.npz, joint_map.json); params `baseline_bt`.
Writes: model.pt        {"config", "state_dict"} of g2v.models.bt.BT
        vocab.json      the word vocabulary (built on the training windows' words)
        curve.parquet   epoch, train_loss, val_loss, val_l1 (L1 on the generated frames of the val windows)
        the system layout of g2v.systems:
        bvh/<clip>.bvh  one per test clip, its whole duration at the target fps
        poses.parquet   clip, frame, time, rotations (135 x float32)

Training windows are `window` standardised frames every `stride` frames of each training clip (mirrored copies
too, speaking their source clip's words), with the words overlapping each window; the first `seed_frames` are
the seed. The val split's windows drive early stopping. Each test clip is then generated whole (g2v.models.bt
generate_bt: consecutive windows, each seeded by the last frames so far, the first by the mean training pose),
un-standardised, projected onto SO(3) and smoothed with Savitzky-Golay as the released baseline does.
"""
from __future__ import annotations

import json

import numpy as np
import pandas as pd

from g2v.errors import ParamError
from g2v.models.bt import BT, BTConfig, generate_bt
from g2v.motion.canonical import rotations_from_features
from g2v.motion.rotations import project_to_so3
from g2v.motion.smooth import smooth_rotations
from g2v.motion.standardise import Standardiser
from g2v.systems import load_corpus_context, write_system
from g2v.tables import clip_rows, read_vectors
from g2v.text.timing import ClipWords, source_clip
from g2v.text.vectors import load_vectors
from g2v.text.vocab import Vocab
from g2v.train.bt import BTSample, bt_samples, train_bt
from g2v.train.fit import save_trained


def clip_words(words: pd.DataFrame) -> dict[str, ClipWords]:
    """clip -> its timed normalised words (ingest's words.parquet)."""
    return {str(clip): ClipWords.from_table(rows) for clip, rows in words.groupby("clip")}


def split_samples(meta: pd.DataFrame, x: np.ndarray, words: dict[str, ClipWords], split: str,
                  config: BTConfig, fps: float) -> list[BTSample]:
    """BT windows of every clip of one split; `x` (N, 135) standardised rows of `meta` (frames.parquet)."""
    out: list[BTSample] = []
    frame = meta["frame"].to_numpy()
    for clip, _, rows in clip_rows(meta, split):
        rows = rows[np.argsort(frame[rows], kind="stable")]
        cw = words.get(source_clip(clip), ClipWords.empty())
        out += bt_samples(x[rows], cw.words, cw.starts, cw.ends, config, fps=fps)
    return out


def bt_config(p: dict, vocab_size: int, embed_dim: int, pose_dim: int) -> BTConfig:
    """The model config from the `baseline_bt` params."""
    if p["stride"] != p["window"] - p["seed_frames"]:
        # Generation overlaps consecutive windows by exactly the seed frames, so the stride is not free.
        raise ParamError(f"baseline_bt.stride ({p['stride']}) must equal window - seed_frames "
                         f"({p['window']} - {p['seed_frames']} = {p['window'] - p['seed_frames']})")
    try:
        return BTConfig(vocab_size=vocab_size, embed_dim=embed_dim, hidden=p["hidden"],
                        encoder_layers=p["encoder_layers"], decoder_layers=p["decoder_layers"],
                        pose_dim=pose_dim, n_frames=p["window"], n_seed=p["seed_frames"], dropout=p["dropout"],
                        freeze_embeddings=not p["finetune_embeddings"], loss_l1=p["l1_weight"],
                        loss_continuity=p["continuity_weight"], loss_variance=p["variance_weight"],
                        continuity=p["continuity"])
    except ValueError as e:
        raise ParamError(f"baseline_bt: {e}") from None


def clip_motion(model: BT, vocab: Vocab, cw: ClipWords, frames: int, seed_pose: np.ndarray,
                standardiser: Standardiser, fps: float, savgol_window: int, savgol_order: int) -> np.ndarray:
    """One test clip's whole duration: (frames, 15, 3, 3) rotations, smoothed."""
    z = generate_bt(model, vocab, cw.words, cw.starts, cw.ends, frames, seed_pose, fps=fps)  # (F, 135)
    R = project_to_so3(rotations_from_features(standardiser.invert(z)))
    # The released baseline smooths the whole sequence; there are no chunk seams to blend (boundary_frames 0).
    return smooth_rotations(R, model.config.stride, 0, savgol_window, savgol_order)


def run(ctx) -> dict:
    p = ctx.params["baseline_bt"]
    pre = ctx.input("preprocess")
    corpus = load_corpus_context(ctx.input("ingest"), pre)
    fps = corpus.fps
    meta, x = read_vectors(ctx.input("preprocess", "frames"), "features")
    words = clip_words(pd.read_parquet(ctx.input("ingest", "words")))

    # Windows and vocabulary do not depend on the word vectors, so cut them with a provisional config.
    shape = bt_config(p, vocab_size=2, embed_dim=1, pose_dim=x.shape[1])
    train = split_samples(meta, x, words, "train", shape, fps)
    val = split_samples(meta, x, words, "val", shape, fps)
    if not train or not val:
        raise ValueError(f"baseline_bt: {len(train)} training and {len(val)} validation windows of "
                         f"{p['window']} frames; both splits need a clip at least that long")
    vocab = Vocab.build(s.words for s in train)
    vectors, found = load_vectors(p["embedding"], list(vocab.words), seed=p["seed"])
    config = bt_config(p, len(vocab), int(vectors.shape[1]), x.shape[1])
    model, curve, metrics = train_bt(
        train, val, vocab, vectors, config, epochs=p["epochs"], batch_size=p["batch_size"], lr=p["lr"],
        patience=p["patience"], seed=p["seed"], device=ctx.device, progress=ctx.show_progress)
    save_trained(ctx, model, config, curve)
    ctx.output("vocab").write_text(json.dumps(vocab.to_dict()))

    seed_pose = x[(meta["split"] == "train").to_numpy()].mean(axis=0)  # standardised mean training pose
    motions = {clip: clip_motion(model, vocab, words.get(clip, ClipWords.empty()), corpus.frames(clip), seed_pose,
                                 corpus.standardiser, fps, p["savgol_window"], p["savgol_order"])
               for clip in corpus.test_clips()}
    # How far the generated joints move from their clip mean (0 for a model collapsed to a still pose).
    motion_std = float(np.mean([R.reshape(len(R), -1).std(axis=0).mean() for R in motions.values()]))
    ctx.log(f"{len(train)} training and {len(val)} validation windows; val L1 {metrics['val_l1']:.4f} "
            f"(mean pose {metrics['mean_pose_l1']:.4f}); {len(motions)} test clips")
    summary = write_system(ctx.out, "baseline_bt", motions, corpus, fps)
    return {**summary, "train_windows": len(train), "val_windows": len(val), "vocab": len(vocab),
            "vectors_found": round(float(np.mean(found)), 4), "val_l1": float(metrics["val_l1"]),
            "mean_pose_l1": float(metrics["mean_pose_l1"]), "hold_l1": float(metrics["hold_l1"]),
            "best_epoch": int(metrics["best_epoch"]), "epochs": int(metrics["epochs_run"]),
            "motion_std": round(motion_std, 6)}
