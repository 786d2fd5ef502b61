"""The DAG: every stage, what it reads (input stages and params), which module implements it, and the
catalog of what it writes.

This module is deliberately light (no torch, no Prefect) so that `g2v status` can compute every stage's key
without importing any of the heavy code. A stage's implementation is a plain module in `g2v.stages` with a
`run(ctx)` function; the engine does caching, paths and manifests.

The catalog (WRITES, below the DAG) names every file of every artifact once: a stage writes
`ctx.output("model")` and reads `ctx.input("preprocess", "frames")`, the engine checks after `run(ctx)` that
exactly the declared files were written (and a Parquet table's columns), README's "what each stage writes"
table is `writes_table()` (tests/test_catalog.py), and `g2v dag` prints it. Where is frames.parquet written
and read: `grep -rn '"frames"' g2v/`.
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

    @property
    def outputs(self) -> tuple["Output", ...]:
        return WRITES[self.name]

    def output(self, name: str) -> "Output":
        """The declared output `name`; a KeyError naming what the stage does declare otherwise."""
        for o in WRITES[self.name]:
            if o.name == name:
                return o
        raise KeyError(f"stage {self.name} declares no output '{name}' (it writes "
                       f"{', '.join(o.name for o in WRITES[self.name])}; see WRITES in g2v/pipeline.py)")


@dataclass(frozen=True)
class Output:
    """One file (or one file per clip, `{clip}` in the path) of a stage's artifact."""
    name: str                       # what code calls it: ctx.output("frames"), ctx.input("preprocess", "frames")
    path: str                       # relative to the artifact; `{clip}` one file per clip, `**` any files below
    doc: str                        # README's table and `g2v dag`
    columns: tuple[str, ...] = ()   # a Parquet table's columns in order, checked after the run (when it has rows)
    optional: bool = False          # written only in some configurations (dae.enabled false, a planted corpus)

    def file(self, **fields: str) -> str:
        if "**" in self.path:
            raise ValueError(f"output {self.name} ({self.path}) is a folder of files, not one file")
        try:
            return self.path.format(**fields)
        except KeyError as e:
            raise KeyError(f"output {self.name} ({self.path}) needs {e.args[0]}=...") from None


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

def _o(name: str, path: str, doc: str, *columns: str, optional: bool = False) -> Output:
    return Output(name, path, doc, tuple(columns), optional)


# What each stage writes under artifacts/<stage>/<key>/ (besides manifest.json, the engine's): every file once.
_MODEL = _o("model", "model.pt", '{"config", "state_dict"} (g2v/models/checkpoint.py)')
_SYSTEM = (_o("bvh", "bvh/{clip}.bvh", "every test clip's motion in its corpus skeleton"),
           _o("poses", "poses.parquet", "what the metrics read (g2v/systems.py)", "clip", "frame", "time",
              "rotations"))
WRITES: dict[str, tuple[Output, ...]] = {
    "ingest": (
        _o("clips", "clips.parquet", "the corpus's clips, their source files and sha256",
           "clip", "split", "motion_file", "motion_sha256", "transcript_file", "transcript_sha256", "fps",
           "frames", "duration", "skeleton", "n_words"),
        _o("words", "words.parquet", "one row per normalised word, times in seconds",
           "clip", "word", "norm", "start", "end"),
        _o("motion", "motion/{clip}.parquet", "one float64 column per BVH channel"),
        _o("skeletons", "skeletons.json", "skeleton id -> joints"),
        _o("units", "units.json", "clip -> the key of its ingest.clip unit"),
        _o("demo_corpus", "demo_corpus/**", "the built-in demo corpus's generated files", optional=True),
        _o("relation", "relation.json", "a planted corpus's text-to-gesture relation", optional=True),
    ),
    "preprocess": (
        _o("frames", "frames.parquet", "135 standardised rotation-matrix values per frame, and centred: the "
           "same with the clip's posture removed, what the models see",
           "clip", "split", "mirrored", "frame", "time", "features", "centred"),
        _o("posture", "posture.json", "the posture method and its window"),
        _o("positions", "positions.parquet", "joint positions in cm, for the metrics",
           "clip", "split", "mirrored", "frame", "time", "positions"),
        _o("clips", "clips.parquet", "frames and duration per clip at the target fps",
           "clip", "split", "mirrored", "skeleton", "frames", "duration"),
        _o("standardiser", "standardiser.npz", "fitted on the training clips"),
        _o("joint_map", "joint_map.json", "each skeleton's resolved joint map"),
    ),
    "dae": (
        Output("model", "model.pt", _MODEL.doc, optional=True),
        _o("curve", "curve.parquet", "per epoch", "epoch", "train_loss", "val_loss", optional=True),
        _o("disabled", "disabled.json", "instead of both with dae.enabled false", optional=True),
    ),
    "encode": (
        _o("latents", "latents.parquet", "40 values per frame", "clip", "split", "mirrored", "frame", "latent"),
    ),
    "vqvae": (
        _MODEL,
        _o("curve", "curve.parquet", "reconstruction, token-only reconstruction and perplexity per epoch",
           "epoch", "train_recon", "val_recon", "val_token_recon", "train_ppl", "val_ppl", "train_aux",
           "codes_used", "reseeded"),
    ),
    "chunk": (
        _o("chunks", "chunks.parquet", "one row per n-frame chunk: its words and token",
           "clip", "split", "mirrored", "chunk", "start_frame", "end_frame", "start_s", "end_s", "words", "token"),
        _o("windows", "windows.parquet", "the translator's samples: words, their times, tokens",
           "clip", "split", "mirrored", "window", "start_frame", "start_s", "end_s", "words", "word_starts",
           "word_ends", "tokens"),
        _o("tokens", "tokens.json", "codebook size, chunk length and seconds"),
        _o("token_distances", "token_distances.npy", "K x K distances between the tokens' decoded motion"),
    ),
    "translator": (
        _MODEL,
        _o("vocab", "vocab.json", "the training windows' words"),
        _o("curve", "curve.parquet", "losses, token accuracy, BLEU-4 per epoch",
           "epoch", "train_loss", "val_loss", "val_token_acc", "val_bleu4"),
    ),
    "generate": _SYSTEM + (
        _o("tokens", "tokens.parquet", "the translator's windows of tokens", "clip", "window", "start_chunk",
           "tokens"),
    ),
    "baseline_bt": _SYSTEM + (
        _MODEL,
        _o("vocab", "vocab.json", "the training windows' words"),
        _o("curve", "curve.parquet", "per epoch", "epoch", "train_loss", "val_loss", "val_l1"),
    ),
    "baseline_mean": _SYSTEM,
    "baseline_random": _SYSTEM + (
        _o("pieces", "pieces.parquet", "which training chunk went where",
           "clip", "piece", "start_frame", "source_clip", "source_start"),
    ),
    "fgd_extractor": (
        _MODEL,
        _o("curve", "curve.parquet", "per epoch", "epoch", "train_loss", "val_loss"),
    ),
    "evaluate": (
        _o("metrics", "metrics.parquet", "every system's metrics", "system", "metric", "value", "std"),
        _o("metrics_json", "metrics.json", "the same, the planted rates and the report's facts"),
        _o("histograms", "histograms.parquet", "velocity and acceleration histograms",
           "system", "kind", "bin_start", "bin_end", "count"),
        _o("tokens", "tokens.parquet", "every system's tokens", "system", "clip", "chunk", "token"),
        _o("report", "report.md", "Table I, notes and the figures"),
        _o("velocity_histogram", "velocity_histogram.png", "figure"),
        _o("acceleration_histogram", "acceleration_histogram.png", "figure"),
        _o("codebook_usage", "codebook_usage.png", "figure"),
        _o("training_curves", "training_curves.png", "figure, when curves exist", optional=True),
        _o("video", "video.mp4", "a stick-figure video (evaluate.video)", optional=True),
        _o("video_gif", "video.gif", "instead, when MP4 writing fails", optional=True),
    ),
}


def writes_table() -> str:
    """README's "what each stage writes" table, from the catalog."""
    rows = ["| stage | writes |", "|---|---|"]
    for s in STAGES:
        cells = []
        for o in s.outputs:
            shown = o.path.replace("{clip}", "<clip>").replace("/**", "/")
            extra = f": {', '.join(o.columns)}" if o.columns else ""
            cells.append(f"`{shown}` ({o.doc}{extra}{'; optional' if o.optional else ''})")
        rows.append(f"| {s.name} | {'; '.join(cells)} |")
    return "\n".join(rows)


BY_NAME = {s.name: s for s in STAGES}
assert set(WRITES) == set(BY_NAME), "every stage declares its outputs in WRITES, and only stages do"


def stage(name: str) -> Stage:
    try:
        return BY_NAME[name]
    except KeyError:
        import difflib
        close = difflib.get_close_matches(name, list(BY_NAME), n=1, cutoff=0.0)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise KeyError(f"unknown stage '{name}'{hint}") from None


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
