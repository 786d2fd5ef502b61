"""Shared fixtures: tiny params, a store built once per session, and a Prefect server for CLI runs."""
from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "tests" / "tiny_params.yaml"
SHARED_DATA = ROOT.parent / "shared" / "data"

# Torch on 2 cores: one thread per test process keeps timings steady and avoids oversubscription.
os.environ.setdefault("OMP_NUM_THREADS", "1")


def pytest_collection_modifyitems(config, items):
    """Tests marked slow (a Dask cluster, a Prefect server and worker: minutes) run with G2V_SLOW=1 or
    `-m slow`; the default suite skips them."""
    marks = config.getoption("-m") or ""
    if os.environ.get("G2V_SLOW") == "1" or ("slow" in marks and "not slow" not in marks):
        return
    skip = pytest.mark.skip(reason="slow: run with G2V_SLOW=1 (or -m slow)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="session", autouse=True)
def one_torch_thread():
    """Tiny models on a shared 2-core machine: a second intra-op thread only adds contention."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def tiny_params() -> Path:
    return TINY


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data is not present")
    return SHARED_DATA


@pytest.fixture(scope="session")
def built_store(tmp_path_factory) -> Path:
    """The whole pipeline (every implemented stage) on the tiny demo corpus, run once without Prefect."""
    from g2v.engine.runner import run_stages
    from g2v.engine.session import open_plan

    store = tmp_path_factory.mktemp("store") / "artifacts"
    run_stages(open_plan(TINY, [], store))
    return store


@pytest.fixture
def store_copy(built_store, tmp_path) -> Path:
    """A private copy of the built store, for tests that change it."""
    dst = tmp_path / "artifacts"
    shutil.copytree(built_store, dst, symlinks=True, ignore=shutil.ignore_patterns(".prefect", ".locks"))
    return dst


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")
def prefect_env(tmp_path_factory):
    """A Prefect server on loopback for the whole session, so each `g2v run` subprocess skips the
    temporary server's 10-15 s start. Returns the environment for subprocesses."""
    home = tmp_path_factory.mktemp("prefect-home")
    port = _free_port()
    env = dict(os.environ, PREFECT_HOME=str(home), PREFECT_SERVER_ANALYTICS_ENABLED="false", DO_NOT_TRACK="1",
               PREFECT_LOGGING_LEVEL="ERROR", PREFECT_LOGGING_SERVER_LEVEL="CRITICAL",
               PREFECT_SERVER_API_HOST="127.0.0.1", PREFECT_SERVER_API_PORT=str(port))
    log = open(home / "server.log", "w")
    proc = subprocess.Popen([sys.executable, "-m", "prefect", "server", "start", "--host", "127.0.0.1",
                             "--port", str(port)], env=env, stdout=log, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}/api"
    if not wait_for_health(url + "/health", 120, proc):
        proc.kill()
        pytest.fail("Prefect server did not start: " + (home / "server.log").read_text()[-2000:])
    yield dict(env, PREFECT_API_URL=url)
    stop_processes([proc], 20)
    log.close()


def wait_for_health(url: str, seconds: float, proc: subprocess.Popen | None = None, poll: float = 0.5) -> bool:
    """Whether `url` answered 200 within `seconds` (False at once if `proc`, the server, has exited)."""
    deadline = time.time() + seconds
    while True:
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                if r.status == 200:
                    return True
        except OSError:
            pass
        if (proc is not None and proc.poll() is not None) or time.time() > deadline:
            return False
        time.sleep(poll)


def stop_processes(procs: list[subprocess.Popen], timeout: float) -> None:
    """Terminate the servers started for a test, the last started first; kill any that will not stop."""
    for p in reversed(procs):
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()


def g2v(*args: str, env=None, cwd=None, timeout=600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "g2v.cli", *args], env=env, cwd=cwd or ROOT,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="session")
def s3_endpoint(tmp_path_factory):
    """A real S3 endpoint on 127.0.0.1: moto in server mode, in its own process, reached over HTTP by s3fs
    (the client path a user's S3 or MinIO takes). The AWS_* variables point every g2v process at it."""
    pytest.importorskip("moto")
    pytest.importorskip("s3fs")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    log = open(tmp_path_factory.mktemp("moto") / "moto.log", "w")
    server = subprocess.Popen([sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(port)],
                              stdout=log, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    for _ in range(300):
        try:
            urllib.request.urlopen(url + "/moto-api/", timeout=1)
            break
        except OSError:
            time.sleep(0.1)
    env = {"AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing", "AWS_DEFAULT_REGION": "us-east-1",
           "AWS_ENDPOINT_URL": url}
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    yield url
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
    server.terminate()
    server.wait(10)


@pytest.fixture
def bucket(s3_endpoint, request) -> str:
    """A new, empty bucket for one test: s3://<bucket>."""
    import re
    import uuid

    import s3fs
    name = re.sub(r"[^a-z0-9-]", "-", request.node.name.lower())[:40].strip("-") + "-" + uuid.uuid4().hex[:6]
    s3fs.S3FileSystem().mkdir(name)
    return f"s3://{name}"
