"""A planted corpus on disk: motion and word-timed transcripts with a planted text-to-gesture relation.

`generate_demo_corpus(out_dir, spec=...)` writes one corpus spec (`g2v.demo.specs`) in its layout:

    trinity:    out_dir/Motion/<clip>.bvh   out_dir/Transcripts/<clip>.json (Google Speech-to-Text JSON,
                                                                              one result segment per sentence)
    genea2022:  out_dir/bvh/<clip>.bvh      out_dir/tsv/<clip>.tsv          ("start<TAB>end<TAB>word" lines)
    both:       out_dir/relation.json       the planted relation and every planted event (schema below)

Clips are named Recording_001, Recording_002, ... except the last `spec.n_test` (2 for trinity, 3 for
studio), TestSeq001 ..., so the default params' test rule (``TestSeq*``) holds them out; a small corpus
keeps two Recordings (one to train on, one to validate), see `clip_names`.

relation.json, version 2: everything `g2v.demo.relation` needs to detect the planted gestures of any
spec, with times in seconds and angles in degrees:

    {"version": 2, "spec": name, "fps": motion fps, "layout": "trinity" | "genea2022",
     "rig": {"name", "rotation_order", "joint_map": the built-in map that picks the canonical joints,
             "canonical": {canonical joint: {"joint": rig joint or null, "order": e.g. "ZXY" or null,
                                             "rest": [3 angles in that order] or null}}},
     "triggers": {trigger word: gesture name},
     "gestures": {gesture name: {"description", "seconds", "two_handed",
                                 "keys": [{"u": normalised time in (0, 1),
                                           "pose": {rig joint: [3 absolute angles]}}, ...]}},
     "interpolation": "smoothstep",   # rest at u = 0 and 1, keys blended with a smoothstep
     "min_gap_seconds": shortest gap between one planted gesture's end and the next onset,
     "events": [{"clip", "word", "start", "end", "gesture"}, ...],
     "spontaneous": [{"clip", "kind", "start", "end"}, ...]}   # base-motion movements, NOT planted

A two-handed gesture's keys already hold both sides; a joint a key does not name is at rest there.

Everything follows from `seed`: the same arguments give byte-identical files. Each clip draws from its
own random streams (text, motion, speaker, spontaneous movements), so clip k is the same whatever
`n_clips` is, except for the trigger deck, which is dealt across clips in order to keep the trigger
counts balanced.
"""
from __future__ import annotations

import json
import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from g2v.demo.animate import animate_clip, draw_speaker
from g2v.demo.schema import RELATION_VERSION
from g2v.demo.spec import LAYOUTS, CorpusSpec
from g2v.demo.specs import get_spec
from g2v.demo.timeline import ClipScript, TimedWord, TriggerDeck, layout_clip, place_spontaneous
from g2v.errors import ParamError
from g2v.motion.bvh import write_bvh

_TEXT_STREAM, _MOTION_STREAM, _DECK_STREAM, _SPEAKER_STREAM, _SPONTANEOUS_STREAM = 0, 1, 2, 3, 4


def clip_names(n_clips: int, n_test: int = 2) -> list[str]:
    """Recording_001 ... for all but the last `n_test` clips, then TestSeq001 ...

    Two Recordings stay where there are three clips or more (one to train on, one for the default params'
    validation clip), one otherwise.
    """
    n_test = max(0, min(n_test, n_clips - (2 if n_clips >= 3 else 1)))
    n_train = n_clips - n_test
    return [f"Recording_{i + 1:03d}" for i in range(n_train)] + [f"TestSeq{i + 1:03d}" for i in range(n_test)]


def _write_text(path: Path, text: str) -> None:
    """Write beside the target and rename, so a reader never sees half a file."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8", newline="\n")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def google_json(script: ClipScript, rng: np.random.Generator) -> list[dict]:
    """The clip's transcript as Google Speech-to-Text results: one segment per sentence.

    Like the Trinity files, a segment's "transcript" has the words without their sentence marks and,
    after the first segment, a leading space; "words" keep the marks.
    """
    segments = []
    for k, words in enumerate(script.sentences):
        text = " ".join(w.text.rstrip(".,?!") for w in words)
        segments.append({"alternatives": [{
            "transcript": (" " if k else "") + text,
            "confidence": round(float(rng.uniform(0.78, 0.96)), 8),
            "words": [_google_word(w) for w in words],
        }], "language_code": "en-us"})
    return segments


def _google_word(w: TimedWord) -> dict:
    return {"start_time": f"{w.start:.3f}s", "end_time": f"{w.end:.3f}s", "word": w.text}


def tsv_lines(script: ClipScript) -> str:
    """The clip's transcript as Talking With Hands TSV: one "start<TAB>end<TAB>word" line per word."""
    return "".join(f"{w.start:.3f}\t{w.end:.3f}\t{w.text}\n" for words in script.sentences for w in words)


def relation_of(spec: CorpusSpec, fps: float, events: list[dict], spontaneous: list[dict]) -> dict:
    """relation.json's content (module docstring) for a spec written at `fps`."""
    rig = spec.rig
    return {
        "version": RELATION_VERSION,
        "spec": spec.name,
        "fps": fps,
        "layout": spec.layout,
        "rig": {"name": rig.name, "rotation_order": rig.rotation_order, "joint_map": rig.joint_map,
                "canonical": rig.canonical_rest()},
        "triggers": dict(spec.lexicon.triggers),
        "gestures": {name: {
            "description": g.description, "seconds": g.seconds, "two_handed": g.two_handed,
            "keys": [{"u": u, "pose": {j: [float(a) for a in angles] for j, angles in sorted(pose.items())}}
                     for u, pose in g.absolute_keys(rig)],
        } for name, g in spec.gestures.items()},
        "interpolation": "smoothstep",
        "min_gap_seconds": spec.speech.gesture_gap[0],
        "events": events,
        "spontaneous": spontaneous,
    }


def _check_args(spec: CorpusSpec, n_clips: int, clip_seconds: float, fps: float) -> None:
    if not isinstance(n_clips, (int, np.integer)) or isinstance(n_clips, bool) or n_clips < 1:
        raise ParamError(f"demo n_clips must be a whole number >= 1, got {n_clips!r}")
    if not fps > 0:
        raise ParamError(f"demo fps must be positive, got {fps!r}")
    longest = max(g.seconds for g in spec.gestures.values())
    if not clip_seconds >= 3 * longest:
        raise ParamError(f"demo clip_seconds ({clip_seconds!r}) must be at least 3 x the longest planted "
                         f"gesture ({longest} s) to hold one")


def generate_demo_corpus(out_dir: Path, *, spec: str | CorpusSpec = "trinity", n_clips: int = 10,
                         clip_seconds: float = 30.0, fps: float | None = None, seed: int = 0,
                         variability: float = 1.0) -> dict:
    """Write a planted corpus into `out_dir` (which must exist) and return its relation (relation.json).

    `spec` names a built-in spec (``trinity``, ``studio``) or is a CorpusSpec; `fps` None = the spec's;
    `variability` scales the base motion's between-clip and slow variability (`BaseMotion.scaled`).
    """
    spec = get_spec(spec) if isinstance(spec, str) else spec
    fps = spec.fps if fps is None else float(fps)
    if not (isinstance(variability, (int, float)) and variability >= 0):
        raise ParamError(f"demo variability must be a number >= 0, got {variability!r}")
    if variability != 1.0:
        spec = replace(spec, base=spec.base.scaled(float(variability)))
    _check_args(spec, n_clips, clip_seconds, fps)
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        raise ParamError(f"demo corpus folder {out_dir} does not exist; create it first")
    motion_dir, text_dir, suffix = LAYOUTS[spec.layout]
    (out_dir / motion_dir).mkdir(exist_ok=True)
    (out_dir / text_dir).mkdir(exist_ok=True)

    skeleton = spec.rig.skeleton()
    n_frames = int(round(clip_seconds * fps))
    duration = n_frames / fps
    moves = {m.name: m.seconds for m in spec.base.spontaneous}
    deck = TriggerDeck(np.random.default_rng([seed, _DECK_STREAM]), spec.lexicon.triggers)
    events, spontaneous = [], []
    for k, clip in enumerate(clip_names(n_clips, spec.n_test)):
        text_rng = np.random.default_rng([seed, k, _TEXT_STREAM])
        script = layout_clip(text_rng, deck, duration, spec.lexicon, spec.durations, spec.speech)
        movements = place_spontaneous(np.random.default_rng([seed, k, _SPONTANEOUS_STREAM]), script.events,
                                      duration, moves, spec.base.spontaneous_per_minute,
                                      spec.speech.gesture_gap[0])
        speaker = draw_speaker(np.random.default_rng([seed, k, _SPEAKER_STREAM]), spec.base)
        values = animate_clip(script, movements, speaker, np.random.default_rng([seed, k, _MOTION_STREAM]), fps,
                              n_frames, spec.rig, spec.gestures, spec.base)
        write_bvh(out_dir / motion_dir / f"{clip}.bvh", skeleton, 1.0 / fps, values)
        text = json.dumps(google_json(script, text_rng), indent=2) + "\n" if spec.layout == "trinity" \
            else tsv_lines(script)
        _write_text(out_dir / text_dir / f"{clip}{suffix}", text)
        events += [{"clip": clip, "word": e.word, "start": e.start, "end": e.end, "gesture": e.gesture}
                   for e in script.events]
        spontaneous += [{"clip": clip, "kind": m.kind, "start": m.start, "end": m.end} for m in movements]

    relation = relation_of(spec, fps, events, spontaneous)
    _write_text(out_dir / "relation.json", json.dumps(relation, indent=2) + "\n")
    return relation


def read_back_rotations(root: Path, fps: float) -> dict[str, np.ndarray]:
    """clip -> the 15 canonical joints' rotations (F, 15, 3, 3) at `fps`, read back from every BVH file under
    `root` through the joint map the skeleton's names call for and resampled, as preprocess reads them."""
    import warnings

    from g2v.motion.bvh import read_bvh
    from g2v.motion.resample import resample_rotations
    from g2v.motion.skeleton import MissingJointWarning, guess_joint_map, resolve_joint_map, select_rotations

    out = {}
    for path in sorted(Path(root).rglob("*.bvh")):
        motion = read_bvh(path)
        names = motion.skeleton.names
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MissingJointWarning)  # the twh map has no Neck1, as it says
            joint_map = resolve_joint_map(names, guess_joint_map(names, path), path)
        out[path.stem] = resample_rotations(select_rotations(motion.rotations(), names, joint_map), motion.fps, fps)
    return out
