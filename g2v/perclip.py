"""Per-clip work of ingest and preprocess, each clip's result cached under its own content key.

A corpus is many clips, and most of ingest's and preprocess's work is one clip at a time: parse its BVH and
transcript (ingest), resample its rotations and compute its features and joint positions (preprocess). That
work is a *clip unit*: an artifact of its own in the store (`ingest.clip/<key>/`, `preprocess.clip/<key>/`),
with a manifest like a stage's. The stages then only merge the units (splits, the standardiser fitted on the
training clips, the tables), which is cheap. Adding a clip to a corpus computes that clip's units only;
editing a transcript changes that clip's ingest unit (and nothing of preprocess: its unit reads the motion
only).

A unit's key hashes what its result depends on and nothing else:
  ingest.clip      the clip's name, the sha256 of its BVH and of its transcript, the transcript format, the code
  preprocess.clip  the clip's name and the sha256 of its BVH (it reads the motion, never the words), the
                   per-clip preprocess params (fps, resample, joint map, mirror), the code
so a split, a validation count or the normalisation changes no unit. A unit never depends on the split: with
preprocess.mirror the mirrored copy is computed for every clip and the merge keeps it for training clips.

The keys are computed by the plan where the corpus is a folder (`g2v status` then says which clips a run
would compute) and by the stages themselves (the demo corpus is generated inside ingest). Nothing here imports
torch or Prefect; g2v.engine.units runs a unit into the store.
"""
from __future__ import annotations

import hashlib
import json
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

INGEST_UNIT = "ingest.clip"
PREPROCESS_UNIT = "preprocess.clip"
UNIT_KINDS = (INGEST_UNIT, PREPROCESS_UNIT)
UNITS_FILE = "units.json"   # in the ingest artifact: clip -> its ingest.clip key
# The per-clip preprocess params (the rest of `preprocess` is the merge's).
PREPROCESS_CLIP_PARAMS = ("fps", "resample", "joint_map", "custom_joint_map", "mirror", "mirror_axis")


@dataclass(frozen=True)
class UnitSpec:
    """One clip unit: everything needed to compute it, in plain values (it travels to a Dask worker)."""
    kind: str
    clip: str
    key: str
    args: dict[str, Any]       # what the unit's function reads: file paths, params, an input unit's key
    inputs: dict[str, str]     # input unit kind -> key


def _hash(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


_CODE: dict[str, str] = {}


def unit_code() -> str:
    """The hash of this module and what it imports (as a stage's code hash)."""
    if "code" not in _CODE:
        from g2v.engine.codehash import code_files, code_hash
        _CODE["code"] = code_hash(code_files(__name__))
    return _CODE["code"]


def ingest_spec(clip: str, motion: Path, transcript: Path | None, fmt: str, motion_hash: str,
                transcript_hash: str | None) -> UnitSpec:
    key = _hash({"unit": INGEST_UNIT, "clip": clip, "motion": motion_hash, "transcript": transcript_hash,
                 "format": fmt if transcript is not None else None, "code": unit_code()})
    return UnitSpec(INGEST_UNIT, clip, key, {
        "clip": clip, "motion": str(motion), "transcript": None if transcript is None else str(transcript),
        "format": fmt, "motion_sha256": motion_hash, "transcript_sha256": transcript_hash}, {})


def preprocess_spec(clip: str, motion_sha256: str, preprocess: dict, where: str, skeleton: str | None = None,
                    ingest_dir: Path | None = None) -> UnitSpec:
    """Keyed by the clip's BVH content (the unit reads its motion, never its words) and the per-clip params.
    `where` (the motion file, for messages), `skeleton` and `ingest_dir` (where the parsed motion is read)
    are not part of the key: the BVH's hash stands for them."""
    p = {k: preprocess[k] for k in PREPROCESS_CLIP_PARAMS}
    key = _hash({"unit": PREPROCESS_UNIT, "clip": clip, "motion": motion_sha256, "params": p,
                 "code": unit_code()})
    return UnitSpec(PREPROCESS_UNIT, clip, key, {
        "clip": clip, "params": p, "where": where, "skeleton": skeleton,
        "ingest_dir": None if ingest_dir is None else str(ingest_dir)}, {"motion_sha256": motion_sha256})


def specs_from_ingest(ingest_dir: Path, preprocess: dict) -> list[UnitSpec]:
    """The preprocess units of a finished ingest artifact (its clips.parquet), in its order."""
    import pyarrow.parquet as pq

    clips = pq.read_table(ingest_dir / "clips.parquet",
                          columns=["clip", "motion_file", "motion_sha256", "skeleton"]).to_pylist()
    return [preprocess_spec(c["clip"], c["motion_sha256"], preprocess, c["motion_file"], c["skeleton"],
                            ingest_dir) for c in clips]


def corpus_specs(data: dict, preprocess: dict | None, root: Path, hashes: dict[str, str] | None = None,
                 hasher=None) -> tuple[list[UnitSpec], list[UnitSpec]]:
    """The ingest (and, given `preprocess`, the preprocess) units of a corpus folder, in clip order.

    File hashes come from `hashes` (path -> sha256, as the plan has them), else from `hasher`, else are read."""
    from g2v.corpus import list_clips, patterns

    _, _, fmt = patterns(data, root)

    def digest(path: Path) -> str:
        if hashes is not None and str(path) in hashes:
            return hashes[str(path)]
        if hasher is not None:
            return hasher.hash(path)
        return sha256_file(path)

    ingest, prep = [], []
    for c in list_clips(data, root):
        spec = ingest_spec(c.clip, c.motion, c.transcript, fmt, digest(c.motion),
                           None if c.transcript is None else digest(c.transcript))
        ingest.append(spec)
        if preprocess is not None:
            prep.append(preprocess_spec(c.clip, spec.args["motion_sha256"], preprocess,
                                        str(c.motion.relative_to(root))))
    return ingest, prep


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# --- the units' work -------------------------------------------------------------------------------------

def run_ingest_clip(spec: UnitSpec, out: Path) -> dict:
    """BVH -> motion.parquet (one float64 column per channel), transcript -> words.parquet; info.json holds
    the clip's fps, frames, duration, skeleton (id and joints) and words' extent."""
    import pandas as pd

    from g2v.motion.bvh import read_bvh
    from g2v.motion.table import skeleton_id, skeleton_to_dict, write_motion_table
    from g2v.text.transcripts import read_transcript, words_table

    a = spec.args
    motion = read_bvh(Path(a["motion"]))
    write_motion_table(out / "motion.parquet", motion)
    if a["transcript"] is None:
        words = pd.DataFrame({"clip": [], "word": [], "norm": [], "start": [], "end": []})
    else:
        words = words_table(spec.clip, read_transcript(Path(a["transcript"]), a["format"]))
    words = words.astype({"clip": str, "word": str, "norm": str, "start": "float64", "end": "float64"})
    words.to_parquet(out / "words.parquet", index=False)
    info = {"clip": spec.clip, "fps": motion.fps, "frames": motion.n_frames, "duration": motion.duration,
            "skeleton": skeleton_id(motion.skeleton), "skeleton_joints": skeleton_to_dict(motion.skeleton),
            "n_words": len(words), "words_end": float(words["end"].max()) if len(words) else None,
            "has_transcript": a["transcript"] is not None}
    (out / "info.json").write_text(json.dumps(info))
    return {"frames": motion.n_frames, "words": len(words)}


def _joint_map_spec(p: dict, names: list[str], where: str):
    from g2v.motion.skeleton import guess_joint_map
    spec = p["joint_map"]
    if spec == "custom":
        return dict(p["custom_joint_map"])
    if spec == "auto":
        return guess_joint_map(names, where)
    return spec


def run_preprocess_clip(spec: UnitSpec, out: Path) -> dict:
    """One clip's rotations at the target fps -> features (N, 135, float64, not yet standardised) and joint
    positions, for the clip and (preprocess.mirror) its mirrored copy: features.npy, positions.npy,
    (mirror_features.npy, mirror_positions.npy), info.json (frames, the resolved joint map, its warnings)."""
    from g2v.motion.canonical import canonical_positions, features_from_rotations
    from g2v.motion.mirror import mirror_rotations
    from g2v.motion.resample import resample_rotations
    from g2v.motion.skeleton import CANONICAL_JOINTS, resolve_joint_map
    from g2v.motion.table import read_motion_table, skeleton_from_dict

    p, where = spec.args["params"], spec.args["where"]
    ing = Path(spec.args["ingest_dir"])           # the merged ingest artifact holding this clip's motion
    skeleton = skeleton_from_dict(json.loads((ing / "skeletons.json").read_text())[spec.args["skeleton"]])
    motion = read_motion_table(ing / "motion" / f"{spec.clip}.parquet", skeleton)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        jm = resolve_joint_map(skeleton.names, _joint_map_spec(p, skeleton.names, where), where)
    fps = float(p["fps"])
    # Only the canonical joints are converted (15 of Trinity's 69); missing ones come back as identity.
    R = motion.rotations(list(jm.source))                                 # (F_src, 15, 3, 3)
    R = resample_rotations(R, motion.fps, fps, method=p["resample"])       # (F, 15, 3, 3)
    variants = [("", R)]
    if p["mirror"]:
        variants.append(("mirror_", mirror_rotations(R, list(CANONICAL_JOINTS), p["mirror_axis"])))
    pos_joints: list[str] = []
    for prefix, Rv in variants:
        n = Rv.shape[0]
        np.save(out / f"{prefix}features.npy", np.asarray(features_from_rotations(Rv)))
        P, pos_joints = canonical_positions(skeleton, jm, Rv)
        np.save(out / f"{prefix}positions.npy", np.asarray(P).reshape(n, -1))
    _, pos_joints = canonical_positions(skeleton, jm, np.broadcast_to(np.eye(3), (1, 15, 3, 3)))
    info = {"clip": spec.clip, "frames": int(R.shape[0]), "skeleton": spec.args["skeleton"],
            "joint_map": {"name": jm.name, "source": list(jm.source), "missing": list(jm.missing)},
            "positions_joints": list(pos_joints), "mirrored": bool(p["mirror"]),
            "log": [str(w.message) for w in caught]}
    (out / "info.json").write_text(json.dumps(info))
    return {"frames": int(R.shape[0])}


UNIT_FUNCTIONS = {INGEST_UNIT: run_ingest_clip, PREPROCESS_UNIT: run_preprocess_clip}


# --- the plan's view: which clips a run would compute --------------------------------------------------

def plan_units(params: dict, stage: str, raw: dict[str, str], planned: dict) -> list[UnitSpec]:
    """The stage's clip units for a corpus folder (none for the demo corpus, generated inside ingest)."""
    from g2v.corpus import corpus_root

    data = params["data"]
    root = corpus_root(data)
    if root is None:
        return []
    if stage == "ingest":
        return corpus_specs(data, None, root, hashes=raw)[0]
    if stage == "preprocess":
        ingest = planned["ingest"].units if "ingest" in planned else []
        return [preprocess_spec(s.clip, s.args["motion_sha256"], params["preprocess"], s.args["motion"])
                for s in ingest]
    return []
