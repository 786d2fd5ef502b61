"""The bundled demo corpus: motion and word-timed transcripts with a planted text-to-gesture relation.

`generate_demo_corpus` writes, in the Trinity / GENEA 2020 layout:

    out_dir/Motion/<clip>.bvh          the demo character (g2v.demo.rig) at `fps`
    out_dir/Transcripts/<clip>.json    Google Speech-to-Text JSON, one result segment per sentence
    out_dir/relation.json              the planted relation and every planted event (schema below)

Clips are named Recording_001, Recording_002, ... except the last two, TestSeq001 and TestSeq002, so a
split rule can hold them out as the test set (with fewer than three clips only the last one is a
TestSeq, and a single clip is a Recording).

relation.json: {"version": 1, "fps": motion fps, "gesture_seconds": s,
                "triggers": {trigger word: gesture name}, "gestures": {gesture name: description},
                "events": [{"clip", "word", "start", "end", "gesture"}, ...]} with times in seconds.

Everything follows from `seed`: the same arguments give byte-identical files. Each clip draws from its
own random streams (text, motion), so clip k is the same whatever `n_clips` is, except for the trigger
deck, which is dealt across clips in order to keep the trigger counts balanced.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from g2v.demo.animate import animate_clip
from g2v.demo.gestures import GESTURES
from g2v.demo.grammar import TRIGGERS
from g2v.demo.rig import demo_skeleton
from g2v.demo.timeline import ClipScript, TimedWord, TriggerDeck, layout_clip
from g2v.errors import ParamError
from g2v.motion.bvh import write_bvh

RELATION_VERSION = 1
_TEXT_STREAM, _MOTION_STREAM, _DECK_STREAM = 0, 1, 2


def clip_names(n_clips: int) -> list[str]:
    """Recording_001 ... for all but the last two clips, then TestSeq001, TestSeq002."""
    n_test = min(2, n_clips - 1) if n_clips > 1 else 0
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


def _google_time(seconds: float) -> str:
    return f"{seconds:.3f}s"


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
    return {"start_time": _google_time(w.start), "end_time": _google_time(w.end), "word": w.text}


def _check_args(n_clips: int, clip_seconds: float, fps: float, gesture_seconds: float) -> None:
    if not isinstance(n_clips, (int, np.integer)) or n_clips < 1:
        raise ParamError(f"demo n_clips must be a whole number >= 1, got {n_clips!r}")
    if not fps > 0:
        raise ParamError(f"demo fps must be positive, got {fps!r}")
    if not gesture_seconds > 0:
        raise ParamError(f"demo gesture_seconds must be positive, got {gesture_seconds!r}")
    if not clip_seconds >= 3 * gesture_seconds:
        raise ParamError(f"demo clip_seconds ({clip_seconds!r}) must be at least 3 x gesture_seconds "
                         f"({gesture_seconds!r}) to hold one planted gesture")


def generate_demo_corpus(out_dir: Path, *, n_clips: int = 10, clip_seconds: float = 30.0,
                         fps: float = 59.94, seed: int = 0, gesture_seconds: float = 1.0) -> dict:
    """Write the demo corpus into `out_dir` (which must exist) and return the relation (relation.json)."""
    _check_args(n_clips, clip_seconds, fps, gesture_seconds)
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        raise ParamError(f"demo corpus folder {out_dir} does not exist; create it first")
    (out_dir / "Motion").mkdir(exist_ok=True)
    (out_dir / "Transcripts").mkdir(exist_ok=True)

    skeleton = demo_skeleton()
    n_frames = int(round(clip_seconds * fps))
    duration = n_frames / fps
    deck = TriggerDeck(np.random.default_rng([seed, _DECK_STREAM]))
    events = []
    for k, clip in enumerate(clip_names(n_clips)):
        text_rng = np.random.default_rng([seed, k, _TEXT_STREAM])
        motion_rng = np.random.default_rng([seed, k, _MOTION_STREAM])
        script = layout_clip(text_rng, deck, duration, gesture_seconds)
        values = animate_clip(script, motion_rng, fps, n_frames, gesture_seconds)
        write_bvh(out_dir / "Motion" / f"{clip}.bvh", skeleton, 1.0 / fps, values)
        _write_text(out_dir / "Transcripts" / f"{clip}.json",
                    json.dumps(google_json(script, text_rng), indent=2) + "\n")
        events += [{"clip": clip, "word": e.word, "start": e.start, "end": e.end, "gesture": e.gesture}
                   for e in script.events]

    relation = {
        "version": RELATION_VERSION,
        "fps": fps,
        "gesture_seconds": gesture_seconds,
        "triggers": dict(TRIGGERS),
        "gestures": {name: g.description for name, g in GESTURES.items()},
        "events": events,
    }
    _write_text(out_dir / "relation.json", json.dumps(relation, indent=2) + "\n")
    return relation
