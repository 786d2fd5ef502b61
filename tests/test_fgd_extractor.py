"""The FGD feature extractor (g2v/models/fgd.py) and its training (g2v/train/fgd.py), on tiny
synthetic motion: two families of sinusoidal joint trajectories that differ in tempo and in
which joints move."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

from g2v.metrics.fgd import fgd
from g2v.models.fgd import FGDExtractor, FGDExtractorConfig
from g2v.models.checkpoint import load_model, save_model
from g2v.models.fgd import extract_features, make_windows
from g2v.train.fgd import train_fgd_extractor, window_statistics

FPS, J, WINDOW = 20.0, 5, 30


def _family(kind: str, n_seq: int, n_frames: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Joints swinging along fixed directions with a lag along the chain: slow and large with
    the first joints leading ("slow"), or fast and small with the last ones leading ("fast")."""
    t = np.arange(n_frames)[:, None, None] / FPS
    dirs = np.random.default_rng(42 if kind == "slow" else 43).normal(size=(J, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    weights = np.linspace(1.0, 0.2, J) if kind == "slow" else np.linspace(0.2, 1.0, J)
    amp = 12.0 if kind == "slow" else 5.0
    lag = 0.3 * np.arange(J)[None, :, None]
    rest = 10.0 * np.arange(J)[None, :, None]
    out = []
    for _ in range(n_seq):
        freq = rng.uniform(0.4, 0.8) if kind == "slow" else rng.uniform(2.5, 3.5)
        phase = rng.uniform(0, 2 * np.pi)
        P = rest + amp * weights[None, :, None] * dirs[None] * np.sin(
            2 * np.pi * freq * t + phase + lag)
        out.append(P + rng.normal(scale=0.2, size=P.shape))
    return out


def _windows(seqs: list[np.ndarray], stride: int = 5) -> np.ndarray:
    return np.concatenate([make_windows(P, WINDOW, stride) for P in seqs])


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    train = _family("slow", 6, 120, rng) + _family("fast", 6, 120, rng)
    val = _family("slow", 1, 120, rng) + _family("fast", 1, 120, rng)
    test_slow, test_fast = _family("slow", 8, 120, rng), _family("fast", 8, 120, rng)
    return {"train": _windows(train), "val": _windows(val), "slow": test_slow, "fast": test_fast}


@pytest.fixture(scope="module")
def trained(data):
    return train_fgd_extractor(data["train"], data["val"], epochs=12, batch_size=32, seed=0)


def test_make_windows_cuts_and_flattens():
    P = np.arange(100 * J * 3, dtype=np.float64).reshape(100, J, 3)
    W = make_windows(P, window=30, stride=10)
    assert W.shape == (8, 30, J * 3) and W.dtype == np.float32
    assert np.array_equal(W[3], P[30:60].reshape(30, J * 3))
    assert make_windows(P[:29], 30, 10).shape == (0, 30, J * 3)
    assert make_windows(P[:30], 30, 10).shape == (1, 30, J * 3)
    with pytest.raises(ValueError, match=r"\(F, J, 3\)"):
        make_windows(P.reshape(100, -1), 30, 10)


@pytest.mark.parametrize("window", [30, 31, 8])
def test_model_shapes(window):
    model = FGDExtractor(FGDExtractorConfig(n_joints=J, window=window)).eval()
    x = torch.randn(4, window, J * 3)
    recon, z = model(x)
    assert recon.shape == (4, window, J * 3) and z.shape == (4, 32)
    assert model.encode(x).shape == (4, 32)
    with pytest.raises(ValueError, match="expected windows"):
        model.encode(torch.randn(4, window + 1, J * 3))


def test_window_statistics_floor():
    W = np.zeros((4, 30, 6), dtype=np.float32)
    W[:, :, 0] = np.arange(30)
    mean, std = window_statistics(W, std_floor=0.5)
    assert mean[0] == pytest.approx(14.5) and std[0] == pytest.approx(np.arange(30).std())
    assert np.all(std[1:] == 0.5)


def test_training_lowers_validation_loss(trained, data):
    model, curve, metrics = trained
    assert isinstance(curve, pd.DataFrame)
    assert list(curve.columns) == ["epoch", "train_loss", "val_loss"]
    assert curve["epoch"].tolist() == list(range(1, 13))
    assert metrics["best_val_loss"] < 0.6 * metrics["initial_val_loss"]
    assert metrics["best_val_loss"] == pytest.approx(curve["val_loss"].min())
    assert curve["train_loss"].iloc[-1] < curve["train_loss"].iloc[0]
    # The statistics of the training windows travel with the model.
    mean, std = window_statistics(data["train"])
    assert np.allclose(model.mean.numpy(), mean) and np.allclose(model.std.numpy(), std)


def test_features_separate_motion_families(trained, data):
    model = trained[0]
    slow = extract_features(model, data["slow"], stride=5)
    fast = extract_features(model, data["fast"], stride=5)
    assert slow.shape == (8 * 19, 32)
    half = len(slow) // 2
    between = fgd(slow, fast)
    # Within a family FGD is only covariance-estimation noise (32-D from 76 windows a half).
    for feats in (slow, fast):
        within = fgd(feats[:half], feats[half:])
        assert between > 5 * within, (between, within)


def test_training_is_deterministic(data):
    small_train, small_val = data["train"][:64], data["val"][:16]
    _, c1, _ = train_fgd_extractor(small_train, small_val, epochs=2, batch_size=16, seed=7)
    _, c2, _ = train_fgd_extractor(small_train, small_val, epochs=2, batch_size=16, seed=7)
    pd.testing.assert_frame_equal(c1, c2)


def test_save_load_roundtrip(trained, data, tmp_path):
    model = trained[0]
    path = tmp_path / "fgd.pt"
    save_model(path, model, model.config)
    payload = torch.load(path, weights_only=True)
    assert payload["config"] == {"n_joints": J, "window": WINDOW, "feature_dim": 32,
                                 "batch_norm": True, "negative_slope": 0.2}
    loaded = load_model(path, FGDExtractor, FGDExtractorConfig)
    a = extract_features(model, data["slow"][:2], stride=10)
    b = extract_features(loaded, data["slow"][:2], stride=10)
    assert np.array_equal(a, b)


def test_extract_features_rejects_mismatches(trained):
    model = trained[0]
    with pytest.raises(ValueError, match="30-frame"):
        extract_features(model, [np.zeros((50, J, 3))], window=20)
    with pytest.raises(ValueError, match="joints"):
        extract_features(model, [np.zeros((50, J + 1, 3))])
    with pytest.raises(ValueError, match="no windows"):
        extract_features(model, [np.zeros((10, J, 3))])


def test_training_rejects_bad_windows():
    with pytest.raises(ValueError, match="no windows"):
        train_fgd_extractor(np.zeros((0, 30, 6)), np.zeros((2, 30, 6)), epochs=1, seed=0)
    with pytest.raises(ValueError, match="differ in shape"):
        train_fgd_extractor(np.zeros((4, 30, 6)), np.zeros((2, 20, 6)), epochs=1, seed=0)
    with pytest.raises(ValueError, match="batch_size"):
        train_fgd_extractor(np.zeros((4, 30, 6)), np.zeros((2, 30, 6)), epochs=1, seed=0,
                            batch_size=1)
