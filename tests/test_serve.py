"""`g2v serve`: every endpoint on a real HTTP server (uvicorn on a free port of 127.0.0.1), every bad request,
the motion against `g2v generate`'s for the same words and seed, and the `g2v serve` command itself."""
from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from g2v.cli import main as g2v_main
from g2v.engine.plan import build_plan
from g2v.engine.store import Store
from g2v.engine.lineage import resolve_models
from g2v.motion.bvh import parse_bvh_text
from g2v.params import load_params
from g2v.serve.app import create_app
from g2v.serve.batching import Batcher
from g2v.serve.motion import MotionService
from g2v.serve.schemas import Motion
from g2v.serve.server import ServeOptions, load_service, names_a_run
from g2v.serve.tokens import TokenJob, n_windows
from g2v.models.translation import translate_clip

TINY = Path(__file__).resolve().parent / "tiny_params.yaml"
ROOT = Path(__file__).resolve().parents[1]
MAX_SECONDS = 20.0
TEXT = "so everything we built up there is mostly about the people yes and maybe myself"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ThreadServer:
    """uvicorn serving `app` from a thread, as `g2v serve` does from its main thread."""

    def __init__(self, app):
        import uvicorn
        self.port = _free_port()
        self.server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=self.port, log_level="warning",
                                                    lifespan="on"))
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def __enter__(self) -> str:
        self.thread.start()
        deadline = time.time() + 30
        while not self.server.started:
            if not self.thread.is_alive() or time.time() > deadline:
                raise RuntimeError("uvicorn did not start")
            time.sleep(0.02)
        return f"http://127.0.0.1:{self.port}"

    def __exit__(self, *exc) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=30)


@pytest.fixture(scope="module")
def service(built_store):
    s = MotionService.load(Store(built_store), None, load_params(TINY)["generate"], MAX_SECONDS)
    yield s
    s.close()


@pytest.fixture(scope="module")
def client(service):
    with ThreadServer(create_app(service, workers=2)) as url, httpx.Client(base_url=url, timeout=60) as c:
        yield c


def _generate_cli(store: Path, out: Path, *args: str) -> bytes:
    """`g2v generate` in this process (its models are the store's last run, as the service's)."""
    assert g2v_main(["generate", *args, "--out", str(out), "--store", str(store), "--params", str(TINY)]) == 0
    return out.read_bytes()


def _one_line_error(r: httpx.Response) -> str:
    body = r.json()
    assert set(body) == {"error"}, body
    assert body["error"] and "\n" not in body["error"], body
    return body["error"]


# --- the endpoints ----------------------------------------------------------------------------------------------

def test_health_names_the_models_of_the_last_run(client, built_store):
    r = client.get("/health")
    assert r.status_code == 200
    h = r.json()
    dirs = resolve_models(Store(built_store))
    assert h["status"] == "ok"
    assert h["models"] == {stage: path.name for stage, path in dirs.items()}
    assert h["fps"] > 0 and h["frames_per_token"] > 0
    assert h["max_seconds"] == MAX_SECONDS
    assert h["skeleton"]["channels"] > 0 and len(h["skeleton"]["rotated_joints"]) == 15
    assert h["defaults"]["strategy"] == "greedy"


def test_skeleton_is_the_hierarchy_of_every_answer(client):
    r = client.get("/skeleton")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/plain")
    assert r.text.startswith("HIERARCHY\n") and "MOTION" not in r.text
    bvh = client.post("/generate?format=bvh", json={"text": "hello there"}).text
    assert bvh.startswith(r.text) and bvh[len(r.text):].startswith("MOTION\n")


def test_docs_and_openapi(client):
    assert client.get("/docs").status_code == 200
    spec = client.get("/openapi.json").json()
    assert {"/generate", "/health", "/skeleton"} <= set(spec["paths"])
    assert set(spec["components"]["schemas"]["GenerateRequest"]["properties"]) == \
        {"text", "words", "strategy", "temperature", "seed"}


def test_json_answer_is_the_bvh_motion_as_quaternions(client, service):
    words = [{"word": "show", "start": 0.1, "end": 0.5}, {"word": "Everything!", "start": 0.6, "end": 1.3},
             {"word": "well-known", "start": 1.5, "end": 2.1}]
    m = client.post("/generate", json={"words": words}).json()
    Motion.model_validate(m)  # the schema /docs shows
    bvh = parse_bvh_text(client.post("/generate", json={"words": words}, headers={"accept": "text/plain"}).text)
    assert m["fps"] == service.gen.fps and m["frames"] == bvh.n_frames == round((2.1 + 0.5) * m["fps"])
    assert m["seconds"] == pytest.approx(m["frames"] / m["fps"])
    q = np.asarray(m["rotations"])                                        # (F, J, 4), w first
    assert q.shape == (m["frames"], len(m["joints"]), 4)
    assert np.allclose(np.linalg.norm(q, axis=-1), 1, atol=1e-5)
    R = Rotation.from_quat(q.reshape(-1, 4), scalar_first=True).as_matrix().reshape(q.shape[:2] + (3, 3))
    assert np.allclose(R, bvh.rotations(m["joints"]), atol=1e-5)
    assert (q[0, :, 0] >= 0).all() and (np.einsum("fjk,fjk->fj", q[1:], q[:-1]) >= 0).all()
    # Tokens tile the motion, one per chunk of frames; the words are what the translator read.
    n = service.gen.chunk_len
    assert len(m["tokens"]) == math.ceil(m["frames"] / n)
    assert m["tokens"][0]["start"] == 0 and m["tokens"][-1]["end"] == pytest.approx(m["seconds"])
    assert all(a["end"] == pytest.approx(b["start"]) for a, b in zip(m["tokens"], m["tokens"][1:]))
    assert [w["word"] for w in m["words"]] == ["show", "everything", "well", "known"]
    assert m["words"][2]["start"] == 1.5 and m["words"][3]["end"] == 2.1
    assert (m["strategy"], m["seed"]) == ("greedy", 0)


def test_bvh_equals_g2v_generate_for_text(client, built_store, tmp_path):
    want = _generate_cli(built_store, tmp_path / "cli.bvh", "--text", TEXT)
    assert client.post("/generate", json={"text": TEXT}, params={"format": "bvh"}).content == want
    r = client.post("/generate", json={"text": TEXT}, headers={"accept": "text/plain"})
    assert r.headers["content-type"].startswith("text/plain") and r.content == want


def test_bvh_equals_g2v_generate_for_timed_words_and_a_seed(client, built_store, tmp_path):
    words = [("So", 0.0, 0.3), ("everything", 0.4, 1.1), ("up", 1.9, 2.2), ("there,", 2.3, 2.8),
             ("yes", 4.0, 4.4)]
    (tmp_path / "words.tsv").write_text("".join(f"{s}\t{e}\t{w}\n" for w, s, e in words))
    body = {"words": [{"word": w, "start": s, "end": e} for w, s, e in words]}
    sampled = {"strategy": "sample", "temperature": 1.5, "seed": 11}
    want = _generate_cli(built_store, tmp_path / "cli.bvh", "--transcript", str(tmp_path / "words.tsv"),
                         *[a for k, v in sampled.items() for a in ("--set", f"generate.{k}={v}")])
    got = client.post("/generate?format=bvh", json={**body, **sampled}).content
    assert got == want
    # The seed is really used: sampling with others gives other motion.
    others = {client.post("/generate?format=bvh", json={**body, **sampled, "seed": s}).content
              for s in range(12, 16)}
    assert others - {want}


def test_answers_are_the_same_under_concurrent_requests(client):
    body = {"text": TEXT, "strategy": "sample", "seed": 3}
    alone = client.post("/generate", json=body).content
    with ThreadPoolExecutor(8) as pool:
        answers = list(pool.map(lambda _: client.post("/generate", json=body), range(16)))
    assert all(r.status_code == 200 and r.content == alone for r in answers)


def _random_jobs(rng: np.random.Generator, vocab_words: list[str], n: int) -> list[TokenJob]:
    jobs = []
    for _ in range(n):
        k = int(rng.integers(0, 30))
        starts = np.cumsum(rng.uniform(0.05, 0.9, k))
        ends = starts + rng.uniform(0.05, 0.7, k)
        seconds = (ends[-1] if k else 0.0) + 0.5 + rng.uniform(0, 4)   # some windows end up without words
        jobs.append(TokenJob([str(w) for w in rng.choice(vocab_words + ["zzyzx"], k)], starts.tolist(),
                             ends.tolist(), int(np.ceil(seconds)), strategy=str(rng.choice(["greedy", "sample"])),
                             temperature=float(rng.choice([0.3, 1.0, 2.5])), top_k=int(rng.choice([0, 5])),
                             seed=int(rng.integers(0, 2**32 - 1))))
    return jobs


def test_batched_decoding_gives_each_utterance_translate_clips_tokens(service):
    """Decoded together, each utterance gets the tokens it gets alone (translate_clip, as `g2v generate`), its
    sampling drawn from its own seed; the logits agree to float rounding (stacked rows may sum in another
    order), far below what could change a choice."""
    gen = service.gen
    first = gen.first_token if gen.translator.config.first_token == "given" else None
    vocab_words = list(gen.vocab.words[2:])
    jobs = _random_jobs(np.random.default_rng(0), vocab_words, 12)
    logits: list = []
    got = service.decoder.tokens(jobs, logits_out=logits)
    for job, tokens, lg in zip(jobs, got, logits):
        want = translate_clip(gen.translator, gen.vocab, job.words, job.starts, job.ends, job.n_chunks,
                              first_token=first, strategy=job.strategy, temperature=job.temperature,
                              top_k=job.top_k, seed=job.seed)
        assert tokens == want and len(tokens) == job.n_chunks
        alone: list = []
        assert service.decoder.tokens([TokenJob(job.words, job.starts, job.ends, job.n_chunks, job.strategy,
                                                job.temperature, job.top_k, job.seed)], logits_out=alone) == [want]
        assert lg.shape == alone[0].shape and torch.allclose(lg, alone[0], rtol=0, atol=1e-4)
    assert service.decoder.tokens([]) == []
    T = gen.translator.config.n_chunks
    assert [n_windows(n, T) for n in (0, 1, T, T + 1, 2 * T - 1, 2 * T)] == [0, 1, 1, 2, 2, 3]


def test_batcher_takes_every_waiting_request_and_isolates_a_failure():
    entered, release = threading.Event(), threading.Event()
    seen: list[list[int]] = []

    def run(jobs):
        seen.append(list(jobs))
        entered.set()
        release.wait(10)   # the first pass holds the thread while the others queue up
        if 13 in jobs and len(jobs) == 1:
            raise ValueError("13 fails")
        if 13 in jobs:
            raise ValueError("a batch with 13 fails")
        return [j * 2 for j in jobs]

    b = Batcher(run, max_batch=4)
    try:
        futures = [b.submit(1)]
        assert entered.wait(10)
        futures += [b.submit(j) for j in (2, 3, 13, 5, 6)]
        release.set()
        assert [f.result(10) for f in futures[:3]] == [2, 4, 6] and futures[4].result(10) == 10
        with pytest.raises(ValueError, match="^13 fails"):
            futures[3].result(10)
        assert futures[5].result(10) == 12
    finally:
        b.close()
    # 1 alone (the others arrived while it ran), then 2, 3, 13, 5 together, which failed and went one by one.
    assert seen[0] == [1] and seen[1] == [2, 3, 13, 5] and [2] in seen and [13] in seen
    assert sum(n * k for n, k in b.sizes.items()) == 6
    with pytest.raises(RuntimeError, match="closed"):
        b.submit(1)


def test_concurrent_requests_share_a_translator_pass(service):
    """With a batching window, requests sent together are decoded together, each as it would be alone."""
    app = create_app(service, workers=2, batch_window_s=0.05)
    body = {"text": TEXT, "strategy": "sample"}
    with ThreadServer(app) as url, httpx.Client(base_url=url, timeout=60) as c:
        alone = {seed: c.post("/generate", json={**body, "seed": seed}).content for seed in (5, 6)}
        with ThreadPoolExecutor(8) as pool:
            answers = list(pool.map(lambda i: httpx.post(url + "/generate", json={**body, "seed": 5 + i % 2},
                                                         timeout=60), range(16)))
    assert all(r.status_code == 200 for r in answers)
    assert all(r.content == alone[5 + i % 2] for i, r in enumerate(answers))
    assert max(app.state.batcher.sizes) > 1


# --- bad requests -----------------------------------------------------------------------------------------------

def _w(*triples):
    return [{"word": w, "start": s, "end": e} for w, s, e in triples]


BAD = [
    # (what, json body or raw bytes, headers, query, status, words in the one-line reason)
    ("empty text", {"text": ""}, {}, {}, 422, "no words"),
    ("text without letters", {"text": "... -- ?"}, {}, {}, 422, "no words"),
    ("empty word list", {"words": []}, {}, {}, 422, "no words"),
    ("words without letters", {"words": _w(("--", 0, 1), ("...", 1, 2))}, {}, {}, 422, "no words"),
    ("neither text nor words", {"seed": 1}, {}, {}, 422, "either 'text' or 'words'"),
    ("both text and words", {"text": "hi", "words": _w(("hi", 0, 1))}, {}, {}, 422, "not both"),
    ("start before the previous start", {"words": _w(("a", 1, 2), ("b", 0.5, 2))}, {}, {}, 422, "must increase"),
    ("end before start", {"words": _w(("a", 1, 0.5))}, {}, {}, 422, "before its start"),
    ("negative time", {"words": _w(("a", -1, 0.5))}, {}, {}, 422, "negative"),
    ("NaN time", b'{"words": [{"word": "a", "start": NaN, "end": 1}]}', {}, {}, 422, "words[0].start"),
    ("infinite time", b'{"words": [{"word": "a", "start": 0, "end": Infinity}]}', {}, {}, 422, "words[0].end"),
    ("time not a number", {"words": [{"word": "a", "start": "soon", "end": 1}]}, {}, {}, 422, "words[0].start"),
    ("word without end", {"words": [{"word": "a", "start": 0}]}, {}, {}, 422, "words[0].end"),
    ("words longer than the bound", {"words": _w(("a", 0, 1), ("b", 30, 31))}, {}, {}, 422, "at most 20 s"),
    ("text longer than the bound", {"text": "word " * 60}, {}, {}, 422, "at most 20 s"),
    ("unknown field", {"text": "hi", "temprature": 0.5}, {}, {}, 422, "unknown field 'temprature'"),
    ("unknown field in a word", {"words": [{"word": "a", "start": 0, "end": 1, "pitch": 3}]}, {}, {}, 422,
     "unknown field 'words[0].pitch' (fields: word, start, end)"),
    ("unknown strategy", {"text": "hi", "strategy": "beam"}, {}, {}, 422, "strategy"),
    ("zero temperature", {"text": "hi", "temperature": 0}, {}, {}, 422, "temperature"),
    # Far below 0.01 the logits / temperature overflow float32 and sampling would get NaN.
    ("temperature too cold", {"text": "hi", "strategy": "sample", "temperature": 1e-40}, {}, {}, 422,
     "temperature: Input should be greater than or equal to 0.01"),
    ("negative seed", {"text": "hi", "seed": -1}, {}, {}, 422, "seed"),
    ("seed too large", {"text": "hi", "seed": 2**40}, {}, {}, 422, "seed"),
    ("text not a string", {"text": 5}, {}, {}, 422, "text"),
    ("seed a boolean", {"text": "hi", "seed": True}, {}, {}, 422, "seed: Input should be a valid integer"),
    ("temperature a string", {"text": "hi", "temperature": "0.5"}, {}, {}, 422, "temperature"),
    ("body not an object", [1, 2], {}, {}, 422, "JSON object"),
    ("no body", None, {}, {}, 422, "JSON object"),
    ("malformed JSON", b'{"text": "hi"', {}, {}, 400, "not valid JSON"),
    ("a form, not JSON", b"text=hi", {"content-type": "application/x-www-form-urlencoded"}, {}, 415,
     "Content-Type: application/json"),
    ("unknown format", {"text": "hi"}, {}, {"format": "xml"}, 422, "format"),
    ("unanswerable Accept", {"text": "hi"}, {"accept": "image/png"}, {}, 406, "image/png"),
]


@pytest.mark.parametrize("what, body, headers, query, status, reason", BAD, ids=[b[0] for b in BAD])
def test_bad_request_gets_a_4xx_with_one_line(client, what, body, headers, query, status, reason):
    if isinstance(body, bytes):
        r = client.post("/generate", content=body, params=query,
                        headers={"content-type": "application/json", **headers})
    elif body is None:
        r = client.post("/generate", params=query, headers=headers)
    else:
        r = client.post("/generate", json=body, params=query, headers=headers)
    assert r.status_code == status, r.text
    assert reason in _one_line_error(r)
    assert client.get("/health").status_code == 200


def test_body_over_the_limit_is_refused_before_parsing(client):
    big = b'{"text": "' + b"a " * 40_000 + b'"}'
    r = client.post("/generate", content=big, headers={"content-type": "application/json"})
    assert r.status_code == 413 and "at most 65536 bytes" in _one_line_error(r)

    def chunked():  # no Content-Length: the limit is counted as the body arrives
        for i in range(0, len(big), 4096):
            yield big[i:i + 4096]

    r = client.post("/generate", content=chunked(), headers={"content-type": "application/json"})
    assert r.status_code == 413 and "over 65536 bytes" in _one_line_error(r)
    assert client.post("/generate", json={"text": "a " * 20}).status_code == 200


def test_unknown_endpoint_and_method(client):
    r = client.get("/nothing")
    assert r.status_code == 404 and "GET /nothing" in _one_line_error(r)
    r = client.get("/generate")
    assert r.status_code == 405 and "does not take GET" in _one_line_error(r)


def test_a_failing_model_gives_500_and_the_service_goes_on(client, service, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("probability tensor contains nan\nsecond line")

    # The translator's batched pass, and what follows it on the worker threads.
    for owner, name in ((service.decoder, "tokens"), (service.gen, "decode")):
        monkeypatch.setattr(owner, name, broken)
        for fmt in ("json", "bvh"):
            r = client.post(f"/generate?format={fmt}", json={"text": "hi"})
            assert r.status_code == 500 and "RuntimeError: probability tensor contains nan" in _one_line_error(r)
        monkeypatch.undo()
        assert client.post("/generate", json={"text": "hi"}).status_code == 200


def test_accept_header_choice(client):
    def kind(accept):
        r = client.post("/generate", json={"text": "hi"}, headers={"accept": accept})
        return r.status_code, r.headers["content-type"].split(";")[0]

    assert kind("*/*") == (200, "application/json")
    assert kind("text/plain") == (200, "text/plain")
    assert kind("application/json;q=0.5, text/plain") == (200, "text/plain")
    assert kind("text/plain;q=0.2, application/json") == (200, "application/json")
    assert kind("text/plain;q=0, image/png") == (406, "application/json")


# --- choosing the models, and the command -----------------------------------------------------------------------

def test_names_a_run():
    assert not names_a_run(None, [])
    assert not names_a_run(None, ["generate.temperature=0.5", "generate.seed=3"])
    assert names_a_run("params.yaml", [])
    assert names_a_run(None, ["vqvae.codebook_size=16"])


def test_params_pick_the_run_they_train(store_copy):
    key = build_plan(load_params(TINY), Store(store_copy), until="translator").stages["translator"].key
    s = load_service(ServeOptions(store=str(store_copy), params_file=str(TINY),
                                  overrides=["generate.seed=5"], max_seconds=MAX_SECONDS))
    try:
        assert s.models["translator"] == key[:16] and s.defaults["seed"] == 5
    finally:
        s.close()
    with pytest.raises(FileNotFoundError, match="is not in"):
        load_service(ServeOptions(store=str(store_copy), params_file=str(TINY), overrides=["translator.hidden=8"]))


def _tree(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file() or p.is_symlink()}


def test_g2v_serve_command_serves_and_never_writes_into_the_store(store_copy):
    before = _tree(store_copy)
    port = _free_port()
    env = dict(os.environ, G2V_TRACEBACK="1")
    proc = subprocess.Popen([sys.executable, "-m", "g2v.cli", "serve", "--store", str(store_copy), "--port",
                             str(port), "--max-seconds", "15"], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.time() + 120
        while True:
            try:
                if httpx.get(url + "/health", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            assert proc.poll() is None and time.time() < deadline, proc.stdout.read() if proc.poll() else ""
            time.sleep(0.2)
        with httpx.Client(base_url=url, timeout=60) as c:
            assert c.get("/health").json()["max_seconds"] == 15
            assert c.post("/generate", json={"text": "show me the way"}).status_code == 200
            assert c.post("/generate?format=bvh", json={"text": "up there"}).text.startswith("HIERARCHY")
            assert c.post("/generate", json={"text": "hi", "nope": 1}).status_code == 422
            assert c.post("/generate", content=b"{", headers={"content-type": "application/json"}).status_code \
                == 400
    finally:
        proc.send_signal(signal.SIGTERM)  # as systemd or docker would stop it; Ctrl-C takes the same path
        out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, out
    assert f"http://127.0.0.1:{port}" in out and "warning" not in out
    assert _tree(store_copy) == before


def test_g2v_serve_without_models_says_what_to_run(tmp_path, capsys):
    assert g2v_main(["serve", "--store", str(tmp_path / "empty"), "--port", str(_free_port())]) == 1
    assert "g2v run full-pipeline --until translator" in capsys.readouterr().err
    assert not (tmp_path / "empty").exists()


def test_g2v_serve_on_a_busy_port_says_so(built_store, capsys):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert g2v_main(["serve", "--store", str(built_store), "--port", str(port)]) == 1
    out = capsys.readouterr()
    assert f"could not listen on 127.0.0.1:{port}" in out.err and "http://" not in out.out


@pytest.mark.parametrize("first_token, timing", [("given", "relative"), ("predict", "chunk"), ("given", "none")])
def test_batched_decoding_in_every_translator_mode(first_token, timing):
    """The modes the default run does not use: a given first token, chunk ids or no timing at all."""
    from g2v.models.translator import Translator, TranslatorConfig
    from g2v.serve.tokens import BatchDecoder
    from g2v.text.vocab import SPECIALS, Vocab

    torch.manual_seed(0)
    vocab = Vocab(list(SPECIALS) + ["so", "up", "there", "yes"])
    model = Translator(TranslatorConfig(vocab_size=len(vocab), embed_dim=8, hidden=12, n_tokens=20, token_embed=6,
                                        first_token=first_token, timing=timing, n_chunks=4)).eval()
    first = 3 if first_token == "given" else None
    jobs = _random_jobs(np.random.default_rng(1), ["so", "up", "there", "yes"], 8)
    got = BatchDecoder(model, vocab, first).tokens(jobs)
    for job, tokens in zip(jobs, got):
        assert tokens == translate_clip(model, vocab, job.words, job.starts, job.ends, job.n_chunks,
                                        first_token=first, strategy=job.strategy, temperature=job.temperature,
                                        top_k=job.top_k, seed=job.seed)
