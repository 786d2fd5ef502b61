"""The store on S3: moto's server on 127.0.0.1 (tests/conftest.py: s3_endpoint), reached over HTTP by the real
clients (botocore for listings, manifests and leases, s3fs for the files).

One full tiny run goes to S3 (module fixture `s3_run`); the other tests use --until to stay fast. The lease
rules themselves are tested on fsspec's in-memory filesystem, in milliseconds (no S3 needed).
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
from g2v.engine.store import Store


def _env(cache: Path, **extra) -> dict:
    return {**os.environ, "G2V_CACHE": str(cache), "OMP_NUM_THREADS": "1", **extra}


@pytest.fixture
def cli(capsys, monkeypatch):
    """`g2v ARGS` in this process (no interpreter start per command), with its own mirror: (status, output)."""
    from g2v.cli import main

    def run(*argv: str, mirror: Path) -> tuple[int, str]:
        monkeypatch.setenv("G2V_CACHE", str(mirror))
        capsys.readouterr()
        rc = main(list(argv))
        got = capsys.readouterr()
        return rc, got.out + got.err
    return run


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


def test_the_commands_work_on_the_remote_store(s3_run, tmp_path, cli):
    url, cache, _ = s3_run
    mirror = tmp_path / "mirror"   # a machine that never saw the store: everything comes from S3
    base = ["--params", str(TINY), "--store", url]
    rc, out = cli("artifacts", *base, mirror=mirror)
    assert rc == 0 and "evaluate" in out and "current" in out, out
    rc, out = cli("show", "chunk", *base, mirror=mirror)
    assert rc == 0 and "chunks.parquet" in out and "schema:" in out, out
    rc, out = cli("report", *base, mirror=mirror)
    assert rc == 0 and "report.md" in out, out
    bvh = tmp_path / "out.bvh"
    rc, out = cli("generate", "--text", "show me the way over there", "--out", str(bvh), *base, mirror=mirror)
    assert rc == 0 and bvh.read_text().startswith("HIERARCHY"), out
    rc, out = cli("gc", *base, mirror=mirror)
    assert rc == 0 and "nothing to remove" in out, out
    rc, out = cli("verify", "--store", url, mirror=mirror)
    assert rc == 0 and "all intact" in out, out


def test_push_then_pull_into_an_empty_store_gives_a_fully_cached_run(built_store, bucket, tmp_path, cli):
    url = f"{bucket}/shared"
    rc, out = cli("push", url, "--store", str(built_store), mirror=tmp_path / "mirror")
    assert rc == 0, out
    # Every stage's artifact and every clip unit (a pulled store then recomputes no clip either).
    n = len(list(Store(built_store).stored(units=True)))
    assert n > len(open_plan(TINY, [], built_store).order)
    assert f"{n} artifacts moved" in out
    rc, out = cli("push", url, "--store", str(built_store), mirror=tmp_path / "mirror")
    assert rc == 0 and "0 artifacts moved" in out and f"{n} already in" in out, out

    fresh = tmp_path / "pulled"
    rc, out = cli("pull", url, "--store", str(fresh), mirror=tmp_path / "other-mirror")
    assert rc == 0 and f"{n} artifacts moved" in out, out
    rc, out = cli("pull", url, "--store", str(fresh), mirror=tmp_path / "other-mirror")
    assert rc == 0 and "0 artifacts moved" in out, out
    results = run_stages(open_plan(TINY, [], fresh))
    assert [r.status for r in results] == ["cached"] * len(results)
    assert {s for s, _ in Store(fresh).stored(units=True)} >= {"ingest.clip", "preprocess.clip"}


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
    procs = [subprocess.Popen([sys.executable, "-c", WORKER, str(TINY), url, "preprocess"], cwd=ROOT, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=_env(tmp_path / f"mirror{i}"))
             for i in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    assert all(p.returncode == 0 for p in procs), [e for _, e in outs]
    runs = [json.loads(o.strip().splitlines()[-1]) for o, _ in outs]
    assert list(runs[0]) == ["ingest", "preprocess"]
    for stage in runs[0]:
        assert sorted(r[stage] for r in runs) == ["cached", "ran"], (stage, runs)
    # The clip units too: each committed once (one manifest each, no clip computed by both).
    store = RemoteStore(url, mirror=tmp_path / "look")
    computed = []
    for kind in ("ingest", "preprocess"):
        [(_, art)] = [(s, a) for s, a in store.stored() if s == kind]
        computed += store.manifest(kind, art.name)["clip_units"]["computed"]
    units = [a for s, a in store.stored(units=True) if s.endswith(".clip")]
    assert len(units) == len(computed) == 2 * 4


KILLED = textwrap.dedent("""
    import os, sys
    from g2v.engine import objects
    create = objects.S3Objects.create
    def create_then_die(self, rel, data):
        if rel.startswith("ingest/") and rel.endswith("/manifest.json"):
            os._exit(9)   # the files are up, the manifest is not: as if the machine went away here
        return create(self, rel, data)
    objects.S3Objects.create = create_then_die
    from g2v.engine.session import open_plan
    from g2v.engine.runner import run_stages
    # A short lease: the next writer takes the dead one's over once it has run out.
    run_stages(open_plan(sys.argv[1], ["runtime.lease_seconds=2"], sys.argv[2], until="ingest"))
""")


def test_a_store_made_by_another_process_after_the_marker_was_looked_for_is_taken_as_a_store(bucket, tmp_path):
    """Two machines starting on one new prefix: the second looked for the marker before the first wrote it, and
    lists the prefix after. It must find the store the first made, not refuse a prefix "it did not create"."""
    url = f"{bucket}/race"
    late = RemoteStore(url, mirror=tmp_path / "late")
    assert not late.is_marked()                       # looked for: not there yet
    first = RemoteStore(url, mirror=tmp_path / "first")
    first.ensure()                                    # the other machine: probe, marker
    first.objects.write("latest/dae", b"0123456789abcdef")
    late.check_own()
    late.ensure()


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
    # The clip units, each committed with its own manifest before the stage's, were whole: reused.
    assert json.loads((r.path / "manifest.json").read_text())["clip_units"]["computed"] == []


DEAD_HOLDER = textwrap.dedent("""
    import os, sys
    from g2v.engine.session import open_plan
    plan = open_plan(sys.argv[1], ["runtime.lease_seconds=3"], sys.argv[2], until="ingest")
    held = plan.store.lock("ingest", plan.key("ingest"))   # kept: a dropped one would be closed, and release
    held.__enter__()
    os._exit(0)   # died holding the lease: nobody releases it
""")


def test_the_lease_of_a_dead_holder_expires_and_the_key_is_computed(bucket, tmp_path, monkeypatch):
    url = f"{bucket}/shared"
    short = ["runtime.lease_seconds=3"]
    p = subprocess.run([sys.executable, "-c", DEAD_HOLDER, str(TINY), url], cwd=ROOT, env=_env(tmp_path / "m1"),
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    died = time.time()
    store = RemoteStore(url, mirror=tmp_path / "look")
    [gen] = [rel for rel in store.listing if rel.startswith(".locks/ingest-")]
    lease = json.loads(store.objects.read(gen))
    assert lease["released"] is False and lease["seconds"] == 3, lease   # the holder really died holding it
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


# --- what a command costs ----------------------------------------------------------------------------------------
LOOK = textwrap.dedent("""
    import json, sys
    from g2v.cli import main
    from g2v.engine import objects
    calls = []
    call = objects.S3Objects._call
    def counted(self, op, **kw):
        calls.append(op)
        return call(self, op, **kw)
    objects.S3Objects._call = counted
    for argv in json.loads(sys.argv[1]):
        assert main(argv) == 0, argv
    print(json.dumps({"calls": calls, "loaded": sorted(m for m in ("s3fs", "aiobotocore", "botocore", "fsspec")
                                                       if m in sys.modules)}))
""")


def _look(argvs: list[list[str]], env: dict) -> dict:
    r = subprocess.run([sys.executable, "-c", LOOK, json.dumps(argvs)], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_commands_on_a_local_store_import_no_object_store_client(built_store, tmp_path):
    base = ["--params", str(TINY), "--store", str(built_store)]
    got = _look([["status", *base], ["run", "full-pipeline", *base], ["artifacts", *base]], _env(tmp_path / "m"))
    assert got["loaded"] == [] and got["calls"] == []


def test_a_cached_run_and_status_on_s3_read_a_few_listings_and_write_nothing(s3_run, tmp_path):
    url, cache, _ = s3_run
    base = ["--params", str(TINY), "--store", url]
    env = _env(cache)
    _look([["status", *base]], env)   # the mirror has seen every manifest
    got = _look([["run", "full-pipeline", *base], ["status", *base]], env)
    n = len(open_plan(TINY, [], url).order)
    # Per command: the marker (one HEAD), then the planned artifacts' folders and latest/ in one round. No
    # claim, no lease, no download, no write; and s3fs (with aiobotocore) is not even imported.
    assert sorted(set(got["calls"])) == ["head_object", "list_objects_v2"], got["calls"]
    assert len(got["calls"]) == 2 * (1 + n + 1), got["calls"]
    assert "s3fs" not in got["loaded"] and "aiobotocore" not in got["loaded"]


def test_serve_on_s3_loads_the_last_run_and_writes_nothing_to_the_bucket(s3_run, tmp_path, monkeypatch):
    from g2v.serve.server import ServeOptions, load_service, open_read_only
    url, _, results = s3_run
    monkeypatch.setenv("G2V_CACHE", str(tmp_path / "serving-mirror"))
    before = RemoteStore(url, mirror=tmp_path / "a").listing
    service = load_service(ServeOptions(store=url, max_seconds=20.0))
    try:
        assert service.models["translator"] == next(r.key for r in results if r.stage == "translator")[:16]
    finally:
        service.close()
    assert RemoteStore(url, mirror=tmp_path / "b").listing == before
    store = open_read_only(url, {}, tmp_path / "scratch")
    assert store.is_complete("translator", next(r.key for r in results if r.stage == "translator"))
    with pytest.raises(PermissionError, match="read-only"):
        store.set_latest("translator", "0" * 64)


def test_an_experiment_on_s3_then_gc_removes_what_the_params_no_longer_reach(s3_run, tmp_path, cli):
    import pandas as pd
    url, cache, results = s3_run
    base = ["--params", str(TINY), "--store", url]
    root = tmp_path / "experiments"
    rc, out = cli("experiment", "seeds", "--grid", "baseline_random.seed=0,1", *base, "--root", str(root),
                  mirror=cache)
    assert rc == 0, out
    table = pd.read_parquet(root / "seeds" / "results.parquet")
    assert len(table) == 2 and table.filter(like="random").notna().all().all(), table
    rc, out = cli("experiment", "seeds", "--list", *base, "--root", str(root), mirror=cache)
    assert rc == 0 and "2 of 2 points done" in out, out
    # The seed-1 point's baseline_random and evaluate are outside the tiny params' DAG: gc lists them, and
    # removes them with --yes (manifest first), leaving the current run whole.
    keys = {r.stage: r.key[:16] for r in results}
    rc, out = cli("gc", *base, mirror=cache)
    assert rc == 0 and "baseline_random/" in out and "evaluate/" in out, out
    assert keys["evaluate"] not in out and keys["baseline_random"] not in out, out
    rc, out = cli("gc", "--yes", *base, mirror=cache)
    assert rc == 0, out
    left = RemoteStore(url, mirror=tmp_path / "look")
    assert {(s, a.name) for s, a in left.stored() if s in ("baseline_random", "evaluate")} == \
        {("baseline_random", keys["baseline_random"]), ("evaluate", keys["evaluate"])}
    rc, out = cli("status", "--json", *base, mirror=cache)
    assert rc == 0 and all(st["up_to_date"] for st in json.loads(out)["stages"]), out


# --- the lease rules, on fsspec's in-memory filesystem -------------------------------------------------------------
@pytest.fixture
def memory_objects(request):
    import uuid
    from g2v.engine.objects import Objects
    return Objects(f"memory://g2v-leases-{uuid.uuid4().hex[:8]}")


def _lease(seconds: float, released: bool = False, expires: float | None = None, renewals: int = 0) -> bytes:
    return json.dumps({"owner": "elsewhere:1:ab", "seconds": seconds, "renewals": renewals, "released": released,
                       "expires": time.time() + seconds if expires is None else expires}).encode()


def _take(objects, name: str, seconds: float = 5.0) -> float:
    """Seconds until lease_lock(name) is held (then released)."""
    from g2v.engine.lease import lease_lock
    t0 = time.monotonic()
    with lease_lock(objects, name, seconds, poll=0.05):
        return time.monotonic() - t0


def test_a_lease_is_timed_on_the_waiters_clock_not_by_the_expiry_its_holder_wrote(memory_objects):
    # A holder whose clock runs an hour behind wrote an expiry long past by ours: still its full 1.0 s.
    memory_objects.write(".locks/a/000000000000", _lease(1.0, expires=time.time() - 3600))
    assert 1.0 <= _take(memory_objects, "a") < 3.0
    # One whose clock runs an hour ahead: its lease runs out after its 1.0 s all the same.
    memory_objects.write(".locks/b/000000000003", _lease(1.0, expires=time.time() + 3600))
    assert 1.0 <= _take(memory_objects, "b") < 3.0
    # Released: taken at once, as the next generation.
    memory_objects.write(".locks/c/000000000007", _lease(60.0, released=True))
    assert _take(memory_objects, "c") < 0.5
    assert sorted(memory_objects.listing(".locks/c")) == [".locks/c/000000000008"]


def test_a_renewed_lease_is_not_taken_until_its_renewals_stop(memory_objects):
    gen = ".locks/k/000000000000"
    memory_objects.write(gen, _lease(0.6))
    stop = threading.Event()

    def renew():
        n = 0
        while not stop.wait(0.2):
            n += 1
            memory_objects.write(gen, _lease(0.6, renewals=n))

    renewer = threading.Thread(target=renew)
    renewer.start()
    threading.Timer(1.5, stop.set).start()
    try:
        waited = _take(memory_objects, "k")
    finally:
        stop.set()
        renewer.join()
    assert waited >= 1.5 + 0.6 - 0.25   # renewed until 1.5 s (the last write up to 0.2 s before), then 0.6 s


def test_a_taker_that_looked_at_a_stale_listing_backs_off(memory_objects, monkeypatch):
    """It saw generation 0 released, but others went on to 5 meanwhile (and cleaned 1..4 up): its create of 1
    succeeds, and it must notice that 5 is the highest and live, and wait for it."""
    from g2v.engine import lease
    memory_objects.write(".locks/s/000000000005", _lease(0.8))
    real = memory_objects.listing
    stale = [{".locks/s/000000000000": real(".locks/s")[".locks/s/000000000005"]}]
    monkeypatch.setattr(memory_objects, "listing", lambda prefix="": stale.pop() if stale else real(prefix))
    monkeypatch.setattr(memory_objects, "read", lambda rel: _lease(60.0, released=True) if rel.endswith("0000")
                        else type(memory_objects).read(memory_objects, rel))
    t0 = time.monotonic()
    with lease.lease_lock(memory_objects, "s", 5.0, poll=0.05):
        waited = time.monotonic() - t0
        assert sorted(real(".locks/s")) == [".locks/s/000000000006"]
    assert waited >= 0.8


def test_the_store_and_the_clip_units_agree_on_the_unit_kinds():
    from g2v.engine.store import UNIT_KINDS
    from g2v.perclip import UNIT_KINDS as PERCLIP_KINDS
    assert UNIT_KINDS == PERCLIP_KINDS
