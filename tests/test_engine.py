"""The stage contract: keys, partial reruns, the store's completeness rules, params validation."""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from g2v import params as P
from g2v import pipeline
from g2v.engine import codehash
from g2v.engine.plan import build_plan, status
from g2v.engine.runner import run_stages
from g2v.engine.session import open_plan
from g2v.engine.store import Store
from g2v.errors import ParamError
from g2v.pipeline import descendants

from conftest import TINY

# One harmless param per stage: changing it must rerun that stage and its descendants only.
STAGE_PARAM = {
    "ingest": "data.transcript_overrun=error",
    "preprocess": "preprocess.mirror_axis=z",
    "dae": "dae.seed=1",
    "encode": "encode.batch_size=1000",
    "vqvae": "vqvae.seed=1",
    "chunk": "chunk.min_words=3",
    "translator": "translator.seed=1",
    "generate": "generate.seed=1",
    "baseline_bt": "baseline_bt.seed=1",
    "baseline_random": "baseline_random.seed=1",
    "fgd_extractor": "fgd_extractor.seed=1",
    "evaluate": "evaluate.hist_bin_width=0.5",
}
STAGES = [s.name for s in pipeline.STAGES]


def _stale(plan) -> list[str]:
    return [r["stage"] for r in status(plan) if not r["up_to_date"]]


def _ran(results) -> list[str]:
    return [r.stage for r in results if r.status == "ran"]


# --- params --------------------------------------------------------------------------------------------------
def test_unknown_key_names_the_nearest_valid_one():
    with pytest.raises(ParamError, match=r"unknown param 'vqvae.codebok_size'.*'vqvae.codebook_size'"):
        P.load_params(None, ["vqvae.codebok_size=3"])


def test_set_checks_types():
    with pytest.raises(ParamError, match=r"vqvae.codebook_size: 'big' \(--set\): a string, not an integer"):
        P.load_params(None, ["vqvae.codebook_size=big"])
    with pytest.raises(ParamError, match=r"dae.enabled: 3 \(--set\): an integer, not a boolean"):
        P.load_params(None, ["dae.enabled=3"])
    p = P.load_params(None, ["dae.lr=1", "vqvae.codebook_size=256", "data.test=[a, b]"])
    assert p["dae"]["lr"] == 1.0 and isinstance(p["dae"]["lr"], float)
    assert p["vqvae"]["codebook_size"] == 256 and p["data"]["test"] == ["a", "b"]


def test_params_file_unknown_section(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("vqvea:\n  codebook_size: 3\n")
    with pytest.raises(ParamError, match=r"unknown param 'vqvea'.*'vqvae'"):
        P.load_params(f)


def test_every_stage_section_exists():
    defaults = P.load_defaults()
    for s in pipeline.STAGES:
        for d in s.params:
            P.get(defaults, d)


# --- code hashing --------------------------------------------------------------------------------------------
def test_code_closure_follows_imports_transitively():
    files = {p.relative_to(codehash.ROOT).as_posix() for p in codehash.closure("g2v.stages.dae")}
    assert "g2v/stages/dae.py" in files and "g2v/models/dae.py" in files
    assert "g2v/train/common.py" in files            # imported by g2v/train/dae.py, not by the stage
    assert not any(f.startswith("g2v/metrics/") for f in files)
    assert "g2v/cli.py" not in files


def test_editing_a_helper_changes_exactly_the_keys_of_stages_that_import_it(tmp_path, monkeypatch):
    copy = tmp_path / "project"
    shutil.copytree(codehash.ROOT / "g2v", copy / "g2v", ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(codehash, "ROOT", copy)
    codehash.module_file.cache_clear()  # it memoises paths under ROOT
    try:
        params = P.load_params(TINY)
        store = Store(tmp_path / "store")
        before = build_plan(params, store)
        helper = copy / "g2v" / "train" / "common.py"
        helper.write_text(helper.read_text() + "\n# an edit\n")
        after = build_plan(params, store)
    finally:
        monkeypatch.undo()
        codehash.module_file.cache_clear()
    changed = {n for n in before.stages if before.key(n) != after.key(n)}
    users = {n for n in before.stages if "g2v/train/common.py" in before.stages[n].code_files}
    assert changed == users | ({d for u in users for d in descendants(u)} & set(before.stages))
    assert "ingest" not in changed and "dae" in changed


def test_a_mistyped_stage_module_fails_the_plan_naming_it(tmp_path, monkeypatch):
    from dataclasses import replace
    monkeypatch.setattr(pipeline, "STAGES", tuple(replace(s, module="g2v.stages.dea") if s.name == "dae" else s
                                                  for s in pipeline.STAGES))
    with pytest.raises(ValueError, match=r"stage dae: its module g2v\.stages\.dea .* does not exist"):
        build_plan(P.load_params(TINY), Store(tmp_path / "store"))


@pytest.mark.parametrize("edited", ["g2v/metrics/kinematic.py", "g2v/metrics/fgd.py", "g2v/report/plots.py"])
def test_editing_an_evaluation_only_module_reruns_evaluate_alone(edited, tmp_path, monkeypatch):
    """The jerk metric, FGD and the report are evaluation's: an edit to them must not retrain the translator
    (which reports BLEU-4 from g2v/metrics/bleu.py, a module that imports no other metric)."""
    copy = tmp_path / "project"
    shutil.copytree(codehash.ROOT / "g2v", copy / "g2v", ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(codehash, "ROOT", copy)
    codehash.module_file.cache_clear()
    try:
        params = P.load_params(TINY)
        store = Store(tmp_path / "store")
        before = build_plan(params, store)
        (copy / edited).write_text((copy / edited).read_text() + "\n# an edit\n")
        after = build_plan(params, store)
    finally:
        monkeypatch.undo()
        codehash.module_file.cache_clear()
    assert {n for n in before.stages if before.key(n) != after.key(n)} == {"evaluate"}


# --- the store -----------------------------------------------------------------------------------------------
def test_fresh_store_runs_everything_then_nothing(built_store):
    plan = open_plan(TINY, [], built_store)
    assert _stale(plan) == []
    results = run_stages(plan)
    assert _ran(results) == []
    for name in plan.order:
        link = plan.store.latest(name)
        assert link.resolve() == plan.store.path(name, plan.key(name))
        m = json.loads((link / "manifest.json").read_text())
        assert m["stage"] == name and m["key"] == plan.key(name)
        assert m["inputs"] == plan.stages[name].inputs and m["duration_s"] >= 0
        for f in m["files"]:
            assert (link / f["path"]).stat().st_size == f["size"]


@pytest.mark.parametrize("stage", [s for s in STAGES if s in STAGE_PARAM])
def test_param_change_reruns_the_stage_and_its_descendants_only(stage, store_copy):
    override = STAGE_PARAM[stage]
    dotted = override.split("=")[0]
    plan = open_plan(TINY, [override], store_copy)
    expected = [stage] + [d for d in descendants(stage) if d in plan.stages]
    rows = {r["stage"]: r for r in status(plan)}
    assert [n for n in plan.order if not rows[n]["up_to_date"]] == expected
    assert any(reason.startswith(f"param {dotted}:") for reason in rows[stage]["reasons"]), rows[stage]
    for d in expected[1:]:
        assert any(r.startswith("input ") for r in rows[d]["reasons"]), rows[d]
    assert _ran(run_stages(plan)) == expected
    assert _stale(open_plan(TINY, [override], store_copy)) == []


@pytest.mark.parametrize("stage", STAGES)
def test_deleting_an_artifact_reruns_that_stage(stage, store_copy):
    plan = open_plan(TINY, [], store_copy)
    shutil.rmtree(plan.store.path(stage, plan.key(stage)))
    assert _stale(plan) == [stage]
    assert _ran(run_stages(plan)) == [stage]


def test_truncated_file_makes_the_artifact_incomplete(store_copy):
    plan = open_plan(TINY, [], store_copy)
    art = plan.store.path("preprocess", plan.key("preprocess"))
    with open(art / "frames.parquet", "r+b") as f:
        f.truncate(100)
    row = next(r for r in status(plan) if r["stage"] == "preprocess")
    assert not row["up_to_date"] and "incomplete" in row["reasons"][0]
    assert _ran(run_stages(plan)) == ["preprocess"]


def test_failed_stage_leaves_no_artifact(store_copy, monkeypatch):
    import g2v.stages.dae as dae_stage

    def boom(ctx):
        (ctx.out / "half-written.bin").write_bytes(b"x" * 10)
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(dae_stage, "run", boom)
    plan = open_plan(TINY, ["dae.seed=7"], store_copy)
    with pytest.raises(Exception, match="stage dae failed: RuntimeError: disk on fire"):
        run_stages(plan)
    assert not plan.store.path("dae", plan.key("dae")).exists()
    assert not list((store_copy / "dae").glob(".tmp-*"))


def test_raw_file_touch_reruns_nothing_and_an_edit_reruns_everything(tmp_path):
    from g2v.demo.corpus import generate_demo_corpus

    corpus = tmp_path / "corpus"
    corpus.mkdir()
    generate_demo_corpus(corpus, n_clips=4, clip_seconds=12.0)
    store = tmp_path / "artifacts"
    overrides = [f"data.corpus={corpus}"]
    plan = open_plan(TINY, overrides, store, until="preprocess")
    run_stages(plan)
    transcript = sorted((corpus / "Transcripts").glob("*.json"))[0]
    os.utime(transcript, (1, 1))
    assert _stale(open_plan(TINY, overrides, store, until="preprocess")) == []
    text = transcript.read_text()
    i = text.index('"word": "') + len('"word": "')
    transcript.write_text(text[:i] + "Zz" + text[i:])
    plan = open_plan(TINY, overrides, store, until="preprocess")
    rows = {r["stage"]: r for r in status(plan)}
    assert [n for n in plan.order if not rows[n]["up_to_date"]] == ["ingest", "preprocess"]
    assert any("raw files changed (1)" in r for r in rows["ingest"]["reasons"])


def test_status_json_and_cli_without_prefect(store_copy):
    from conftest import g2v

    r = g2v("status", "--params", str(TINY), "--store", str(store_copy), "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert [s["stage"] for s in data["stages"]] == STAGES
    assert all(s["up_to_date"] and s["reasons"] == [] and len(s["key"]) == 64 for s in data["stages"])
    r = g2v("run", "full-pipeline", "--params", str(TINY), "--store", str(store_copy))
    assert r.returncode == 0, r.stderr
    states = [line.split()[1] for line in r.stdout.splitlines() if line.split()[0] in STAGES]
    assert "Prefect not started" in r.stdout and states == ["cached"] * len(STAGES)
    r = g2v("status", "--params", str(TINY), "--store", str(store_copy), "--set", "vqvae.codebok_size=3")
    assert r.returncode == 2 and "did you mean 'vqvae.codebook_size'" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_gc_removes_only_unreachable_artifacts(store_copy):
    plan = open_plan(TINY, ["evaluate.hist_bin_width=0.5"] if "evaluate" in STAGES else ["dae.seed=3"],
                     store_copy)
    run_stages(plan)
    from conftest import g2v
    r = g2v("gc", "--params", str(TINY), "--store", str(store_copy))
    assert r.returncode == 0 and "would remove" in r.stdout
    r = g2v("gc", "--params", str(TINY), "--store", str(store_copy), "--yes")
    assert r.returncode == 0
    assert _stale(open_plan(TINY, [], store_copy)) == []
    assert len(_stale(plan)) > 0
