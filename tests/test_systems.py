"""The system output layer (g2v.systems) and the two text-free baselines, on the tiny built corpus."""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from g2v.motion.bvh import read_bvh
from g2v.motion.canonical import canonical_positions, rotations_from_features
from g2v.motion.rotations import euler_to_matrix, project_to_so3
from g2v.motion.skeleton import resolve_joint_map
from g2v.motion.table import write_motion_table
from g2v.systems import ClipInfo, CorpusContext, ground_truth, load_corpus_context, read_system, write_system
from g2v.tables import read_vectors

BOUNDARY = 4  # baseline_random's documented seam blending


def _latest(store: Path, stage: str) -> Path:
    return store / "latest" / stage


@pytest.fixture(scope="module")
def corpus(built_store) -> CorpusContext:
    return load_corpus_context(_latest(built_store, "ingest"), _latest(built_store, "preprocess"))


def _random_rotations(frames: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return euler_to_matrix(rng.uniform(-170, 170, size=(frames, 15, 3)), "ZXY")


def _is_rotation(R: np.ndarray) -> bool:
    eye = np.broadcast_to(np.eye(3), R.shape)
    return np.allclose(np.swapaxes(R, -1, -2) @ R, eye, atol=1e-6) and np.allclose(np.linalg.det(R), 1, atol=1e-6)


def test_corpus_context(corpus):
    assert corpus.fps == 20.0
    assert corpus.test_clips() == ["TestSeq001", "TestSeq002"]
    info = corpus.clip("TestSeq001")
    assert info.split == "test" and info.frames == 240 and abs(info.source_fps - 59.94) < 1e-6
    assert info.joint_map.name == "trinity" and info.joint_map.source[8] == "RightArm"
    assert info.motion_path.is_file()
    assert not any("~mirror" in c for c in corpus.clips)
    with pytest.raises(KeyError, match="not in the corpus"):
        corpus.clip("NoSuchClip")


def test_write_read_round_trip_and_bvh(corpus, tmp_path):
    motions = {c: _random_rotations(corpus.clip(c).frames, i) for i, c in enumerate(corpus.test_clips())}
    summary = write_system(tmp_path, "random", motions, corpus, corpus.fps)
    assert summary == {"system": "random", "clips": 2, "frames": 480}

    back = read_system(tmp_path)
    assert sorted(back) == sorted(motions)
    for c, R in motions.items():
        np.testing.assert_allclose(back[c], R, atol=1e-5)

    poses = pd.read_parquet(tmp_path / "poses.parquet", columns=["clip", "frame", "time"])
    np.testing.assert_allclose(poses["time"].to_numpy()[:3], [0.0, 0.05, 0.1])

    clip = corpus.test_clips()[0]
    info = corpus.clip(clip)
    m = read_bvh(tmp_path / "bvh" / f"{clip}.bvh")
    assert m.n_frames == info.frames and abs(m.fps - corpus.fps) < 1e-9
    modelled = list(info.joint_map.source)
    np.testing.assert_allclose(m.rotations(modelled), motions[clip], atol=1e-4)
    others = [n for n in m.skeleton.names if n not in modelled]
    np.testing.assert_allclose(m.rotations(others), np.broadcast_to(np.eye(3), (m.n_frames, len(others), 3, 3)),
                               atol=1e-9)
    # The root stands still where the actor stood on average.
    np.testing.assert_allclose(m.root_positions(), np.broadcast_to(corpus.mean_root_position(clip),
                                                                    (m.n_frames, 3)), atol=1e-5)


def test_write_system_rejects_wrong_frame_count(corpus, tmp_path):
    clip = corpus.test_clips()[0]
    with pytest.raises(ValueError, match=r"239 frames, but the clip has 240 frames at 20 fps"):
        write_system(tmp_path, "short", {clip: _random_rotations(239, 0)}, corpus, corpus.fps)


def test_write_system_uses_each_joints_rotation_order(shared_data, tmp_path):
    """A real CMU skeleton (ZYX channels, no Spine3): the written BVH must read back to the same matrices."""
    src = read_bvh(shared_data / "cmu" / "example.bvh")
    write_motion_table(tmp_path / "ref.parquet", src)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        jm = resolve_joint_map(src.skeleton.names, "cmu")
    frames = 30
    info = ClipInfo("cmu", "test", "s", src.skeleton, jm, frames, src.fps, tmp_path / "ref.parquet")
    corpus = CorpusContext({"cmu": info}, 20.0, standardiser=None, positions_joints=[])
    R = _random_rotations(frames, 3)
    write_system(tmp_path / "out", "random", {"cmu": R}, corpus, 20.0)
    m = read_bvh(tmp_path / "out" / "bvh" / "cmu.bvh")
    assert m.skeleton.rotation_order("LowerBack") == "ZYX"
    present = [i for i, s in enumerate(jm.source) if s is not None]
    np.testing.assert_allclose(m.rotations([jm.source[i] for i in present]), R[:, present], atol=1e-4)
    np.testing.assert_allclose(m.root_positions()[0], src.root_positions().mean(axis=0), atol=1e-5)


def test_ground_truth_matches_preprocessed_positions(built_store, corpus):
    pre = _latest(built_store, "preprocess")
    clips = corpus.test_clips()
    gt = ground_truth(pre, corpus, clips)
    meta, pos = read_vectors(pre / "positions.parquet", "positions")
    for c in clips:
        info = corpus.clip(c)
        assert gt[c].shape == (info.frames, 15, 3, 3) and _is_rotation(gt[c])
        P, joints = canonical_positions(info.skeleton, info.joint_map, gt[c])
        assert joints == corpus.positions_joints
        rows = (meta["clip"] == c).to_numpy()
        order = np.argsort(meta["frame"].to_numpy()[rows])
        # Features went through float32 standardisation; positions are tens of cm, so 1e-3 cm is float32 noise.
        np.testing.assert_allclose(P.reshape(info.frames, -1), pos[rows][order], atol=2e-3)


def _train_features(pre: Path, corpus: CorpusContext) -> tuple[pd.DataFrame, np.ndarray]:
    meta, x = read_vectors(pre / "frames.parquet", "features")
    train = (meta["split"] == "train").to_numpy()
    return meta[train].reset_index(drop=True), corpus.standardiser.invert(x[train])


def test_baseline_mean_is_the_constant_mean_pose(built_store, corpus):
    out = _latest(built_store, "baseline_mean")
    motions = read_system(out)
    assert sorted(motions) == corpus.test_clips()
    _, raw = _train_features(_latest(built_store, "preprocess"), corpus)
    expected = project_to_so3(rotations_from_features(raw.mean(axis=0)[None]))[0]
    for c, R in motions.items():
        assert R.shape[0] == corpus.clip(c).frames
        np.testing.assert_allclose(R, np.broadcast_to(expected, R.shape), atol=1e-5)
        assert (out / "bvh" / f"{c}.bvh").is_file()


def _training_chunk_rotations(built_store: Path, corpus: CorpusContext) -> tuple[list[tuple[str, int]], np.ndarray]:
    chunks = pd.read_parquet(_latest(built_store, "chunk") / "chunks.parquet")
    train = chunks[chunks["split"] == "train"]
    meta, raw = _train_features(_latest(built_store, "preprocess"), corpus)
    names, rots = [], []
    for c, s, e in zip(train["clip"], train["start_frame"], train["end_frame"]):
        rows = meta.index[(meta["clip"] == c) & (meta["frame"] >= s) & (meta["frame"] < e)].to_numpy()
        rows = rows[np.argsort(meta["frame"].to_numpy()[rows])]
        names.append((c, int(s)))
        rots.append(project_to_so3(rotations_from_features(raw[rows])))
    return names, np.stack(rots)  # (K, n, 15, 3, 3)


def test_baseline_random_pieces_are_real_training_chunks(built_store, corpus):
    out = _latest(built_store, "baseline_random")
    motions = read_system(out)
    assert sorted(motions) == corpus.test_clips()
    names, library = _training_chunk_rotations(built_store, corpus)
    n = library.shape[1]
    pieces = pd.read_parquet(out / "pieces.parquet")
    keep = slice(BOUNDARY, n - BOUNDARY)  # frames no seam blend touches
    for c, R in motions.items():
        assert R.shape[0] == corpus.clip(c).frames and _is_rotation(R)
        recorded = pieces[pieces["clip"] == c].sort_values("piece")
        assert len(recorded) == -(-len(R) // n)
        for j, rec in zip(range(len(R) // n), recorded.itertuples()):
            piece = R[j * n:(j + 1) * n][keep]
            err = np.abs(library[:, keep] - piece).reshape(len(library), -1).max(axis=1)
            best = int(np.argmin(err))
            assert err[best] < 1e-5, f"{c} piece {j} matches no training chunk (closest {err[best]:.2e})"
            assert names[best] == (rec.source_clip, rec.source_start)
    # Several different chunks were drawn, so this is not one chunk repeated.
    assert len(pieces[["source_clip", "source_start"]].drop_duplicates()) > 3


def test_baseline_random_is_seeded(built_store, tmp_path):
    from g2v.engine.runner import StageContext
    from g2v.stages import baseline_random

    def run(seed: int, out: Path) -> dict[str, np.ndarray]:
        out.mkdir()
        inputs = {s: _latest(built_store, s) for s in ("ingest", "preprocess", "chunk")}
        # The engine's own context, outside the engine: inputs and outputs by catalog name, nothing stored.
        ctx = StageContext(stage="baseline_random", key="test", params={"baseline_random": {"seed": seed}},
                           inputs=inputs, out=out, runtime={})
        baseline_random.run(ctx)
        return read_system(out)

    stored = read_system(_latest(built_store, "baseline_random"))
    again = run(0, tmp_path / "a")
    other = run(1, tmp_path / "b")
    for c in stored:
        np.testing.assert_array_equal(again[c], stored[c])
    assert any(not np.allclose(other[c], stored[c]) for c in stored)


def test_baseline_random_blends_seams_of_short_chunks(store_copy):
    """Table II's 5-frame chunks: the 4-frame seam blend does not fit half a chunk, so fewer frames are blended."""
    from g2v.engine.runner import run_stages
    from g2v.engine.session import open_plan

    from conftest import TINY

    plan = open_plan(TINY, ["vqvae.chunk_len=5", "generate.boundary_frames=2"], store_copy, until="baseline_random")
    results = {r.stage: r for r in run_stages(plan)}
    assert results["baseline_random"].status == "ran"
    motions = read_system(results["baseline_random"].path)
    assert motions and all(np.isfinite(m).all() for m in motions.values())
