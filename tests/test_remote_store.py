"""The store on S3: moto's server on 127.0.0.1 (tests/conftest.py: s3_endpoint), reached through s3fs over HTTP.

One full tiny run goes to S3 (module fixture `s3_run`); the other tests use --until to stay fast.
"""
from __future__ import annotations

import http.client
import http.server
import json
import os
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from conftest import ROOT, TINY, g2v
from g2v.engine.objects import BackendError
from g2v.engine.plan import status
from g2v.engine.remote import RemoteStore
from g2v.engine.runner import run_stages
from g2v.engine.session import open_plan


def _env(cache: Path, **extra) -> dict:
    return {**os.environ, "G2V_CACHE": str(cache), "OMP_NUM_THREADS": "1", **extra}


@pytest.fixture(scope="module")
def s3_run(s3_endpoint, built_store, tmp_path_factory):
    """The whole tiny pipeline run once with the store on S3, with its own local mirror."""
    import s3fs
    s3fs.S3FileSystem().mkdir("g2v-full-run")
    url = "s3://g2v-full-run/team/artifacts"
    cache = tmp_path_factory.mktemp("mirror")
    os.environ["G2V_CACHE"] = str(cache)
    try:
        results = run_stages(open_plan(TINY, [], url))
    finally:
        del os.environ["G2V_CACHE"]
    return url, cache, results


def test_a_full_run_on_s3_has_the_local_keys_and_reruns_fully_cached(s3_run, built_store, monkeypatch):
    url, cache, results = s3_run
    local = open_plan(TINY, [], built_store)
    assert {r.stage: r.key for r in results} == {n: local.key(n) for n in local.order}
    assert all(r.status == "ran" for r in results)
    monkeypatch.setenv("G2V_CACHE", str(cache))
    again = run_stages(open_plan(TINY, [], url))
    assert [r.status for r in again] == ["cached"] * len(again)
    # A machine that never saw the store (an empty mirror) finds it up to date too.
    r = g2v("status", "--json", "--params", str(TINY), "--store", url, env=_env(cache.parent / "fresh"))
    assert r.returncode == 0, r.stderr
    assert all(s["up_to_date"] for s in json.loads(r.stdout)["stages"])


def test_the_commands_work_on_the_remote_store(s3_run, tmp_path):
    url, cache, _ = s3_run
    env = _env(tmp_path / "mirror")
    base = ["--params", str(TINY), "--store", url]
    r = g2v("artifacts", *base, env=env)
    assert r.returncode == 0 and "evaluate" in r.stdout and "current" in r.stdout, r.stderr
    r = g2v("show", "chunk", *base, env=env)
    assert r.returncode == 0 and "chunks.parquet" in r.stdout and "schema:" in r.stdout, r.stderr
    r = g2v("report", *base, env=env)
    assert r.returncode == 0 and r.stdout.strip(), r.stderr
    out = tmp_path / "out.bvh"
    r = g2v("generate", "--text", "show me the way over there", "--out", str(out), *base, env=env)
    assert r.returncode == 0 and out.read_text().startswith("HIERARCHY"), r.stderr
    r = g2v("gc", *base, env=env)
    assert r.returncode == 0 and "nothing to remove" in r.stdout, r.stdout + r.stderr
    r = g2v("verify", "--store", url, env=env)
    assert r.returncode == 0 and "all intact" in r.stdout, r.stdout + r.stderr


def test_push_then_pull_into_an_empty_store_gives_a_fully_cached_run(built_store, bucket, tmp_path):
    url = f"{bucket}/shared"
    env = _env(tmp_path / "mirror")
    first = g2v("push", url, "--store", str(built_store), env=env)
    assert first.returncode == 0, first.stdout + first.stderr
    n = len(open_plan(TINY, [], built_store).order)
    assert f"{n} artifacts moved" in first.stdout
    second = g2v("push", url, "--store", str(built_store), env=env)
    assert "0 artifacts moved" in second.stdout and f"{n} already in" in second.stdout, second.stdout

    fresh = tmp_path / "pulled"
    pulled = g2v("pull", url, "--store", str(fresh), env=_env(tmp_path / "other-mirror"))
    assert pulled.returncode == 0 and f"{n} artifacts moved" in pulled.stdout, pulled.stdout + pulled.stderr
    again = g2v("pull", url, "--store", str(fresh), env=_env(tmp_path / "other-mirror"))
    assert "0 artifacts moved" in again.stdout
    results = run_stages(open_plan(TINY, [], fresh))
    assert [r.status for r in results] == ["cached"] * n


WORKER = textwrap.dedent("""
    import json, sys
    import torch; torch.set_num_threads(1)
    from g2v.engine.session import open_plan
    from g2v.engine.runner import run_stages
    results = run_stages(open_plan(sys.argv[1], [], sys.argv[2], until=sys.argv[3]))
    print(json.dumps({r.stage: r.status for r in results}))
""")


def test_two_processes_sharing_one_s3_store_compute_every_key_once(bucket, tmp_path):
    url = f"{bucket}/shared"
    procs = [subprocess.Popen([sys.executable, "-c", WORKER, str(TINY), url, "dae"], cwd=ROOT, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=_env(tmp_path / f"mirror{i}"))
             for i in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    assert all(p.returncode == 0 for p in procs), [e for _, e in outs]
    runs = [json.loads(o.strip().splitlines()[-1]) for o, _ in outs]
    for stage in runs[0]:
        assert sorted(r[stage] for r in runs) == ["cached", "ran"], (stage, runs)


KILLED = textwrap.dedent("""
    import os, sys
    from g2v.engine import objects
    create = objects.Objects.create
    def create_then_die(self, rel, data):
        if rel.endswith("manifest.json"):
            os._exit(9)   # the files are up, the manifest is not: as if the machine went away here
        return create(self, rel, data)
    objects.Objects.create = create_then_die
    from g2v.engine.session import open_plan
    from g2v.engine.runner import run_stages
    run_stages(open_plan(sys.argv[1], [], sys.argv[2], until="ingest"))
""")


def test_a_writer_killed_between_files_and_manifest_leaves_no_complete_artifact(bucket, tmp_path, monkeypatch):
    url = f"{bucket}/shared"
    p = subprocess.run([sys.executable, "-c", KILLED, str(TINY), url], cwd=ROOT, env=_env(tmp_path / "m1"),
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 9, p.stderr
    monkeypatch.setenv("G2V_CACHE", str(tmp_path / "m2"))
    plan = open_plan(TINY, [], url, until="ingest")
    key16 = plan.key("ingest")[:16]
    assert any(rel.startswith(f"ingest/{key16}/") for rel in plan.store.listing), "its files were uploaded"
    assert plan.store.check("ingest", plan.key("ingest")).state == "missing"
    assert status(plan)[0]["up_to_date"] is False
    [r] = run_stages(plan)
    assert r.status == "ran" and plan.store.is_complete("ingest", plan.key("ingest"))


DEAD_HOLDER = textwrap.dedent("""
    import os, sys
    from g2v.engine.session import open_plan
    plan = open_plan(sys.argv[1], [], sys.argv[2], until="ingest")
    plan.store.lock("ingest", plan.key("ingest")).__enter__()
    os._exit(0)   # died holding the lease: nobody releases it
""")


def test_the_lease_of_a_dead_holder_expires_and_the_key_is_computed(bucket, tmp_path, monkeypatch):
    url = f"{bucket}/shared"
    short = ["runtime.lease_seconds=3"]
    p = subprocess.run([sys.executable, "-c", DEAD_HOLDER, str(TINY), url], cwd=ROOT, env=_env(tmp_path / "m1"),
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    died = time.time()
    monkeypatch.setenv("G2V_CACHE", str(tmp_path / "m2"))
    plan = open_plan(TINY, short, url, until="ingest")
    assert plan.store.lease_seconds == 3
    [r] = run_stages(plan)
    assert r.status == "ran"
    assert time.time() - died >= 2.5, "the lease was taken before it expired"


class _StripConditional(http.server.BaseHTTPRequestHandler):
    """A proxy in front of the S3 endpoint that drops If-None-Match: a backend that ignores create-only."""
    upstream = ("127.0.0.1", 0)
    protocol_version = "HTTP/1.1"   # answers the client's Expect: 100-continue before the body is read

    def _forward(self):
        body = self.rfile.read(int(self.headers.get("Content-Length") or 0))
        headers = {k: v for k, v in self.headers.items() if k.lower() not in ("if-none-match", "expect")}
        conn = http.client.HTTPConnection(*self.upstream, timeout=30)
        conn.request(self.command, self.path, body=body, headers=headers)
        resp = conn.getresponse()
        data = resp.read()
        self.send_response(resp.status)
        for k, v in resp.getheaders():
            if k.lower() not in ("transfer-encoding", "connection", "content-length"):
                self.send_header(k, v)
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    do_GET = do_PUT = do_POST = do_HEAD = do_DELETE = _forward

    def log_message(self, *args):
        pass


def test_a_backend_that_ignores_create_only_writes_is_refused_at_start(bucket, s3_endpoint, tmp_path):
    host, port = s3_endpoint.removeprefix("http://").split(":")
    handler = type("Strip", (_StripConditional,), {"upstream": (host, int(port))})
    proxy = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=proxy.serve_forever, daemon=True).start()
    try:
        endpoint = f"http://127.0.0.1:{proxy.server_address[1]}"
        store = RemoteStore(f"{bucket}/s", storage_options={"endpoint_url": endpoint}, mirror=tmp_path / "m")
        with pytest.raises(BackendError, match="does not honour create-only writes"):
            store.ensure()
        # The same bucket straight at the endpoint, which honours them, is accepted.
        RemoteStore(f"{bucket}/s", mirror=tmp_path / "m2").ensure()
        # Through the command line: refused with one line, before any stage runs.
        r = g2v("run", "full-pipeline", "--params", str(TINY), "--until", "ingest", "--store", f"{bucket}/t",
                "--set", f"runtime.storage_options={{endpoint_url: '{endpoint}'}}", env=_env(tmp_path / "m3"))
        assert r.returncode == 2 and "does not honour create-only writes" in r.stderr, r.stdout + r.stderr
    finally:
        proxy.shutdown()
