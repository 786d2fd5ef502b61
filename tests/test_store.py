"""A store that knows its own: the marker, foreign folders refused, gc under the lock and around claims."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from g2v.engine.plan import status
from g2v.engine.runner import run_stages
from g2v.engine.session import open_plan
from g2v.engine.store import Store

from conftest import ROOT, TINY, g2v

MARKER = ".g2v-store"


def _photos(root: Path) -> Path:
    (root / "photos" / "2023").mkdir(parents=True)
    (root / "photos" / "2023" / "a.jpg").write_bytes(b"\xff\xd8 not really a jpeg")
    (root / "src" / "pkg").mkdir(parents=True)
    (root / "src" / "pkg" / "mod.py").write_text("x = 1\n")
    return root


def _tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.mark.parametrize("command", [["gc", "--yes"], ["gc"], ["status"], ["run", "full-pipeline"],
                                     ["artifacts"], ["verify"]])
def test_a_folder_g2v_did_not_create_is_refused_and_left_as_it_was(command, tmp_path):
    folder = _photos(tmp_path / "D")
    before = _tree(folder)
    r = g2v(*command, "--store", str(folder), *(["--params", str(TINY)] if command[0] != "verify" else []))
    assert r.returncode == 2, r.stdout + r.stderr
    assert "is not a g2v artifact store" in r.stderr and MARKER in r.stderr
    assert _tree(folder) == before  # no photo removed, no .cache or .locks created


def test_status_and_gc_on_a_new_folder_create_nothing(tmp_path):
    for folder in (tmp_path / "new", tmp_path / "empty"):
        if folder.name == "empty":
            folder.mkdir()
        for command in (["status"], ["gc", "--yes"]):
            r = g2v(*command, "--params", str(TINY), "--store", str(folder))
            assert r.returncode == 0, r.stderr
        assert (not folder.exists()) if folder.name == "new" else _tree(folder) == []


def test_a_new_store_gets_its_marker_and_an_older_store_is_adopted(built_store, tmp_path):
    from g2v.engine import store as store_module

    assert store_module.MARKER == MARKER and (built_store / MARKER).is_file()
    old = tmp_path / "old"
    for stage in ("ingest", "preprocess"):
        src = next((built_store / stage).iterdir())
        (old / stage).mkdir(parents=True)
        os.symlink(src, old / stage / src.name)  # only the layout matters here
    (old / "README.md").write_text("the store\n")
    store = Store(old)
    store.check_own()  # stage folders of artifacts only: a store from before the marker
    store.ensure()
    assert (old / MARKER).is_file()
    (old / "notes.txt").write_text("mine")
    (old / MARKER).unlink()
    with pytest.raises(Exception, match="is not a g2v artifact store"):
        Store(old).check_own()


def test_gc_has_no_until_and_keeps_what_the_full_dag_needs(store_copy):
    r = g2v("gc", "--until", "ingest", "--yes", "--params", str(TINY), "--store", str(store_copy))
    assert r.returncode == 2 and "unrecognized arguments: --until" in r.stderr
    r = g2v("gc", "--yes", "--params", str(TINY), "--store", str(store_copy))
    assert r.returncode == 0 and "nothing to remove" in r.stdout
    plan = open_plan(TINY, [], store_copy)
    assert all(row["up_to_date"] for row in status(plan))


def test_gc_leaves_alone_what_a_running_plan_claimed(store_copy):
    other = open_plan(TINY, ["baseline_random.seed=5"], store_copy, until="baseline_random")
    run_stages(other)
    art = other.store.path("baseline_random", other.key("baseline_random"))
    with other.store.claim(other.artifacts):
        r = g2v("gc", "--yes", "--params", str(TINY), "--store", str(store_copy))
        assert r.returncode == 0, r.stderr
        assert "kept 1 artifacts that a running" in r.stdout and art.is_dir()
    r = g2v("gc", "--yes", "--params", str(TINY), "--store", str(store_copy))
    assert f"removed baseline_random/{art.name}" in r.stdout and not art.exists()
    assert not list((store_copy / ".claims").iterdir())


def test_a_claim_of_a_killed_process_does_not_protect_anything(store_copy):
    other = open_plan(TINY, ["baseline_random.seed=6"], store_copy, until="baseline_random")
    run_stages(other)
    script = (f"import sys, time; sys.path.insert(0, {str(ROOT)!r})\n"
              f"from g2v.engine.store import Store\n"
              f"with Store({str(store_copy)!r}).claim([('baseline_random', {other.key('baseline_random')!r})]):\n"
              f"    print('claimed', flush=True); time.sleep(60)\n")
    child = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "claimed"
    child.kill()
    child.wait()
    r = g2v("gc", "--yes", "--params", str(TINY), "--store", str(store_copy))
    assert "removed baseline_random/" in r.stdout and not list((store_copy / ".claims").iterdir())


def test_gc_waits_for_the_store_lock(store_copy):
    other = open_plan(TINY, ["baseline_random.seed=7"], store_copy, until="baseline_random")
    run_stages(other)
    art = other.store.path("baseline_random", other.key("baseline_random"))
    with other.store.store_lock():
        gc = subprocess.Popen([sys.executable, "-m", "g2v.cli", "gc", "--yes", "--params", str(TINY),
                               "--store", str(store_copy)], cwd=ROOT, stdout=subprocess.PIPE, text=True)
        time.sleep(3)
        assert gc.poll() is None and art.is_dir()
    out, _ = gc.communicate(timeout=60)
    assert gc.returncode == 0 and "removed baseline_random/" in out and not art.exists()


def test_a_run_and_a_gc_with_other_params_at_the_same_time(store_copy, prefect_env):
    """The issue's reproduction: gc with the defaults while a run with another codebook trains."""
    sets = ["--set", "vqvae.codebook_size=8", "--until", "chunk"]
    run = subprocess.Popen([sys.executable, "-m", "g2v.cli", "run", "full-pipeline", "--params", str(TINY),
                            "--store", str(store_copy), *sets],
                           cwd=ROOT, env=prefect_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    collections = 0
    while run.poll() is None:
        r = g2v("gc", "--yes", "--params", str(TINY), "--store", str(store_copy), env=prefect_env)
        assert r.returncode == 0, r.stderr
        collections += 1
    out, err = run.communicate()
    assert run.returncode == 0, out + err
    ran = [line.split()[0] for line in out.splitlines() if line.split()[1:2] == ["ran"]]
    assert ran == ["vqvae", "chunk"] and collections >= 1, out


def test_status_piped_into_head_ends_quietly(store_copy):
    read, write = os.pipe()
    os.close(read)  # the reader is gone before the first line is written
    try:
        r = subprocess.run([sys.executable, "-m", "g2v.cli", "status", "--params", str(TINY), "--store",
                            str(store_copy)], cwd=ROOT, stdout=write, stderr=subprocess.PIPE, text=True)
    finally:
        os.close(write)
    assert r.returncode == 141 and r.stderr == "", r.stderr


def test_claims_are_json_lists_of_stage_and_key_prefix(tmp_path):
    store = Store(tmp_path / "s")
    with store.claim([("dae", "ab" * 32)]):
        (path,) = (store.root / ".claims").iterdir()
        assert json.loads(path.read_text()) == [["dae", "ab" * 8]]
        with store.store_lock():
            assert store.live_claims() == {("dae", "ab" * 8)}
    assert not path.exists() and (store.root / MARKER).is_file()


def test_two_threads_creating_one_store_both_succeed(tmp_path):
    root = tmp_path / "s"
    errors = []

    def make():
        try:
            with Store(root).claim([]):
                pass
        except Exception as e:  # noqa: BLE001 - the test reports whatever went wrong
            errors.append(e)

    threads = [threading.Thread(target=make) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == [] and (root / MARKER).is_file()
