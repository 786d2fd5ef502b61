"""The baseline_bt stage (Yoon et al. 2019's text baseline) on the tiny built pipeline, and its helpers."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from g2v.errors import ParamError
from g2v.models.bt import BT, BTConfig
from g2v.motion.bvh import read_bvh
from g2v.stages.baseline_bt import bt_config, clip_motion, clip_words, split_samples
from g2v.systems import load_corpus_context, read_system
from g2v.tables import read_vectors
from g2v.text.timing import ClipWords
from g2v.text.vocab import Vocab
from g2v.models.checkpoint import load_model

PARAMS = {"window": 30, "seed_frames": 10, "stride": 20, "hidden": 8, "encoder_layers": 1, "decoder_layers": 1,
          "dropout": 0.1, "finetune_embeddings": True, "l1_weight": 5.0, "continuity_weight": 0.1,
          "variance_weight": 0.5, "continuity": "velocity"}


@pytest.fixture(scope="module")
def art(built_store) -> Path:
    return built_store / "latest" / "baseline_bt"


@pytest.fixture(scope="module")
def corpus(built_store):
    return load_corpus_context(built_store / "latest" / "ingest", built_store / "latest" / "preprocess")


def test_a_bvh_per_test_clip_with_its_frame_count(art, corpus):
    clips = corpus.test_clips()
    assert sorted(p.stem for p in (art / "bvh").glob("*.bvh")) == clips
    for clip in clips:
        m = read_bvh(art / "bvh" / f"{clip}.bvh")
        assert m.n_frames == corpus.frames(clip) and abs(m.fps - corpus.fps) < 1e-9
    motions = read_system(art)
    assert {c: len(R) for c, R in motions.items()} == {c: corpus.frames(c) for c in clips}
    assert (art / "model.pt").is_file() and (art / "vocab.json").is_file()


def test_training_curve_shows_the_loss_decreased(art):
    curve = pd.read_parquet(art / "curve.parquet")
    metrics = json.loads((art / "manifest.json").read_text())["metrics"]
    assert list(curve.columns) == ["epoch", "train_loss", "val_loss", "val_l1"]
    assert len(curve) == metrics["epochs"] >= 2
    assert curve["train_loss"].iloc[-1] < curve["train_loss"].iloc[0]
    assert np.isfinite(curve[["train_loss", "val_loss", "val_l1"]].to_numpy()).all()
    assert metrics["val_l1"] == pytest.approx(curve["val_l1"].iloc[metrics["best_epoch"]], rel=1e-5)
    assert metrics["train_windows"] > 0 and metrics["val_windows"] > 0 and metrics["mean_pose_l1"] > 0


def test_motion_moves_and_is_the_saved_models_output(art, corpus, built_store):
    """Not a stub: the poses vary over time, and the saved model regenerates them exactly."""
    motions = read_system(art)
    model = load_model(art / "model.pt", BT, BTConfig)
    vocab = Vocab.from_dict(json.loads((art / "vocab.json").read_text()))
    words = clip_words(pd.read_parquet(built_store / "latest" / "ingest" / "words.parquet"))
    meta, x = read_vectors(built_store / "latest" / "preprocess" / "frames.parquet", "features")
    seed_pose = x[(meta["split"] == "train").to_numpy()].mean(axis=0)
    torch.set_num_threads(1)
    for clip, R in motions.items():
        flat = R.reshape(len(R), -1)
        # A still pose has std 0 (up to 1e-15 after smoothing); the trained model's drifts ~1e-3 on the tiny run.
        assert flat.std(axis=0).max() > 1e-3
        again = clip_motion(model, vocab, words.get(clip, ClipWords.empty()), len(R), seed_pose,
                            corpus.standardiser, corpus.fps, 15, 2)
        # poses.parquet stores float32.
        np.testing.assert_allclose(R, again, atol=1e-5)
    # The two test clips speak different words, so their motions differ.
    a, b = (motions[c] for c in corpus.test_clips()[:2])
    assert np.abs(a - b).max() > 1e-4


def test_stride_must_be_the_window_minus_its_seed():
    assert bt_config(PARAMS, 5, 4, 135).stride == 20
    with pytest.raises(ParamError, match=r"stride \(15\) must equal window - seed_frames"):
        bt_config({**PARAMS, "stride": 15}, 5, 4, 135)
    with pytest.raises(ParamError, match="baseline_bt: BTConfig.n_seed"):
        bt_config({**PARAMS, "seed_frames": 30, "stride": 0}, 5, 4, 135)


def test_split_samples_windows_and_mirrored_words():
    """Frames out of order in the table, a mirrored copy speaking its source clip's words, another split ignored."""
    n = 55
    frames = np.arange(n)[::-1]
    meta = pd.DataFrame({"clip": ["A~mirror"] * n + ["B"] * n, "split": ["train"] * n + ["val"] * n,
                         "frame": np.concatenate([frames, frames])})
    x = np.zeros((2 * n, 135), np.float32)
    x[:n, 0] = frames  # feature 0 = the frame number
    words = {"A": ClipWords(["early", "late"], np.array([0.1, 2.0]), np.array([0.4, 2.2]))}
    cfg = bt_config(PARAMS, 5, 4, 135)
    samples = split_samples(meta, x, words, "train", cfg, fps=20.0)
    # 55 frames: windows at 0 and 20 (a third at 40 would run past the end); 1.5 s and 2.5 s long.
    assert [s.words for s in samples] == [["early"], ["late"]]
    np.testing.assert_array_equal(samples[1].poses[:, 0], np.arange(20, 50))
    assert [s.words for s in split_samples(meta, x, words, "val", cfg, fps=20.0)] == [[], []]
