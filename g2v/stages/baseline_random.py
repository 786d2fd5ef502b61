"""baseline_random: real training chunks in random order, no text (does the translator beat a shuffle?).

Reads:  ingest (clips.parquet, skeletons.json, motion/<clip>.parquet for the root position);
        preprocess (frames.parquet, clips.parquet, standardiser.npz, joint_map.json);
        chunk (chunks.parquet: the train rows' clip, mirrored, start_frame, end_frame);
        params `baseline_random.seed`.
Writes: the system layout of g2v.systems:
        bvh/<clip>.bvh   one per test clip
        poses.parquet    clip, frame, time, rotations (135 x float32)
        pieces.parquet   clip, piece, start_frame, source_clip, source_start (which training chunk went where)
For each test clip (in sorted order, one seeded numpy Generator for all) whole training chunks are drawn with
replacement and laid end to end until the clip is covered; the last one is cut. The seams are blended as the
proposed system's are (BOUNDARY_FRAMES frames either side, fewer in chunks too short to hold them;
g2v.motion.smooth.blend_boundaries) and no
Savitzky-Golay pass follows: the generate stage's smoothing is its own choice, and the seams are what would
otherwise tell this baseline apart by its jumps alone.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from g2v.motion.canonical import rotations_from_features
from g2v.motion.smooth import smooth_rotations
from g2v.systems import load_corpus_context, write_system
from g2v.tables import read_vectors

BOUNDARY_FRAMES = 4


def training_chunks(chunks: pd.DataFrame) -> tuple[pd.DataFrame, int]:
    """The chunk table's training rows, in a fixed order, and their common length in frames."""
    train = chunks[chunks["split"] == "train"].sort_values(["clip", "start_frame"]).reset_index(drop=True)
    if not len(train):
        raise ValueError("the chunk table has no training chunks to draw from")
    lengths = (train["end_frame"] - train["start_frame"]).unique()
    if len(lengths) != 1:
        raise ValueError(f"training chunks differ in length ({sorted(lengths.tolist())} frames)")
    return train, int(lengths[0])


def draw_pieces(rng: np.random.Generator, n_chunks: int, frames: int, chunk_len: int) -> np.ndarray:
    """Indices of the training chunks laid end to end to cover `frames` frames."""
    return rng.integers(0, n_chunks, size=-(-frames // chunk_len))


def run(ctx) -> dict:
    seed = int(ctx.params["baseline_random"]["seed"])
    pre = ctx.input("preprocess")
    corpus = load_corpus_context(ctx.input("ingest"), pre)
    train, n = training_chunks(pd.read_parquet(ctx.input("chunk", "chunks")))

    meta, x = read_vectors(ctx.input("preprocess", "frames"), "features", filters=[("split", "==", "train")])
    raw = corpus.standardiser.invert(x)                                            # (N, 135)
    # Row of each (clip, frame) in `raw`: chunks name their frames by clip and frame number.
    row_of = {clip: rows.to_numpy()[np.argsort(meta["frame"].to_numpy()[rows.to_numpy()])]
              for clip, rows in meta.groupby("clip").groups.items()}
    chunk_feats = np.empty((len(train), n, raw.shape[1]))                         # (K, n, 135)
    for k, (c, s) in enumerate(zip(train["clip"], train["start_frame"])):
        rows = row_of.get(c, np.zeros(0, dtype=np.int64))[s:s + n]
        if len(rows) != n:
            raise ValueError(f"training chunk {c} frames {s}..{s + n - 1} is not in preprocess frames.parquet")
        chunk_feats[k] = raw[rows]

    rng = np.random.default_rng(seed)
    motions, pieces = {}, []
    for clip in corpus.test_clips():
        F = corpus.clip(clip).frames
        picks = draw_pieces(rng, len(train), F, n)
        feats = chunk_feats[picks].reshape(-1, chunk_feats.shape[-1])[:F]         # (F, 135)
        # A blend must stay under half a chunk: Table II's 1- and 5-frame chunks have room for 0 and 2.
        blend = min(BOUNDARY_FRAMES, (n - 1) // 2)
        motions[clip] = smooth_rotations(rotations_from_features(feats), n, blend, 0, 0)
        pieces += [{"clip": clip, "piece": j, "start_frame": j * n, "source_clip": train["clip"].iloc[k],
                    "source_start": int(train["start_frame"].iloc[k])} for j, k in enumerate(picks)]
    pieces = pd.DataFrame(pieces)
    pieces.to_parquet(ctx.output("pieces"), index=False)
    distinct = int(len(pieces[["source_clip", "source_start"]].drop_duplicates()))
    ctx.log(f"{len(pieces)} random training chunks ({distinct} distinct of {len(train)}) "
            f"for {len(motions)} test clips")
    metrics = write_system(ctx.out, "baseline_random", motions, corpus, corpus.fps)
    return {**metrics, "train_chunks": int(len(train)), "distinct_chunks": distinct}
