"""Tests for the frame-level DAE (g2v.models.dae) and its training loop (g2v.train.dae)."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from g2v.models.dae import DAE, DAEConfig
from g2v.models.checkpoint import load_model, save_model
from g2v.train.dae import train_dae


def low_rank_frames(n: int, seed: int, dim: int = 135, rank: int = 8) -> np.ndarray:
    """Frames on a fixed random rank-8 subspace (the same subspace for every seed) + small noise."""
    basis = np.random.default_rng(1234).standard_normal((rank, dim)) / np.sqrt(rank)
    rng = np.random.default_rng(seed)
    z = rng.standard_normal((n, rank)) * 0.5
    return (z @ basis + 0.01 * rng.standard_normal((n, dim))).astype(np.float32)


@pytest.fixture(scope="module")
def trained():
    train, val = low_rank_frames(800, 0), low_rank_frames(200, 1)
    model, curve, metrics = train_dae(train, val, DAEConfig(), epochs=40, batch_size=64,
                                      lr=3e-3, patience=5, seed=0)
    return train, val, model, curve, metrics


def test_shapes_and_eval_path():
    model = DAE(DAEConfig()).eval()
    x = torch.randn(7, 135)
    z = model.encode(x)
    assert z.shape == (7, 40) and model.decode(z).shape == (7, 135)
    assert torch.all(z.abs() <= 1.0)  # tanh code
    assert torch.equal(model(x), model.decode(model.encode(x)))  # no noise, no dropout in eval


def test_relu_activation_and_config_checks():
    model = DAE(DAEConfig(activation="relu", latent_dim=12)).eval()
    assert torch.all(model.encode(torch.randn(50, 135)) >= 0)
    for bad in ({"activation": "gelu"}, {"noise": "salt"}, {"dropout": 1.0}, {"noise_rho": -1.0}):
        with pytest.raises(ValueError):
            DAEConfig(**bad)


def test_gaussian_corruption_scales_with_data_std():
    model = DAE(DAEConfig(input_dim=4, latent_dim=2, noise_rho=0.1)).train()
    model.set_data_std(torch.tensor([1.0, 2.0, 0.5, 0.0]))
    torch.manual_seed(0)
    x = torch.zeros(20000, 4)
    noise = model.corrupt(x) - x
    expected = torch.tensor([0.1, 0.2, 0.05, 0.0])
    assert torch.allclose(noise.std(0), expected, rtol=0.03, atol=1e-6)
    assert torch.equal(model.eval().corrupt(x), x)
    with pytest.raises(ValueError):
        model.set_data_std(torch.ones(5))


def test_dropout_corruption_drops_the_configured_fraction():
    model = DAE(DAEConfig(input_dim=10, latent_dim=3, noise="dropout", input_dropout=0.2)).train()
    torch.manual_seed(0)
    corrupted = model.corrupt(torch.ones(5000, 10))
    assert abs((corrupted == 0).float().mean().item() - 0.2) < 0.01
    assert torch.allclose(corrupted[corrupted != 0], torch.tensor(1.25))  # inverted dropout


def test_training_forward_is_noisy_but_encode_is_not():
    model = DAE(DAEConfig()).train()
    x = torch.randn(16, 135)
    assert not torch.equal(model(x), model(x))
    assert torch.equal(model.encode(x), model.encode(x))


def test_dae_beats_the_mean_frame_on_low_rank_data(trained):
    train, val, _, curve, metrics = trained
    expected_mean_mse = float(((val - train.mean(0)) ** 2).mean())
    assert metrics["mean_frame_val_mse"] == pytest.approx(expected_mean_mse, rel=1e-6)
    assert metrics["val_mse"] < 0.1 * metrics["mean_frame_val_mse"]
    assert metrics["ratio"] == pytest.approx(metrics["val_mse"] / metrics["mean_frame_val_mse"])
    assert list(curve.columns) == ["epoch", "train_loss", "val_loss"]
    assert len(curve) == metrics["epochs_run"]
    assert curve["val_loss"].iloc[-1] < curve["val_loss"].iloc[0]


def test_best_epoch_is_restored(trained):
    _, val, model, curve, metrics = trained
    best = int(curve["val_loss"].idxmin())
    assert metrics["best_epoch"] == int(curve["epoch"][best])
    assert metrics["val_mse"] == pytest.approx(curve["val_loss"].min(), rel=1e-5)
    assert not model.training
    with torch.no_grad():
        x = torch.from_numpy(val)
        assert torch.mean((model(x) - x) ** 2).item() == pytest.approx(metrics["val_mse"], rel=1e-5)


def test_early_stopping_stops_before_the_epoch_budget():
    train, val = low_rank_frames(200, 0), low_rank_frames(50, 1)
    # lr so large that the validation loss stops improving almost at once
    _, curve, metrics = train_dae(train, val, DAEConfig(), epochs=200, batch_size=50, lr=0.5,
                                  patience=2, seed=0)
    assert metrics["epochs_run"] < 200
    assert metrics["epochs_run"] - 1 - metrics["best_epoch"] == 2


def test_training_is_deterministic_for_a_seed():
    train, val = low_rank_frames(300, 0), low_rank_frames(60, 1)
    runs = [train_dae(train, val, DAEConfig(), epochs=3, batch_size=32, patience=None, seed=s)
            for s in (5, 5, 6)]
    (a, curve_a, _), (b, curve_b, _), (c, _, _) = runs
    sa, sb, sc = a.state_dict(), b.state_dict(), c.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert curve_a.equals(curve_b)
    assert not torch.equal(sa["encoder.weight"], sc["encoder.weight"])


def test_released_code_recipe_runs():
    train, val = low_rank_frames(300, 0), low_rank_frames(60, 1)
    config = DAEConfig(activation="relu", noise="dropout", dropout=0.0)
    model, _, metrics = train_dae(train, val, config, epochs=5, batch_size=128, lr=5e-4,
                                  betas=(0.5, 0.999), grad_clip=5.0, patience=None, seed=0)
    assert metrics["ratio"] < 1.0
    assert torch.all(model.encode(torch.from_numpy(val)) >= 0)


def test_bad_inputs_are_rejected():
    good = low_rank_frames(20, 0)
    with pytest.raises(ValueError, match=r"shape \(N, 135\)"):
        train_dae(good[:, :100], good, DAEConfig(), epochs=1, batch_size=8, patience=None, seed=0)
    bad = good.copy()
    bad[7, 3] = np.nan
    with pytest.raises(ValueError, match="frame 7"):
        train_dae(good, bad, DAEConfig(), epochs=1, batch_size=8, patience=None, seed=0)


def test_save_load_round_trip(tmp_path, trained):
    _, val, model, _, _ = trained
    save_model(tmp_path / "dae.pt", model, model.config)
    loaded = load_model(tmp_path / "dae.pt", DAE, DAEConfig).eval()
    assert loaded.config == model.config
    assert torch.equal(loaded.data_std, model.data_std)
    x = torch.from_numpy(val)
    assert torch.equal(loaded(x), model(x))
    assert torch.equal(loaded.encode(x), model.encode(x))
