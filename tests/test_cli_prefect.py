"""`g2v run` through Prefect: one line per stage, kills leave nothing half-done, concurrent runs share work."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import torch

from conftest import ROOT, TINY, g2v
from g2v.engine.session import open_plan

UNTIL = ["--until", "dae"]


def _lines(stdout: str) -> dict[str, str]:
    """stage -> "ran" | "cached" from the one-line-per-stage output."""
    out = {}
    for line in stdout.splitlines():
        parts = line.split()
        if len(parts) >= 3 and parts[1] in ("ran", "cached"):
            out[parts[0]] = parts[1]
    return out


def _same_artifact(a: Path, b: Path) -> None:
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file() and p.name != "manifest.json")
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file() and p.name != "manifest.json")
    for f in files:
        if f.suffix == ".parquet":
            pd.testing.assert_frame_equal(pd.read_parquet(a / f), pd.read_parquet(b / f))
        elif f.suffix == ".pt":
            sa, sb = torch.load(a / f, weights_only=True), torch.load(b / f, weights_only=True)
            assert sa["config"] == sb["config"]
            for k in sa["state_dict"]:
                assert torch.equal(sa["state_dict"][k], sb["state_dict"][k]), k
        else:
            assert (a / f).read_bytes() == (b / f).read_bytes(), f


def test_run_prints_a_line_per_stage_and_skips_prefect_when_cached(prefect_env, tmp_path):
    store = str(tmp_path / "artifacts")
    r = g2v("run", "full-pipeline", "--params", str(TINY), "--store", store, *UNTIL, env=prefect_env)
    assert r.returncode == 0, r.stderr
    assert _lines(r.stdout) == {"ingest": "ran", "preprocess": "ran", "dae": "ran"}
    r = g2v("run", "full-pipeline", "--params", str(TINY), "--store", store, *UNTIL, env=prefect_env)
    assert r.returncode == 0 and "Prefect not started" in r.stdout
    assert _lines(r.stdout) == {"ingest": "cached", "preprocess": "cached", "dae": "cached"}
    r = g2v("run", "full-pipeline", "--params", str(TINY), "--store", store, *UNTIL, "--force", "dae",
            env=prefect_env)
    assert r.returncode == 0 and _lines(r.stdout)["dae"] == "ran"


def test_bad_params_and_failed_stage_exit_nonzero_with_one_line(prefect_env, tmp_path, shared_data):
    r = g2v("run", "full-pipeline", "--set", "dae.epochs=many", "--store", str(tmp_path / "a"), env=prefect_env)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0
    assert "dae.epochs: 'many' (--set): a string, not an integer" in r.stderr
    corpus = tmp_path / "corpus" / "Motion"
    corpus.mkdir(parents=True)
    (corpus / "broken.bvh").write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n")
    r = g2v("run", "full-pipeline", "--params", str(TINY), "--set", f"data.corpus={corpus.parent}",
            "--set", "data.test=0", "--set", "data.val=0", "--store", str(tmp_path / "a"), *UNTIL,
            env=prefect_env)
    assert r.returncode == 1, r.stdout + r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("g2v: error:") and "stage ingest failed" in last and "broken.bvh" in last
    assert not [p for p in (tmp_path / "a" / "ingest").iterdir() if not p.name.startswith(".")]


def test_sigkill_mid_stage_leaves_no_artifact_and_the_rerun_matches(prefect_env, tmp_path):
    slow = ["--set", "dae.epochs=40", "--set", "dae.patience=40", "--set", "dae.batch_size=32"]
    killed, clean = tmp_path / "killed", tmp_path / "clean"
    args = [sys.executable, "-m", "g2v.cli", "run", "full-pipeline", "--params", str(TINY), *slow, *UNTIL]
    proc = subprocess.Popen(args + ["--store", str(killed)], cwd=ROOT, env=prefect_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.time() + 240
    while not list((killed / "dae").glob(".tmp-*")):
        assert proc.poll() is None, proc.communicate()
        assert time.time() < deadline, "dae never started"
        time.sleep(0.05)
    time.sleep(1.0)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    plan = open_plan(TINY, slow[1::2], killed, until="dae")
    assert not plan.store.path("dae", plan.key("dae")).exists()
    assert plan.store.is_complete("preprocess", plan.key("preprocess"))
    r = g2v("run", "full-pipeline", "--params", str(TINY), *slow, *UNTIL, "--store", str(killed), env=prefect_env)
    assert r.returncode == 0, r.stderr
    assert _lines(r.stdout) == {"ingest": "cached", "preprocess": "cached", "dae": "ran"}
    assert not list((killed / "dae").glob(".tmp-*"))
    r = g2v("run", "full-pipeline", "--params", str(TINY), *slow, *UNTIL, "--store", str(clean), env=prefect_env)
    assert r.returncode == 0, r.stderr
    for stage in ("ingest", "preprocess", "dae"):
        _same_artifact(plan.store.path(stage, plan.key(stage)), clean / stage / plan.key(stage)[:16])


def test_two_concurrent_runs_on_one_store_both_succeed_and_share_work(prefect_env, tmp_path):
    store = str(tmp_path / "artifacts")
    args = [sys.executable, "-m", "g2v.cli", "run", "full-pipeline", "--params", str(TINY), "--store", store, *UNTIL]
    procs = [subprocess.Popen(args, cwd=ROOT, env=prefect_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    lines = [_lines(o[0]) for o in outs]
    for stage in ("ingest", "preprocess", "dae"):
        assert sorted(l[stage] for l in lines) == ["cached", "ran"], lines
