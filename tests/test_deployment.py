"""The README's deployment, for real: `prefect server start` on 127.0.0.1, a process work pool, `prefect deploy`
of prefect.yaml, a worker, and `prefect deployment run full-pipeline/full-pipeline` to completion on tiny
params (slow: a server, a worker and a flow run in subprocesses)."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT, TINY, _free_port, stop_processes, wait_for_health
from g2v.engine.session import open_plan

pytestmark = pytest.mark.slow
PREFECT = str(Path(sys.executable).with_name("prefect"))


def _prefect(*args, env, timeout=300, check=True):
    r = subprocess.run([PREFECT, "--no-prompt", *args], env=env, cwd=ROOT, capture_output=True, text=True,
                       timeout=timeout)
    if check:
        assert r.returncode == 0, f"prefect {' '.join(args)}:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


def test_deployment_runs_the_pipeline(tmp_path):
    home = tmp_path / "prefect-home"
    home.mkdir()
    port = _free_port()
    api = f"http://127.0.0.1:{port}/api"
    env = dict(os.environ, PREFECT_HOME=str(home), PREFECT_API_URL=api, PREFECT_SERVER_ANALYTICS_ENABLED="false",
               DO_NOT_TRACK="1", PREFECT_SERVER_API_HOST="127.0.0.1", PREFECT_SERVER_API_PORT=str(port),
               OMP_NUM_THREADS="1")
    procs = []
    try:
        procs.append(subprocess.Popen([PREFECT, "server", "start", "--host", "127.0.0.1", "--port", str(port)],
                                      env=env, cwd=ROOT, stdout=open(home / "server.log", "w"),
                                      stderr=subprocess.STDOUT))
        assert wait_for_health(api + "/health", 180, poll=1), (home / "server.log").read_text()[-3000:]
        _prefect("work-pool", "create", "local", "--type", "process", env=env)
        _prefect("deploy", "--name", "full-pipeline", env=env)
        procs.append(subprocess.Popen([PREFECT, "worker", "start", "--pool", "local"], env=env, cwd=ROOT,
                                      stdout=open(home / "worker.log", "w"), stderr=subprocess.STDOUT))
        store = tmp_path / "artifacts"
        r = _prefect("deployment", "run", "full-pipeline/full-pipeline", "-p", f"params_file={TINY}",
                     "-p", f"store={store}", "--watch", "--watch-timeout", "900", env=env, timeout=960,
                     check=False)
        logs = (home / "worker.log").read_text()[-4000:]
        assert r.returncode == 0, f"{r.stdout[-3000:]}\n{r.stderr[-3000:]}\nworker:\n{logs}"
        assert "Completed" in r.stdout, r.stdout[-3000:]
        plan = open_plan(TINY, [], store)
        for name in plan.order:
            assert plan.store.is_complete(name, plan.key(name)), name
    finally:
        stop_processes(procs, 30)
