"""ingest: a corpus folder (or the generated demo corpus) -> clips, words and raw motion tables.

Reads:  params `data`; the corpus's BVH and transcript files and its relation.json if any (hashed by content
        for the key).
Writes: clips.parquet   clip, split, motion_file, motion_sha256, transcript_file, transcript_sha256, fps, frames,
                        duration, skeleton, n_words
        words.parquet   clip, word, norm, start, end (seconds; one row per normalised word)
        motion/<clip>.parquet  one float64 column per BVH channel ("Joint.Channel"), the file's values
        skeletons.json  skeleton id -> joints (name, parent, offset, channels, end site)
        demo_corpus/    only for the built-in demo corpus: the generated files (spec data.demo.spec)
        relation.json   only for a planted corpus (the built-in demo, or a folder holding a relation.json
                        written by g2v.demo): the planted relation, checked against the clips
"""
from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pandas as pd

from g2v.corpus import PLANTED_RELATION, ClipFiles, assign_splits, corpus_root, list_clips, patterns
from g2v.errors import InputError, ParamError
from g2v.motion.bvh import read_bvh
from g2v.motion.table import skeleton_id, skeleton_to_dict, write_motion_table
from g2v.text.transcripts import read_transcript, words_table


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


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
        shutil.copyfile(root / PLANTED_RELATION, ctx.out / PLANTED_RELATION)
    splits = assign_splits([c.clip for c in clip_files], data["val"], data["test"])

    (ctx.out / "motion").mkdir()
    skeletons: dict[str, dict] = {}
    clip_rows, word_tables = [], []
    for c in clip_files:
        motion = read_bvh(c.motion)
        sid = skeleton_id(motion.skeleton)
        skeletons.setdefault(sid, skeleton_to_dict(motion.skeleton))
        write_motion_table(ctx.out / "motion" / f"{c.clip}.parquet", motion)
        words = pd.DataFrame(columns=["clip", "word", "norm", "start", "end"])
        if c.transcript is None:
            _problem(ctx, data["missing_transcript"], str(c.motion), "no transcript for this clip "
                     f"(looked for {c.clip} under {', '.join(patterns(data, root)[1])})")
        else:
            words = words_table(c.clip, read_transcript(c.transcript, fmt))
            if len(words) and float(words["end"].max()) > motion.duration + 1e-6:
                _problem(ctx, data["transcript_overrun"], str(c.transcript),
                         f"words run to {float(words['end'].max()):.3f} s but the motion "
                         f"({c.motion.name}) lasts {motion.duration:.3f} s")
        word_tables.append(words)
        clip_rows.append({
            "clip": c.clip, "split": splits[c.clip],
            "motion_file": str(c.motion.relative_to(root)), "motion_sha256": _sha256(c.motion),
            "transcript_file": None if c.transcript is None else str(c.transcript.relative_to(root)),
            "transcript_sha256": None if c.transcript is None else _sha256(c.transcript),
            "fps": motion.fps, "frames": motion.n_frames, "duration": motion.duration,
            "skeleton": sid, "n_words": len(words),
        })
    clips = pd.DataFrame(clip_rows)
    clips.to_parquet(ctx.out / "clips.parquet", index=False)
    words = pd.concat([w for w in word_tables if len(w)], ignore_index=True) if any(len(w) for w in word_tables) \
        else pd.DataFrame({"clip": [], "word": [], "norm": [], "start": [], "end": []})
    words = words.astype({"clip": str, "word": str, "norm": str, "start": "float64", "end": "float64"})
    words.to_parquet(ctx.out / "words.parquet", index=False)
    (ctx.out / "skeletons.json").write_text(json.dumps(skeletons, indent=1))
    counts = clips["split"].value_counts().to_dict()
    ctx.table("clips", clips[["clip", "split", "fps", "frames", "duration", "n_words"]].to_dict("records"))
    return {"clips": len(clips), "train": counts.get("train", 0), "val": counts.get("val", 0),
            "test": counts.get("test", 0), "words": len(words),
            "minutes": round(float(clips["duration"].sum()) / 60, 2), "demo": demo,
            "planted_events": 0 if relation is None else len(relation["events"])}
