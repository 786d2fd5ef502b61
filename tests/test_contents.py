"""Content hashes: damage that keeps a file's size is noticed, set aside, recomputed, and never read."""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest

from g2v.engine.plan import status
from g2v.engine.runner import execute, run_stages
from g2v.engine.session import open_plan
from g2v.errors import StageError

from conftest import TINY, g2v


def _flip(path: Path, offset: int | None = None, bit: int = 0) -> None:
    data = bytearray(path.read_bytes())
    i = len(data) // 2 if offset is None else offset
    data[i] ^= 1 << bit
    # In place, as a failing disk or a stray tool would: same size, and the mtime put back.
    st = path.stat()
    with open(path, "r+b") as f:
        f.write(data)
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))


def _rows(plan) -> dict[str, dict]:
    return {r["stage"]: r for r in status(plan)}


def _ran(results) -> list[str]:
    return [r.stage for r in results if r.status == "ran"]


def test_every_file_of_every_manifest_has_its_sha256(built_store):
    plan = open_plan(TINY, [], built_store)
    for name in plan.order:
        art = plan.store.path(name, plan.key(name))
        m = json.loads((art / "manifest.json").read_text())
        for f in m["files"]:
            assert f["sha256"] == hashlib.sha256((art / f["path"]).read_bytes()).hexdigest()


def test_flipped_bytes_mark_the_stage_stale_and_the_damaged_artifact_is_set_aside(store_copy):
    plan = open_plan(TINY, [], store_copy)
    art = plan.store.path("chunk", plan.key("chunk"))
    original = (art / "chunks.parquet").read_bytes()
    _flip(art / "chunks.parquet")
    rows = _rows(plan)
    assert [n for n, r in rows.items() if not r["up_to_date"]] == ["chunk"]
    assert rows["chunk"]["reasons"] == ["content changed: chunks.parquet"]
    r = g2v("show", "chunk", "--params", str(TINY), "--store", str(plan.store.root))
    assert r.returncode == 1 and "content changed: chunks.parquet" in r.stdout, r.stdout + r.stderr
    assert _ran(run_stages(plan)) == ["chunk"]
    # Recomputed from the same inputs: the same bytes as before the damage.
    assert (art / "chunks.parquet").read_bytes() == original
    (aside,) = plan.store.damaged()
    assert aside.name.startswith(f"chunk-{plan.key('chunk')[:16]}-")
    assert "content changed: chunks.parquet" in (aside / "DAMAGED.txt").read_text()
    assert (aside / "chunks.parquet").read_bytes() != original  # kept, not deleted
    assert all(r["up_to_date"] for r in status(plan))


def test_random_model_bytes_of_the_same_size_are_found_by_status_run_and_verify(store_copy):
    plan = open_plan(TINY, [], store_copy)
    model = plan.store.path("dae", plan.key("dae")) / "model.pt"
    model.write_bytes(os.urandom(model.stat().st_size))
    r = g2v("status", "--params", str(TINY), "--store", str(store_copy))
    assert "dae              stale" in r.stdout and "content changed: model.pt" in r.stdout, r.stdout
    r = g2v("verify", "--store", str(store_copy))
    assert r.returncode == 1 and f"dae/{plan.key('dae')[:16]}  content changed: model.pt" in r.stdout, r.stdout
    assert "1 damaged" in r.stdout
    r = g2v("verify", "--store", str(store_copy), "--stage", "chunk")
    assert r.returncode == 0 and "all intact" in r.stdout
    results = run_stages(plan)
    assert _ran(results) == ["dae"]
    r = g2v("verify", "--store", str(store_copy))
    assert r.returncode == 0 and "all intact" in r.stdout


def test_a_stage_never_reads_a_damaged_input(store_copy):
    plan = open_plan(TINY, ["translator.seed=2"], store_copy)
    windows = plan.store.path("chunk", plan.key("chunk")) / "windows.parquet"
    _flip(windows, bit=3)
    # Run alone, the retrain refuses the damaged input rather than train on it.
    with pytest.raises(StageError, match=r"input chunk \(\w{8}\): content changed: windows.parquet"):
        execute(plan, "translator")
    # In a run, chunk comes first: it is recomputed, and translator reads the intact file.
    results = run_stages(plan, report=None)
    assert _ran(results)[:2] == ["chunk", "translator"]
    m = json.loads((windows.parent / "manifest.json").read_text())
    digest = next(f["sha256"] for f in m["files"] if f["path"] == "windows.parquet")
    assert hashlib.sha256(windows.read_bytes()).hexdigest() == digest


def test_generate_refuses_models_behind_damaged_data(store_copy):
    from g2v.engine.lineage import resolve_models

    plan = open_plan(TINY, [], store_copy)
    skeletons = plan.store.path("ingest", plan.key("ingest")) / "skeletons.json"
    text = skeletons.read_text()
    i = next(k for k, c in enumerate(text) if c in "123456789")
    skeletons.write_text(text[:i] + ("2" if text[i] == "1" else "1") + text[i + 1:])
    with pytest.raises(FileNotFoundError, match=r"ingest artifact \w{8} .*content changed: skeletons.json"):
        resolve_models(plan.store)


def test_unchanged_files_are_not_read_again_and_a_touch_changes_nothing(store_copy, monkeypatch):
    from g2v.engine import contents

    plan = open_plan(TINY, [], store_copy)
    status(plan)  # the copy has new inodes: this check reads every file once and remembers them
    reads = []
    real = contents.file_digest
    monkeypatch.setattr(contents, "file_digest", lambda p: reads.append(p) or real(p))
    assert all(r["up_to_date"] for r in status(plan)) and reads == []
    target = plan.store.path("vqvae", plan.key("vqvae")) / "model.pt"
    os.utime(target, (1, 1))
    assert all(r["up_to_date"] for r in status(plan)) and reads == [target]


def test_an_unreadable_manifest_is_named_by_status_and_set_aside_by_run(store_copy):
    plan = open_plan(TINY, [], store_copy)
    manifest = plan.store.path("encode", plan.key("encode")) / "manifest.json"
    manifest.write_text('{"stage": "encode", "key": ')
    reasons = _rows(plan)["encode"]["reasons"]
    assert reasons[0].startswith(f"manifest unreadable: {manifest}: not valid JSON"), reasons
    assert _ran(run_stages(plan)) == ["encode"]
    assert len(plan.store.damaged()) == 1


def test_a_truncated_file_is_reported_with_its_sizes(store_copy):
    plan = open_plan(TINY, [], store_copy)
    frames = plan.store.path("preprocess", plan.key("preprocess")) / "frames.parquet"
    size = frames.stat().st_size
    with open(frames, "r+b") as f:
        f.truncate(100)
    (reason,) = _rows(plan)["preprocess"]["reasons"]
    assert reason == f"artifact incomplete (deleted or truncated files): frames.parquet is 100 bytes, " \
                     f"the manifest says {size}"
