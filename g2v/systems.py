"""How every system (ground truth, the proposed model, the baselines) hands its test motion to evaluation.

A system's artifact holds the same two things whoever made it:

    bvh/<clip>.bvh   the clip's motion in its own corpus skeleton, at the target fps: the 15 modelled joints
                     rotate (each in its own channel order), every other joint keeps its rest rotation, and the
                     root stands still at the reference clip's mean root position, unrotated, so the figure
                     stands where the actor stood.
    poses.parquet    clip, frame, time, rotations (135 x float32: the 15 canonical joints' local rotation
                     matrices, row-major, canonical order), what the metrics read.

`load_corpus_context` gathers, from the ingest and preprocess artifacts, what writing and evaluating need per
clip (skeleton, joint map, frame count at the target fps, reference motion) so that no stage re-derives it.
"""
from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from g2v import pipeline
from g2v.errors import InputError
from g2v.motion.bvh.types import Skeleton
from g2v.motion.bvh.values import values_from_rotations
from g2v.motion.bvh.write import write_bvh
from g2v.motion.canonical import FEATURE_DIM, features_from_rotations, rotations_from_features
from g2v.motion.rotations import project_to_so3
from g2v.motion.skeleton import (CANONICAL_JOINTS, JointMap, MissingJointWarning, resolve_joint_map,
                                 rotations_by_source_name)
from g2v.motion.standardise import Standardiser
from g2v.motion.table import read_motion_table, skeleton_from_dict
from g2v.tables import read_vectors, write_vectors

POSES_COLUMN = "rotations"


@dataclass(frozen=True)
class ClipInfo:
    clip: str
    split: str
    skeleton_id: str
    skeleton: Skeleton
    joint_map: JointMap
    frames: int           # at the target fps (preprocess)
    source_fps: float     # the corpus file's own frame rate
    motion_path: Path     # ingest's raw reference motion table (motion/<clip>.parquet)


@dataclass(frozen=True)
class CorpusContext:
    clips: dict[str, ClipInfo]       # the corpus's own clips (no mirrored copies)
    fps: float                       # target fps of every system's motion
    standardiser: Standardiser
    positions_joints: list[str]      # canonical joints in positions.parquet, in its order

    def clip(self, name: str) -> ClipInfo:
        try:
            return self.clips[name]
        except KeyError:
            raise KeyError(f"clip {name!r} is not in the corpus ({len(self.clips)} clips)") from None

    def frames(self, name: str) -> int:
        """The clip's frame count at the target fps: every system's motion for it has exactly this many."""
        return self.clip(name).frames

    def test_clips(self) -> list[str]:
        return sorted(c for c, info in self.clips.items() if info.split == "test")

    def mean_root_position(self, name: str) -> np.ndarray:
        """(3,) the reference clip's root translation averaged over its frames, in the file's units."""
        info = self.clip(name)
        return read_motion_table(info.motion_path, info.skeleton).root_positions().mean(axis=0)


def _target_fps(pre_clips: pd.DataFrame, path: Path) -> float:
    """preprocess stores frames and duration = frames / fps per clip; every clip must agree on the fps."""
    rows = pre_clips[pre_clips["frames"] > 0]
    if not len(rows):
        raise InputError(path, "no clip has any frames")
    fps = (rows["frames"] / rows["duration"]).to_numpy(dtype=np.float64)
    if np.ptp(fps) > 1e-6 * fps[0]:
        raise InputError(path, f"clips disagree on the frame rate ({fps.min():.6f} .. {fps.max():.6f} fps)")
    # frames / (frames / fps) is fps up to rounding; snap it back so 1 / fps writes as the BVH's frame time.
    return float(np.round(fps[0], 9))


def load_corpus_context(ingest_dir: Path, preprocess_dir: Path) -> CorpusContext:
    ingest_dir, preprocess_dir = Path(ingest_dir), Path(preprocess_dir)
    clips = pd.read_parquet(pipeline.path(ingest_dir, "ingest", "clips"))
    skeletons = json.loads(pipeline.path(ingest_dir, "ingest", "skeletons").read_text())
    pre_path = pipeline.path(preprocess_dir, "preprocess", "clips")
    pre = pd.read_parquet(pre_path)
    pre = pre[~pre["mirrored"].astype(bool)]
    frames = dict(zip(pre["clip"].astype(str), pre["frames"].astype(int)))
    saved = json.loads(pipeline.path(preprocess_dir, "preprocess", "joint_map").read_text())

    built: dict[str, tuple[Skeleton, JointMap]] = {}
    infos: dict[str, ClipInfo] = {}
    for c in clips.itertuples(index=False):
        if c.skeleton not in built:
            skeleton = skeleton_from_dict(skeletons[c.skeleton])
            entry = saved["maps"][c.skeleton]
            # Rebuilt from the names preprocess resolved, so it checks against the skeleton again; preprocess
            # has already warned about missing joints once.
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", MissingJointWarning)
                jm = resolve_joint_map(skeleton.names, dict(zip(CANONICAL_JOINTS, entry["source"])),
                                       c.motion_file)
            built[c.skeleton] = (skeleton, replace(jm, name=entry["name"]))
        if c.clip not in frames:
            raise InputError(pre_path, f"clip {c.clip!r} of ingest has no row here")
        skeleton, jm = built[c.skeleton]
        infos[str(c.clip)] = ClipInfo(
            clip=str(c.clip), split=str(c.split), skeleton_id=str(c.skeleton), skeleton=skeleton, joint_map=jm,
            frames=frames[c.clip], source_fps=float(c.fps),
            motion_path=pipeline.path(ingest_dir, "ingest", "motion", clip=c.clip))
    return CorpusContext(clips=infos, fps=_target_fps(pre, pre_path),
                         standardiser=Standardiser.load(pipeline.path(preprocess_dir, "preprocess", "standardiser")),
                         positions_joints=list(saved["positions_joints"]))


def _rest_values(skeleton: Skeleton) -> np.ndarray:
    """(C,) channel values of the rest pose: zero rotations, and any position channel at its joint's OFFSET
    (a position channel replaces the OFFSET component, so zero there would collapse the bone)."""
    base = np.zeros(skeleton.n_channels)
    for i, j in enumerate(skeleton.joints):
        cols, axes = skeleton.position_columns(i)
        base[cols] = j.offset[axes]
    return base


def bvh_values(info: ClipInfo, R15: np.ndarray, root_position: np.ndarray) -> np.ndarray:
    """(F, C) channel values of one clip's BVH: R15 on the modelled joints, rest elsewhere, the root fixed."""
    skeleton = info.skeleton
    root = next(i for i, j in enumerate(skeleton.joints) if j.parent < 0)
    has_position = skeleton.position_columns(root)[0].size > 0
    roots = np.broadcast_to(root_position, (R15.shape[0], 3)) if has_position else None
    return values_from_rotations(skeleton, rotations_by_source_name(R15, info.joint_map),
                                 _rest_values(skeleton), roots)


def write_system(out_dir: Path, system: str, motions: dict[str, np.ndarray], corpus: CorpusContext,
                 fps: float) -> dict:
    """Write bvh/<clip>.bvh and poses.parquet for one system's motions (clip -> (F, 15, 3, 3))."""
    out_dir = Path(out_dir)
    if not motions:
        raise ValueError(f"system {system}: no motion to write")
    metas, feats = [], []
    for clip in sorted(motions):
        info = corpus.clip(clip)
        R = np.asarray(motions[clip], dtype=np.float64)
        if R.ndim != 4 or R.shape[1:] != (len(CANONICAL_JOINTS), 3, 3):
            raise ValueError(f"system {system}, clip {clip}: expected rotations (F, 15, 3, 3), got {R.shape}")
        if R.shape[0] != info.frames:
            raise ValueError(f"system {system}, clip {clip}: {R.shape[0]} frames, but the clip has "
                             f"{info.frames} frames at {corpus.fps:g} fps")
        if not np.isfinite(R).all():
            bad = int(np.argwhere(~np.isfinite(R))[0][0])
            raise ValueError(f"system {system}, clip {clip}: rotations are not finite (first at frame {bad})")
        values = bvh_values(info, R, corpus.mean_root_position(clip))
        bvh = pipeline.path(out_dir, "system", "bvh", clip=clip)
        bvh.parent.mkdir(parents=True, exist_ok=True)
        write_bvh(bvh, info.skeleton, 1.0 / fps, values)
        n = R.shape[0]
        metas.append(pd.DataFrame({"clip": clip, "frame": np.arange(n, dtype=np.int32),
                                   "time": np.arange(n, dtype=np.float64) / fps}))
        feats.append(features_from_rotations(R))
    write_vectors(pipeline.path(out_dir, "system", "poses"), pd.concat(metas, ignore_index=True), POSES_COLUMN,
                  np.concatenate(feats))
    return {"system": system, "clips": len(motions), "frames": int(sum(len(f) for f in feats))}


def read_system(system_dir: Path) -> dict[str, np.ndarray]:
    """clip -> (F, 15, 3, 3) float64 rotations, from a system's poses.parquet."""
    path = pipeline.path(system_dir, "system", "poses")
    meta, x = read_vectors(path, POSES_COLUMN)
    if x.shape[1] != FEATURE_DIM:
        raise InputError(path, f"column {POSES_COLUMN} has {x.shape[1]} values per row, expected {FEATURE_DIM}")
    out: dict[str, np.ndarray] = {}
    for clip, rows in meta.groupby("clip", sort=True):
        frame = rows["frame"].to_numpy()
        order = np.argsort(frame, kind="stable")
        expected = np.arange(len(frame))
        if not np.array_equal(frame[order], expected):
            first = int(np.flatnonzero(frame[order] != expected)[0])
            raise InputError(path, f"clip {clip}: frames are not 0..{len(frame) - 1} without gaps or repeats",
                             frame=int(frame[order][first]))
        out[str(clip)] = rotations_from_features(x[rows.index.to_numpy()[order]].astype(np.float64))
    return out


def real_rotations(features: np.ndarray, standardiser: Standardiser) -> np.ndarray:
    """Standardised (F, 135) features -> (F, 15, 3, 3) rotations on SO(3)."""
    return project_to_so3(rotations_from_features(standardiser.invert(features)))


def ground_truth(preprocess_dir: Path, corpus: CorpusContext, clips: list[str]) -> dict[str, np.ndarray]:
    """clip -> (F, 15, 3, 3): the real motion of `clips` at the target fps, as the model saw it (un-standardised
    features projected onto SO(3))."""
    path = pipeline.path(preprocess_dir, "preprocess", "frames")
    wanted = [str(c) for c in clips]
    if not wanted:
        return {}
    meta, x = read_vectors(path, "features", filters=[("clip", "in", wanted), ("mirrored", "==", False)])
    out: dict[str, np.ndarray] = {}
    for clip in wanted:
        rows = meta.index[meta["clip"] == clip].to_numpy()
        if not rows.size:
            raise InputError(path, f"no frames for clip {clip!r}")
        rows = rows[np.argsort(meta["frame"].to_numpy()[rows], kind="stable")]
        if len(rows) != corpus.clip(clip).frames:
            raise InputError(path, f"clip {clip!r} has {len(rows)} frames, clips.parquet says "
                                   f"{corpus.clip(clip).frames}")
        out[clip] = real_rotations(x[rows], corpus.standardiser)
    return out
