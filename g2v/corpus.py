"""Corpus layouts on disk: which files are a clip's motion and transcript.

Light on purpose (pathlib only): the engine calls `corpus_files` to hash a corpus's raw files by content
before deciding whether ingest must run.
"""
from __future__ import annotations

import fnmatch
from dataclasses import dataclass
from pathlib import Path

from g2v.errors import InputError, ParamError

# layout -> (motion pattern, transcript patterns, transcript format)
LAYOUTS: dict[str, tuple[str, tuple[str, ...], str]] = {
    "trinity": ("Motion/*.bvh", ("Transcripts/*.json",), "google"),
    "genea2022": ("bvh/*.bvh", ("tsv/*.tsv",), "tsv"),
    "beat": ("*.bvh", ("*.TextGrid",), "textgrid"),
}


# A planted corpus (g2v.demo) written to a folder carries its relation here; ingest passes it on to evaluate.
PLANTED_RELATION = "relation.json"


@dataclass(frozen=True)
class ClipFiles:
    clip: str
    motion: Path
    transcript: Path | None


def detect_layout(root: Path) -> str:
    for name in ("trinity", "genea2022", "beat"):
        motion, _, _ = LAYOUTS[name]
        if any(root.glob(motion)):
            return name
    raise InputError(root, "no motion files found: expected Motion/*.bvh (trinity), bvh/*.bvh (genea2022) "
                           "or *.bvh beside *.TextGrid (beat)")


def patterns(data: dict, root: Path) -> tuple[str, tuple[str, ...], str]:
    layout = data.get("layout", "auto")
    if layout == "auto":
        layout = detect_layout(root)
    if layout not in LAYOUTS:
        raise ParamError(f"data.layout: unknown layout '{layout}' (expected auto, {', '.join(LAYOUTS)})")
    motion, transcripts, fmt = LAYOUTS[layout]
    if data.get("motion_glob"):
        motion = data["motion_glob"]
    if data.get("transcript_glob"):
        transcripts = (data["transcript_glob"],)
    if data.get("transcript_format", "auto") != "auto":
        fmt = data["transcript_format"]
    return motion, transcripts, fmt


def corpus_root(data: dict) -> Path | None:
    """The corpus folder, or None for the demo corpus."""
    if not data.get("corpus"):
        return None
    root = Path(data["corpus"]).expanduser().resolve()
    if not root.is_dir():
        raise ParamError(f"data.corpus: '{data['corpus']}' is not a folder")
    return root


def _by_clip(files: list[Path], what: str, setting: str, pattern: str) -> dict[str, Path]:
    """File stem -> file; two files with one stem (say Motion/TestSeq001.bvh and Motion/old/TestSeq001.bvh
    under a ** pattern) would be one clip twice, so they are refused, naming both."""
    out: dict[str, Path] = {}
    for f in files:
        if f.stem in out:
            raise InputError(f, f"clip {f.stem!r} has two {what} files, {out[f.stem]} and {f}; clip names must "
                                f"be unique: rename one, or narrow {setting} ('{pattern}')")
        out[f.stem] = f
    return out


def list_clips(data: dict, root: Path) -> list[ClipFiles]:
    motion_pat, transcript_pats, _ = patterns(data, root)
    motions = sorted(p for p in root.glob(motion_pat) if p.is_file())
    if not motions:
        raise InputError(root, f"no motion files match '{motion_pat}'")
    by_clip = _by_clip(motions, "motion", "data.motion_glob", motion_pat)
    transcripts: dict[str, Path] = {}
    for pat in transcript_pats:
        found = _by_clip(sorted(p for p in root.glob(pat) if p.is_file() and p.stem in by_clip), "transcript",
                         "data.transcript_glob", pat)
        for clip, f in found.items():
            transcripts.setdefault(clip, f)
    return [ClipFiles(clip, m, transcripts.get(clip)) for clip, m in by_clip.items()]


def corpus_files(params: dict, stage: str = "ingest") -> list[Path]:
    """Every raw file ingest reads (hashed by content for its key); none for the demo corpus."""
    data = params["data"]
    root = corpus_root(data)
    if root is None:
        return []
    files: list[Path] = [root / PLANTED_RELATION] if (root / PLANTED_RELATION).is_file() else []
    for c in list_clips(data, root):
        files.append(c.motion)
        if c.transcript is not None:
            files.append(c.transcript)
    return files


def assign_splits(clips: list[str], val, test) -> dict[str, str]:
    """clip -> train | val | test. `val`/`test`: a count or a list of names/globs."""
    clips = sorted(clips)

    def pick(spec, pool: list[str], from_end: bool, what: str) -> list[str]:
        if isinstance(spec, bool):
            raise ParamError(f"data.{what}: expected a count or a list of names, got {spec!r}")
        if isinstance(spec, int):
            if spec < 0 or spec > len(pool):
                raise ParamError(f"data.{what}: {spec} clips asked for, {len(pool)} available")
            return pool[len(pool) - spec:] if from_end else pool[:spec]
        names = [spec] if isinstance(spec, str) else list(spec)
        chosen = [c for c in pool if any(fnmatch.fnmatchcase(c, str(n)) for n in names)]
        for n in names:
            if not any(fnmatch.fnmatchcase(c, str(n)) for c in clips):
                raise ParamError(f"data.{what}: '{n}' matches no clip (clips: {', '.join(clips[:6])}"
                                 f"{' ...' if len(clips) > 6 else ''})")
        return chosen

    test_clips = pick(test, clips, True, "test")
    rest = [c for c in clips if c not in test_clips]
    val_clips = pick(val, rest, False, "val")
    split = {c: "train" for c in clips}
    split.update({c: "test" for c in test_clips})
    split.update({c: "val" for c in val_clips})
    if not any(v == "train" for v in split.values()):
        raise ParamError("data: no training clips left after the val and test splits")
    return split


def embedding_files(params: dict, stage: str) -> list[Path]:
    """A stage's word-vector file (its section's `embedding: fasttext:PATH`), hashed by content."""
    spec = params[stage]["embedding"]
    if spec.startswith("fasttext:"):
        path = Path(spec.removeprefix("fasttext:")).expanduser().resolve()
        if not path.is_file():
            raise ParamError(f"{stage}.embedding: '{path}' is not a file")
        return [path]
    return []
