"""Tests for g2v.train.common: seeding, devices, minibatches, early stopping, progress, model files."""
from __future__ import annotations

import random
from dataclasses import dataclass

import numpy as np
import pytest
import torch
from torch import nn

from g2v.models.batches import iterate_minibatches
from g2v.models.checkpoint import load_model, save_model, state_dict_to_cpu
from g2v.train.common import EarlyStopping, progress, resolve_device, seed_everything


@dataclass
class TinyConfig:
    n_in: int = 3
    n_out: int = 2
    scale: float = 1.0


class Tiny(nn.Module):
    def __init__(self, config: TinyConfig):
        super().__init__()
        self.lin = nn.Linear(config.n_in, config.n_out)
        self.register_buffer("offset", torch.zeros(config.n_out))
        self.scale = config.scale

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.scale * self.lin(x) + self.offset


def test_seed_everything_repeats_python_numpy_and_torch():
    def draw():
        return random.random(), float(np.random.rand()), float(torch.rand(()))

    seed_everything(7)
    first = draw()
    seed_everything(7)
    assert draw() == first
    seed_everything(8)
    assert draw() != first


def test_seed_everything_gives_equal_initial_weights():
    seed_everything(3)
    a = Tiny(TinyConfig()).state_dict()
    seed_everything(3)
    b = Tiny(TinyConfig()).state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_resolve_device():
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device(" CPU ") == torch.device("cpu")
    auto = resolve_device("auto")
    assert auto.type == ("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(ValueError, match="unknown device"):
        resolve_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="CUDA is not available"):
            resolve_device("cuda")


def test_iterate_minibatches_covers_everything_once():
    batches = list(iterate_minibatches(10, 4, shuffle=False))
    assert [len(b) for b in batches] == [4, 4, 2]
    assert torch.equal(torch.cat(batches), torch.arange(10))
    assert all(b.dtype == torch.int64 for b in batches)

    shuffled = torch.cat(list(iterate_minibatches(10, 3, True, torch.Generator().manual_seed(0))))
    assert sorted(shuffled.tolist()) == list(range(10))
    assert not torch.equal(shuffled, torch.arange(10))
    again = torch.cat(list(iterate_minibatches(10, 3, True, torch.Generator().manual_seed(0))))
    assert torch.equal(shuffled, again)


def test_iterate_minibatches_edge_cases():
    assert list(iterate_minibatches(0, 4, shuffle=True)) == []
    with pytest.raises(ValueError):
        list(iterate_minibatches(5, 0, shuffle=False))


def test_early_stopping_counts_patience_and_keeps_a_copy_of_the_best():
    model = Tiny(TinyConfig())
    stopper = EarlyStopping(patience=2)
    decisions = []
    for epoch, loss in enumerate([3.0, 2.0, 2.5, 2.4, 1.0]):
        with torch.no_grad():
            model.lin.weight.fill_(float(epoch))
        decisions.append(stopper.step(loss, model, epoch))
        if decisions[-1]:
            break
    assert decisions == [False, False, False, True]
    assert stopper.best_epoch == 1 and stopper.best_loss == 2.0
    # the kept state is a copy: later changes to the model did not leak into it
    assert torch.all(stopper.best_state["lin.weight"] == 1.0)
    stopper.restore(model)
    assert torch.all(model.lin.weight == 1.0)


def test_early_stopping_min_delta_and_no_patience():
    model = Tiny(TinyConfig())
    stopper = EarlyStopping(patience=1, min_delta=0.5)
    assert not stopper.step(1.0, model, 0)
    assert stopper.step(0.8, model, 1)  # better, but by less than min_delta
    assert stopper.best_epoch == 0
    never = EarlyStopping(patience=None)
    assert not any(never.step(1.0, model, e) for e in range(20))
    with pytest.raises(ValueError):
        EarlyStopping(patience=0)


def test_progress_wraps_only_when_enabled(capsys):
    items = [1, 2, 3]
    assert progress(items, "x", enabled=False) is items
    assert list(progress(items, "counting", enabled=True, total=3)) == items
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "counting" in captured.err


def test_state_dict_to_cpu_is_a_detached_copy():
    model = Tiny(TinyConfig())
    copy = state_dict_to_cpu(model)
    with torch.no_grad():
        model.lin.weight.add_(1.0)
    assert not torch.equal(copy["lin.weight"], model.lin.weight)
    assert not copy["lin.weight"].requires_grad


def test_save_load_round_trip(tmp_path):
    config = TinyConfig(n_in=4, n_out=3, scale=2.5)
    model = Tiny(config)
    with torch.no_grad():
        model.offset.fill_(0.25)
    path = tmp_path / "sub" / "tiny.pt"
    save_model(path, model, config)
    payload = torch.load(path, weights_only=True)  # plain tensors and builtins only
    assert payload["config"] == {"n_in": 4, "n_out": 3, "scale": 2.5}
    loaded = load_model(path, Tiny, TinyConfig)
    assert not loaded.training
    x = torch.randn(5, 4)
    assert torch.equal(loaded(x), model(x))
    assert not (tmp_path / "sub" / "tiny.pt.tmp").exists()


def test_save_load_rejects_bad_inputs(tmp_path):
    model = Tiny(TinyConfig())
    with pytest.raises(TypeError):
        save_model(tmp_path / "m.pt", model, {"n_in": 3})
    torch.save({"config": {"n_in": 3, "bogus": 1}, "state_dict": {}}, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="bogus"):
        load_model(tmp_path / "bad.pt", Tiny, TinyConfig)
    torch.save({"weights": 1}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a saved model"):
        load_model(tmp_path / "other.pt", Tiny, TinyConfig)
