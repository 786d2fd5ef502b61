"""The store on S3 against the local one: a fully cached run, `g2v status`, push and a second push.

    python bench/remote_store.py [--params FILE] [--store DIR] [--repeat 7]

Starts moto's S3 server on 127.0.0.1 (as the tests do), builds a local store with --params (default: the tests'
tiny params) unless --store names one already built with them, pushes it to s3://g2v-bench/artifacts, and
times fresh `g2v` processes (interpreter start included): a second push (which must move nothing), a fully
cached run on the local store and on the S3 one (whose mirror has seen it once), `g2v status` on both. The
local and S3 runs alternate, so that a change in the machine's load falls on both; medians (and the fastest)
of --repeat runs, with the load average before and after. moto runs on this machine: its CPU time is part
of every S3 figure, which a real endpoint would not be.

For the default params: `python bench/remote_store.py --params params.yaml --store artifacts` after
`g2v run full-pipeline`.
"""
from __future__ import annotations

import argparse
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "tests" / "tiny_params.yaml"

from noop_rerun import timed  # noqa: E402  (bench/ is the script's folder, first on sys.path)


def load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3]) if Path("/proc/loadavg").exists() else "?"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--params", default=str(TINY))
    ap.add_argument("--store", default=None, help="a local store already built with --params")
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="g2v-remote-bench-"))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = subprocess.Popen([sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(port)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        endpoint = f"http://127.0.0.1:{port}"
        for _ in range(300):
            try:
                urllib.request.urlopen(endpoint + "/moto-api/", timeout=1)
                break
            except OSError:
                time.sleep(0.1)
        env = {**os.environ, "AWS_ACCESS_KEY_ID": "bench", "AWS_SECRET_ACCESS_KEY": "bench",
               "AWS_DEFAULT_REGION": "us-east-1", "AWS_ENDPOINT_URL": endpoint,
               "G2V_CACHE": str(work / "mirror"), "OMP_NUM_THREADS": "1"}
        subprocess.run([sys.executable, "-c", "import s3fs; s3fs.S3FileSystem().mkdir('g2v-bench')"],
                       env=env, check=True)
        g2v = [sys.executable, "-m", "g2v.cli"]
        params = ["--params", str(args.params)]
        local = Path(args.store) if args.store else work / "artifacts"
        remote = "s3://g2v-bench/artifacts"
        print(f"params {args.params}; load average {load()}")
        if not args.store:
            wall, _ = timed(g2v + ["run", "full-pipeline", *params, "--store", str(local)], env)
            print(f"local store built: {wall:.1f} s")
        wall, out = timed(g2v + ["push", remote, "--store", str(local)], env)
        print(f"first push: {wall:.2f} s; {out.strip().splitlines()[-1]}")
        pushes = [timed(g2v + ["push", remote, "--store", str(local)], env) for _ in range(3)]
        last = pushes[-1][1].strip().splitlines()[-1]
        assert last.startswith("0 artifacts moved"), last
        print(f"second push: median {statistics.median(w for w, _ in pushes):.2f} s; {last}")
        # The S3 store's first cached run on this machine fetches the manifests (the mirror fills).
        wall, out = timed(g2v + ["run", "full-pipeline", *params, "--store", remote], env)
        assert "Prefect not started" in out, out
        print(f"first cached run on S3 with an empty mirror: {wall:.2f} s")
        runs: dict[str, list[float]] = {"run local": [], "run S3": [], "status local": [], "status S3": []}
        for _ in range(args.repeat):
            for name, cmd in (("run local", ["run", "full-pipeline", *params, "--store", str(local)]),
                              ("run S3", ["run", "full-pipeline", *params, "--store", remote]),
                              ("status local", ["status", *params, "--store", str(local)]),
                              ("status S3", ["status", *params, "--store", remote])):
                wall, out = timed(g2v + cmd, env)
                if name.startswith("run"):
                    assert "Prefect not started" in out, out
                runs[name].append(wall)
        med = {k: statistics.median(v) for k, v in runs.items()}
        for k, v in runs.items():
            print(f"{k:<13} median {med[k]:.3f} s, fastest {min(v):.3f} s")
        print(f"fully cached run: S3 / local = {med['run S3'] / med['run local']:.2f}x (goal <= 2x); "
              f"g2v status on S3 {med['status S3']:.2f} s (goal <= 2 s); load average {load()}")
    finally:
        server.terminate()
        server.wait(10)


if __name__ == "__main__":
    main()
