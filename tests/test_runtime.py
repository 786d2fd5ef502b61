"""runtime.threads and runtime.device: how a stage runs, never what it computes (not part of any key)."""
from __future__ import annotations

import json

import pytest
import torch

from g2v.engine.runner import run_stages
from g2v.engine.session import open_plan
from g2v.engine.threads import choose_threads, run_cores

from conftest import TINY

TRAINING = ("dae", "vqvae", "translator", "baseline_bt", "fgd_extractor")


@pytest.mark.parametrize("spec, slots, cores, idle, want", [
    ("auto", 1, 2, 2.0, 2),     # alone on an idle machine: every core
    ("auto", 1, 2, 0.9, 1),     # one busy process beside it: one thread (bench/train.py: 184 vs 75 chunks/s)
    ("auto", 2, 2, 2.0, 1),     # two stages at once (two Dask workers): a core each
    ("auto", 2, 16, 16.0, 8),
    ("auto", 3, 2, 2.0, 1),     # never fewer than one
    ("auto", 1, 8, None, 8),    # no /proc/stat: the share of the cores
    (3, 1, 2, 0.0, 3),          # a number is taken as it is
])
def test_choose_threads(spec, slots, cores, idle, want):
    n, rule = choose_threads(spec, slots, cores=cores, idle=idle)
    assert n == want and rule


def test_run_cores_is_the_affinity_at_most():
    import os
    assert 1 <= run_cores() <= len(os.sched_getaffinity(0))


def test_threads_are_set_and_recorded_but_not_keyed(store_copy):
    plan = open_plan(TINY, ["runtime.threads=2"], store_copy, until="dae")
    assert plan.key("dae") == open_plan(TINY, ["runtime.threads=auto"], store_copy, until="dae").key("dae")
    before = torch.get_num_threads()
    try:
        r = {x.stage: x for x in run_stages(plan, force=["dae"])}["dae"]
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
    runtime = json.loads((r.path / "manifest.json").read_text())["runtime"]
    assert runtime["threads"] == 2 and runtime["device"] == "cpu"


def test_every_training_stage_trains_on_runtime_device(store_copy, built_store, monkeypatch):
    """device auto reaches every training stage's loop; on a machine without CUDA it is the CPU, and the
    models are byte for byte those of device cpu (the built store)."""
    import g2v.train.bt
    import g2v.train.dae
    import g2v.train.fgd
    import g2v.train.translator
    import g2v.train.vqvae
    from g2v.train.common import resolve_device

    asked = []

    def recording(spec):
        asked.append(spec)
        return resolve_device(spec)

    for mod in (g2v.train.dae, g2v.train.vqvae, g2v.train.translator, g2v.train.bt, g2v.train.fgd):
        monkeypatch.setattr(mod, "resolve_device", recording)
    plan = open_plan(TINY, ["runtime.device=auto"], store_copy)
    assert plan.key("evaluate") == open_plan(TINY, [], built_store).key("evaluate")
    results = {r.stage: r for r in run_stages(plan, force=list(TRAINING))}
    assert asked == ["auto"] * len(TRAINING)
    for name in TRAINING:
        assert results[name].status == "ran"
        ours = json.loads((results[name].path / "manifest.json").read_text())
        theirs = json.loads((built_store / name / results[name].path.name / "manifest.json").read_text())
        assert ours["runtime"]["device"] == "auto"
        assert {f["path"]: f["sha256"] for f in ours["files"]} == {f["path"]: f["sha256"] for f in theirs["files"]}


def test_cuda_without_cuda_is_one_clear_error(store_copy):
    from g2v.errors import StageError
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    plan = open_plan(TINY, ["runtime.device=cuda"], store_copy, until="dae")
    with pytest.raises(StageError, match="CUDA is not available"):
        run_stages(plan, force=["dae"])
