"""runtime.executor: dask on a real cluster on 127.0.0.1: a scheduler and two worker processes started with
the `dask` command line. The keys and files equal an in-process run's, stages that do not depend on each other
overlap in time, and a worker killed mid-stage leaves no complete artifact and the rerun finishes."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import ROOT, TINY, _free_port, g2v, stop_processes
from g2v import pipeline
from g2v.engine.session import open_plan
from g2v.engine.store import read_manifest

pytestmark = pytest.mark.slow
DASK = str(Path(sys.executable).with_name("dask"))


def _workers(address: str) -> int:
    from distributed import Client
    with Client(address, timeout=10) as c:
        return len(c.scheduler_info(n_workers=-1)["workers"])


@pytest.fixture(scope="module")
def cluster(tmp_path_factory, prefect_env):
    """`dask scheduler` and two `dask worker --no-nanny` processes (a killed worker stays dead)."""
    logs = tmp_path_factory.mktemp("dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(prefect_env, OMP_NUM_THREADS="1")
    procs = [subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], env=env, cwd=ROOT,
                              stdout=open(logs / "scheduler.log", "w"), stderr=subprocess.STDOUT)]
    for i in range(2):
        procs.append(subprocess.Popen([DASK, "worker", address, "--nthreads", "1", "--no-nanny",
                                       "--no-dashboard", "--host", "127.0.0.1", "--name", f"w{i}"],
                                      env=env, cwd=ROOT, stdout=open(logs / f"worker{i}.log", "w"),
                                      stderr=subprocess.STDOUT))
    deadline = time.time() + 120
    while True:
        try:
            if _workers(address) == 2:
                break
        except OSError:
            pass
        if time.time() > deadline:
            raise RuntimeError("the Dask cluster did not start: " + (logs / "scheduler.log").read_text()[-2000:])
        time.sleep(1)
    yield {"address": address, "workers": procs[1:], "env": env}
    stop_processes(procs, 20)


def _dask_args(cluster) -> list[str]:
    return ["--set", "runtime.executor=dask", "--set", f"runtime.dask_address={cluster['address']}"]


def _independent(a: str, b: str) -> bool:
    return a not in pipeline.ancestors(b) and b not in pipeline.ancestors(a)


def test_cluster_run_equals_in_process_and_overlaps(cluster, built_store, tmp_path):
    from test_cli_prefect import _same_artifact
    store = tmp_path / "artifacts"
    r = g2v("run", "full-pipeline", "--params", str(TINY), "--store", str(store), *_dask_args(cluster),
            env=cluster["env"])
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    local = open_plan(TINY, [], built_store)
    here = open_plan(TINY, _dask_args(cluster)[1::2], store)
    assert {n: here.key(n) for n in here.order} == {n: local.key(n) for n in local.order}
    spans = {}
    for name in local.order:
        a, b = local.store.path(name, local.key(name)), here.store.path(name, here.key(name))
        assert here.store.is_complete(name, here.key(name)), name
        if name != "evaluate":  # its report holds timings
            _same_artifact(a, b)
        m = read_manifest(b)
        spans[name] = (m["started_unix"], m["finished_unix"])
    overlapping = [(a, b) for a in spans for b in spans if a < b and _independent(a, b)
                   and spans[a][0] < spans[b][1] and spans[b][0] < spans[a][1]]
    assert overlapping, spans


def test_a_killed_worker_leaves_no_artifact_and_the_rerun_finishes(cluster, tmp_path):
    # Long enough that the stage is still training a second after it was seen starting, even on an idle
    # machine (60 epochs finished within that second there).
    slow = ["--set", "dae.epochs=400", "--set", "dae.patience=400", "--set", "dae.batch_size=16"]
    store = tmp_path / "artifacts"
    args = [sys.executable, "-m", "g2v.cli", "run", "full-pipeline", "--params", str(TINY), *slow,
            "--until", "dae", "--store", str(store), *_dask_args(cluster)]
    run = subprocess.Popen(args, env=cluster["env"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           text=True)
    plan = open_plan(TINY, slow[1::2] + _dask_args(cluster)[1::2], store, until="dae")
    pids = {p.pid: p for p in cluster["workers"]}
    victim, deadline = None, time.time() + 300
    while victim is None and time.time() < deadline and run.poll() is None:
        for tmp in (store / "dae").glob(".tmp-*") if (store / "dae").is_dir() else []:
            pid = int(tmp.name.split("-")[2])
            if pid in pids:
                victim = pids[pid]
        time.sleep(0.2)
    assert victim is not None, "the dae stage never started on a worker"
    time.sleep(1.0)
    victim.send_signal(signal.SIGKILL)
    victim.wait(timeout=30)
    assert not plan.store.is_complete("dae", plan.key("dae"))
    assert read_manifest(plan.store.path("dae", plan.key("dae"))) is None
    try:
        out, _ = run.communicate(timeout=400)
    except subprocess.TimeoutExpired:
        run.kill()
        out, _ = run.communicate()
    if run.returncode != 0 or not plan.store.is_complete("dae", plan.key("dae")):
        r = g2v("run", "full-pipeline", "--params", str(TINY), *slow, "--until", "dae", "--store", str(store),
                *_dask_args(cluster), env=cluster["env"])
        assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert plan.store.is_complete("dae", plan.key("dae"))
    assert not list((store / "dae").glob(".tmp-*"))  # the killed worker's leftovers went with the rerun
