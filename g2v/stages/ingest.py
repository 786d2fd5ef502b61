"""ingest: a corpus folder (or the generated demo corpus) -> clips, words and raw motion tables.

Reads:  params `data`; the corpus's BVH and transcript files and its relation.json if any (hashed by content
        for the key).
Writes: clips.parquet   clip, split, motion_file, motion_sha256, transcript_file, transcript_sha256, fps, frames,
                        duration, skeleton, n_words
        words.parquet   clip, word, norm, start, end (seconds; one row per normalised word)
        motion/<clip>.parquet  one float64 column per BVH channel ("Joint.Channel"), the file's values
        skeletons.json  skeleton id -> joints (name, parent, offset, channels, end site)
        units.json      clip -> the key of its ingest.clip unit (g2v/perclip.py), which did the clip's work
        demo_corpus/    only for the built-in demo corpus: the generated files (spec data.demo.spec)
        relation.json   only for a planted corpus (the built-in demo, or a folder holding a relation.json
                        written by g2v.demo): the planted relation, checked against the clips
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd

from g2v.corpus import PLANTED_RELATION, ClipFiles, assign_splits, corpus_root, list_clips, patterns
from g2v.errors import InputError, ParamError
from g2v.perclip import corpus_specs


def _missing(ctx, data: dict, root: Path, c: ClipFiles) -> None:
    _problem(ctx, data["missing_transcript"], str(c.motion), "no transcript for this clip "
             f"(looked for {c.clip} under {', '.join(patterns(data, root)[1])})")


def _problem(ctx, policy: str, what: str, message: str) -> None:
    """A data problem the params say to stop at (error) or to report and go on (warn: once per clip)."""
    if policy == "error":
        raise InputError(what, message)
    if policy != "warn":
        raise ParamError(f"expected 'error' or 'warn', got '{policy}'")
    ctx.warn(f"{what}: {message}")


def _demo_corpus(data: dict, out: Path) -> tuple[Path, str]:
    """Generate the built-in demo corpus (spec data.demo.spec) under `out`; its folder and layout."""
    from g2v.demo.corpus import generate_demo_corpus
    from g2v.demo.specs import get_spec

    demo = data["demo"]
    spec = get_spec(str(demo.get("spec", "trinity")))
    fps = demo.get("fps", "auto")
    if isinstance(fps, str) and fps != "auto":
        raise ParamError(f"data.demo.fps: expected auto or a number, got {fps!r}")
    root = out / "demo_corpus"
    root.mkdir()
    generate_demo_corpus(root, spec=spec, n_clips=int(demo["n_clips"]),
                         clip_seconds=float(demo["clip_seconds"]),
                         fps=None if fps == "auto" else float(fps), seed=int(demo["seed"]),
                         variability=float(demo.get("variability", 1.0)))
    return root, spec.layout


def _planted_relation(root: Path, clips: list[str]) -> dict | None:
    """A planted corpus's relation.json (see g2v.demo.corpus), checked against the corpus's clips; or None."""
    from g2v.demo.schema import check_relation

    path = root / PLANTED_RELATION
    if not path.is_file():
        return None
    try:
        relation = json.loads(path.read_text(encoding="utf-8"))
        check_relation(relation, clips)
    except ValueError as e:  # json.JSONDecodeError is a ValueError too
        raise InputError(path, str(e)) from None
    return relation


def run(ctx) -> dict:
    data = dict(ctx.params["data"])
    root = corpus_root(data)
    demo = root is None
    if demo:
        root, layout = _demo_corpus(data, ctx.out)
        data = {**data, "layout": layout, "motion_glob": "", "transcript_glob": ""}
    clip_files: list[ClipFiles] = list_clips(data, root)
    _, _, fmt = patterns(data, root)
    relation = _planted_relation(root, [c.clip for c in clip_files])
    if relation is not None:
        # Evaluate reads it from here for the built-in demo and a planted corpus folder alike.
        shutil.copyfile(root / PLANTED_RELATION, ctx.output("relation"))
    splits = assign_splits([c.clip for c in clip_files], data["val"], data["test"])
    for c in clip_files:  # before any clip is read, as before the clips were units
        if c.transcript is None and data["missing_transcript"] == "error":
            _missing(ctx, data, root, c)

    # Each clip's parse is a unit of its own (g2v/perclip.py), cached by its files' content; this stage
    # merges them. File hashes come from the plan where it has them (the demo corpus is hashed here).
    hashes = {**ctx.file_hashes}
    ingest_specs, _ = corpus_specs(data, None, root, hashes=hashes)
    units = ctx.clip_units(ingest_specs)
    skeletons: dict[str, dict] = {}
    clip_rows, word_tables = [], []
    for c, spec in zip(clip_files, ingest_specs):
        unit = units[c.clip]
        info = json.loads((unit / "info.json").read_text())
        skeletons.setdefault(info["skeleton"], info["skeleton_joints"])
        ctx.link_from_unit(unit, "motion.parquet", ctx.output("motion", clip=c.clip))
        words = pd.read_parquet(unit / "words.parquet")
        if c.transcript is None:
            _missing(ctx, data, root, c)
        elif info["words_end"] is not None and info["words_end"] > info["duration"] + 1e-6:
            _problem(ctx, data["transcript_overrun"], str(c.transcript),
                     f"words run to {info['words_end']:.3f} s but the motion "
                     f"({c.motion.name}) lasts {info['duration']:.3f} s")
        word_tables.append(words)
        clip_rows.append({
            "clip": c.clip, "split": splits[c.clip],
            "motion_file": str(c.motion.relative_to(root)), "motion_sha256": spec.args["motion_sha256"],
            "transcript_file": None if c.transcript is None else str(c.transcript.relative_to(root)),
            "transcript_sha256": spec.args["transcript_sha256"],
            "fps": info["fps"], "frames": info["frames"], "duration": info["duration"],
            "skeleton": info["skeleton"], "n_words": info["n_words"],
        })
    ctx.output("units").write_text(json.dumps({s.clip: s.key for s in ingest_specs}, indent=1))
    clips = pd.DataFrame(clip_rows)
    clips.to_parquet(ctx.output("clips"), index=False)
    words = pd.concat([w for w in word_tables if len(w)], ignore_index=True) if any(len(w) for w in word_tables) \
        else pd.DataFrame({"clip": [], "word": [], "norm": [], "start": [], "end": []})
    words = words.astype({"clip": str, "word": str, "norm": str, "start": "float64", "end": "float64"})
    words.to_parquet(ctx.output("words"), index=False)
    ctx.output("skeletons").write_text(json.dumps(skeletons, indent=1))
    counts = clips["split"].value_counts().to_dict()
    ctx.table("clips", clips[["clip", "split", "fps", "frames", "duration", "n_words"]].to_dict("records"))
    return {"clips": len(clips), "train": counts.get("train", 0), "val": counts.get("val", 0),
            "test": counts.get("test", 0), "words": len(words),
            "minutes": round(float(clips["duration"].sum()) / 60, 2), "demo": demo,
            "planted_events": 0 if relation is None else len(relation["events"])}
