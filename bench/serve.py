"""Latency of `g2v serve`: one client, then 8 concurrent clients, each sending 10-second utterances.

Starts `g2v serve` on a free port of 127.0.0.1 with the models of one pipeline run, waits for /health, warms
up, then sends a bounded number of POST /generate requests, first from one client and then from --clients
concurrent clients (each on its own keep-alive connection, each sending its next request as soon as the last
is answered), prints the p50 and p95 latency and the requests per second of each, and stops the service.
Goals: p50 <= 30 ms for one client, p95 <= 100 ms at 8 clients.

    python bench/serve.py                                  # trains the default models first (temp store)
    python bench/serve.py --store artifacts                # the last run's models in an existing store
    python bench/serve.py --store artifacts --format bvh --workers 2
    python bench/serve.py --store artifacts --set generate.decoder=retrieval   # a request default of the service
"""
from __future__ import annotations

import argparse
import http.client
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# 24 words, trigger words included: at the default 2.5 words per second, 10.1 s of motion (bench/generate.py's).
TEXT = ("so I think that everything we built up there is mostly about the people yes and maybe "
        "I should say that myself right now")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def get_json(port: int, path: str) -> dict:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    conn.request("GET", path)
    return json.loads(conn.getresponse().read())


def start_service(store: Path, port: int, workers: int, key: str | None, overrides: list[str]) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "g2v.cli", "serve", "--store", str(store), "--port", str(port),
           "--workers", str(workers)] + (["--key", key] if key else []) \
        + [a for o in overrides for a in ("--set", o)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.time() + 180
    while True:
        try:
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=2)
            conn.request("GET", "/health")
            if conn.getresponse().status == 200:
                return proc
        except OSError:
            pass
        if proc.poll() is not None or time.time() > deadline:
            proc.kill()
            sys.exit(f"g2v serve did not start:\n{proc.stdout.read()}")
        time.sleep(0.2)


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of a process so far (Linux). CPU time per request moves far less with what else
    the machine runs than latency does (it still grows some when neighbours share the caches and cores)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Client:
    """One keep-alive connection, as a dialogue system would hold; records each request's latency."""

    def __init__(self, port: int, fmt: str):
        self.conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
        self.path = f"/generate?format={fmt}"
        self.latencies: list[float] = []

    def send(self, seed: int) -> None:
        body = json.dumps({"text": TEXT, "seed": seed})
        t0 = time.perf_counter()
        self.conn.request("POST", self.path, body, {"content-type": "application/json"})
        r = self.conn.getresponse()
        data = r.read()
        self.latencies.append(time.perf_counter() - t0)
        if r.status != 200:
            raise RuntimeError(f"HTTP {r.status}: {data[:200]!r}")


def run(port: int, fmt: str, clients: int, requests: int) -> tuple[list[float], float]:
    """`requests` requests spread over `clients` concurrent clients; returns the latencies and the wall time."""
    pool = [Client(port, fmt) for _ in range(clients)]
    share = [requests // clients + (i < requests % clients) for i in range(clients)]
    errors: list[BaseException] = []
    start = threading.Barrier(clients + 1)

    def work(c: Client, n: int, first_seed: int) -> None:
        start.wait()
        try:
            for i in range(n):
                c.send(first_seed + i)
        except BaseException as e:  # reported after the run, not lost in a thread
            errors.append(e)

    threads = [threading.Thread(target=work, args=(c, n, 1000 * i)) for i, (c, n) in enumerate(zip(pool, share))]
    for t in threads:
        t.start()
    start.wait()
    t0 = time.perf_counter()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    if errors:
        raise errors[0]
    return [x for c in pool for x in c.latencies], wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", type=Path, help="store holding a trained pipeline (default: train one in a temp dir)")
    ap.add_argument("--key", help="translator or generate key prefix (default: the store's last run)")
    ap.add_argument("--format", choices=("json", "bvh"), default="json", help="the answer asked for")
    ap.add_argument("--workers", type=int, default=None, help="g2v serve --workers (default: its default)")
    ap.add_argument("--clients", type=int, default=8, help="concurrent clients of the second run")
    ap.add_argument("--requests", type=int, default=200, help="requests per run")
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="generate.KEY=VALUE",
                    help="g2v serve --set (repeatable), e.g. generate.decoder=retrieval")
    args = ap.parse_args()

    from g2v.serve.server import ServeOptions
    workers = args.workers or ServeOptions().workers
    with tempfile.TemporaryDirectory(prefix="g2v-bench-serve-") as tmp:
        store = args.store or Path(tmp) / "artifacts"
        if args.store is None:
            from g2v.engine.runner import run_stages
            from g2v.engine.session import open_plan
            t0 = time.perf_counter()
            run_stages(open_plan(ROOT / "params.yaml", ["runtime.progress=false"], store, until="translator"))
            print(f"trained the models with default params in {time.perf_counter() - t0:.1f} s")
        port = free_port()
        t0 = time.perf_counter()
        proc = start_service(store, port, workers, args.key, args.overrides)
        print(f"g2v serve up in {time.perf_counter() - t0:.1f} s ({workers} worker(s)); "
              f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        # As the service spaces plain text: one word per 1 / speaking_rate seconds, and half a second after.
        seconds = len(TEXT.split()) / get_json(port, "/health")["defaults"]["speaking_rate"] + 0.5
        try:
            run(port, args.format, 1, args.warmup)
            results = []
            for clients in (1, args.clients):
                cpu0 = cpu_seconds(proc.pid)
                latencies, wall = run(port, args.format, clients, args.requests)
                cpu1 = cpu_seconds(proc.pid)
                ms = np.asarray(latencies) * 1000
                p50, p95 = np.percentile(ms, 50), np.percentile(ms, 95)
                results.append((clients, p50, p95))
                cpu = f"   service CPU {(cpu1 - cpu0) / len(ms) * 1000:5.1f} ms/request" if cpu0 is not None else ""
                print(f"{clients} client(s), {len(ms)} requests, {seconds:.1f}-s utterances, {args.format}: "
                      f"p50 {p50:6.1f} ms   p95 {p95:6.1f} ms   {len(ms) / wall:6.1f} requests/s{cpu}   "
                      f"load average {os.getloadavg()[0]:.1f}")
        finally:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
        print(f"load average afterwards {os.getloadavg()[0]:.1f}")
        (_, one_p50, _), (n, _, many_p95) = results
        print(f"goals: p50 <= 30 ms at 1 client: {'met' if one_p50 <= 30 else 'NOT met'}; "
              f"p95 <= 100 ms at {n} clients: {'met' if many_p95 <= 100 else 'NOT met'}")


if __name__ == "__main__":
    main()
