"""The DAG: every stage, what it reads (input stages and params) and which module implements it.

This module is deliberately light (no torch, no Prefect) so that `g2v status` can compute every stage's key
without importing any of the heavy code. A stage's implementation is a plain module in `g2v.stages` with a
`run(ctx)` function; the engine does caching, paths and manifests.
"""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Stage:
    name: str
    inputs: tuple[str, ...]
    # Params the stage reads: whole sections ("dae") or single keys ("vqvae.chunk_len").
    params: tuple[str, ...]
    module: str
    doc: str
    # "module:function" returning the raw files the stage reads (hashed by content), or None; it is called
    # with the params and the stage's name.
    files: str | None = None
    # "module:function" returning the stage's clip units (g2v/perclip.py) for `g2v status`, or None; it is
    # called with the params, the stage's name, its raw files' hashes and the stages planned so far.
    units: str | None = None
    tags: tuple[str, ...] = field(default=())


STAGES: tuple[Stage, ...] = (
    Stage("ingest", (), ("data",), "g2v.stages.ingest",
          "read the corpus (or generate the demo corpus): clips, words, raw motion",
          files="g2v.corpus:corpus_files", units="g2v.perclip:plan_units"),
    Stage("preprocess", ("ingest",), ("preprocess",), "g2v.stages.preprocess",
          "15 joints as 3x3 matrices at the target fps, standardised; joint positions for metrics",
          units="g2v.perclip:plan_units"),
    Stage("dae", ("preprocess",), ("dae",), "g2v.stages.dae",
          "frame-level denoising autoencoder 135 -> 40"),
    Stage("encode", ("preprocess", "dae"), ("encode",), "g2v.stages.encode",
          "every frame through the DAE encoder"),
    Stage("vqvae", ("encode",), ("vqvae",), "g2v.stages.vqvae",
          "sequence-level VQ-VAE over n-frame chunks of DAE latents"),
    Stage("chunk", ("ingest", "encode", "vqvae"), ("chunk", "preprocess.fps"),
          "g2v.stages.chunk",
          "(text, token) chunks and translator windows"),
    Stage("translator", ("chunk",), ("translator",),
          "g2v.stages.translator", "seq2seq words -> gesture tokens", files="g2v.corpus:embedding_files"),
    Stage("generate", ("ingest", "preprocess", "dae", "vqvae", "chunk", "translator"), ("generate",),
          "g2v.stages.generate", "test clips: words -> tokens -> poses -> BVH"),
    Stage("baseline_bt", ("ingest", "preprocess"), ("baseline_bt",), "g2v.stages.baseline_bt",
          "Yoon et al. 2019 text baseline: words -> poses frame by frame", files="g2v.corpus:embedding_files"),
    Stage("baseline_mean", ("ingest", "preprocess"), ("baseline_mean",), "g2v.stages.baseline_mean",
          "the mean training pose for every frame"),
    Stage("baseline_random", ("ingest", "preprocess", "chunk"), ("baseline_random",),
          "g2v.stages.baseline_random", "real training chunks in random order, no text"),
    Stage("fgd_extractor", ("preprocess",), ("fgd_extractor",), "g2v.stages.fgd_extractor",
          "the FGD feature extractor trained on the training split's real motion"),
    Stage("evaluate", ("ingest", "preprocess", "dae", "vqvae", "chunk", "translator", "generate", "baseline_bt",
                       "baseline_mean", "baseline_random", "fgd_extractor"), ("evaluate", "vqvae.chunk_len"),
          "g2v.stages.evaluate", "objective metrics of every system and the report"),
)

BY_NAME = {s.name: s for s in STAGES}


def stage(name: str) -> Stage:
    try:
        return BY_NAME[name]
    except KeyError:
        import difflib
        close = difflib.get_close_matches(name, list(BY_NAME), n=1, cutoff=0.0)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise KeyError(f"unknown stage '{name}'{hint}") from None


def implemented() -> tuple[Stage, ...]:
    """Stages whose implementation module exists (the DAG grows issue by issue)."""
    from importlib.util import find_spec
    return tuple(s for s in STAGES if find_spec(s.module) is not None)


def ancestors(name: str, stages: tuple[Stage, ...] = STAGES) -> list[str]:
    by = {s.name: s for s in stages}
    seen: list[str] = []

    def visit(n: str) -> None:
        for i in by[n].inputs:
            if i not in seen:
                visit(i)
                seen.append(i)

    visit(name)
    return seen


def descendants(name: str, stages: tuple[Stage, ...] = STAGES) -> list[str]:
    out: list[str] = []
    for s in stages:
        if name in s.inputs or any(i in out for i in s.inputs):
            out.append(s.name)
    return out
