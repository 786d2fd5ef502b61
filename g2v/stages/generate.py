"""generate: every test clip's words -> gesture tokens -> poses -> BVH (the paper's Algorithm 1).

Reads:  ingest (clips, words, skeletons), preprocess (standardiser, clips, frames for retrieval), dae, vqvae,
        chunk (training chunks' tokens), translator; params `generate`.
Writes: bvh/<clip>.bvh    the clip's whole duration at the target fps, in the corpus skeleton and rotation orders
        poses.parquet     clip, frame, time, rotations (135 x float32: the 15 joints' 3x3 matrices, row-major)
        tokens.parquet    clip, window, start_chunk, tokens (list<int>): the translator's windows, each starting
                          with the previous window's last token (context carried across windows)
"""
from __future__ import annotations

import pandas as pd

from g2v.generation import Generator
from g2v.systems import load_corpus_context, write_system
from g2v.text.timing import ClipWords


def run(ctx) -> dict:
    g = ctx.params["generate"]
    corpus = load_corpus_context(ctx.input("ingest"), ctx.input("preprocess"))
    fps = corpus.fps
    gen = Generator.load(ctx.input("preprocess"), ctx.input("dae"), ctx.input("vqvae"), ctx.input("chunk"),
                         ctx.input("translator"), fps, retrieval=g["decoder"] == "retrieval")
    if g["decoder"] not in ("vqvae", "retrieval"):
        raise ValueError(f"generate.decoder: expected vqvae or retrieval, got '{g['decoder']}'")
    words = pd.read_parquet(ctx.input("ingest", "words"))
    T = gen.translator.config.n_chunks
    motions, token_rows = {}, []
    for i, clip in enumerate(corpus.test_clips()):
        cw = ClipWords.from_table(words[words["clip"] == clip]) if (words["clip"] == clip).any() \
            else ClipWords.empty()
        tokens, R = gen.motion(cw.words, list(cw.starts), list(cw.ends), corpus.frames(clip), gen=g,
                               seed=g["seed"] + i)
        motions[clip] = R
        for w, start in enumerate(range(0, len(tokens), T - 1)):
            token_rows.append({"clip": clip, "window": w, "start_chunk": start, "tokens": tokens[start:start + T]})
            if start + T >= len(tokens):
                break
    summary = write_system(ctx.out, "proposed", motions, corpus, fps)
    pd.DataFrame(token_rows).to_parquet(ctx.output("tokens"), index=False)
    used = {t for r in token_rows for t in r["tokens"]}
    return {**summary, "distinct_tokens": len(used), "decoder": g["decoder"], "strategy": g["strategy"]}
