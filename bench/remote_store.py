"""The store on S3 against the local one: a fully cached run, `g2v status`, push and a second push.

    python bench/remote_store.py [--store DIR] [--repeat 3]

Starts moto's S3 server on 127.0.0.1 (as the tests do), builds a local store with the tests' tiny params (or
takes --store, a store already built with them), pushes it to s3://g2v-bench/artifacts, and times fresh `g2v`
processes: a fully cached run on the local store and on the S3 one (whose mirror has seen it once), `g2v status`
on the S3 store, and a second push (which must move nothing). Median of --repeat runs.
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


def timed(cmd: list[str], env: dict) -> tuple[float, str]:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{r.stdout}\n{r.stderr}")
    return wall, r.stdout


def median(cmd: list[str], env: dict, repeat: int) -> tuple[float, str]:
    runs = [timed(cmd, env) for _ in range(repeat)]
    return statistics.median(w for w, _ in runs), runs[-1][1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--store", default=None)
    ap.add_argument("--repeat", type=int, default=3)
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
        local = Path(args.store) if args.store else work / "artifacts"
        remote = "s3://g2v-bench/artifacts"
        if not args.store:
            wall, _ = timed(g2v + ["run", "full-pipeline", "--params", str(TINY), "--store", str(local)], env)
            print(f"local store built (tiny params): {wall:.1f} s")
        wall, out = timed(g2v + ["push", remote, "--store", str(local)], env)
        print(f"first push: {wall:.2f} s; {out.strip().splitlines()[-1]}")
        wall, out = median(g2v + ["push", remote, "--store", str(local)], env, args.repeat)
        print(f"second push: {wall:.2f} s; {out.strip().splitlines()[-1]}")
        # The S3 store's first cached run on this machine hashes what it has not seen (the mirror fills).
        wall, _ = timed(g2v + ["run", "full-pipeline", "--params", str(TINY), "--store", remote], env)
        print(f"first cached run on S3 with an empty mirror: {wall:.2f} s")
        loc, _ = median(g2v + ["run", "full-pipeline", "--params", str(TINY), "--store", str(local)], env,
                        args.repeat)
        rem, out = median(g2v + ["run", "full-pipeline", "--params", str(TINY), "--store", remote], env,
                          args.repeat)
        assert "Prefect not started" in out, out
        print(f"fully cached run: local {loc:.2f} s, S3 {rem:.2f} s ({rem / loc:.2f}x; goal <= 2x)")
        st, _ = median(g2v + ["status", "--params", str(TINY), "--store", remote], env, args.repeat)
        print(f"g2v status on S3: {st:.2f} s (goal <= 2 s)")
        imp, _ = median([sys.executable, "-c", "import s3fs"], env, args.repeat)
        print(f"of which `import s3fs` alone: {imp:.2f} s")
    finally:
        server.terminate()
        server.wait(10)


if __name__ == "__main__":
    main()
