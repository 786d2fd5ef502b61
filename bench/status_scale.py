"""`g2v status` and a no-op `g2v run` on a store of a many-clip corpus (default 1,000 clips).

One 4-second demo clip is copied N times under N names (each its own clip units), ingest and preprocess run
once into a fresh store, then `g2v status` and `g2v run full-pipeline --until preprocess` (nothing to do)
are timed as subprocesses, as a user types them (interpreter start included), best of --repeat.

    python bench/status_scale.py [--clips 1000] [--repeat 3]

Goals: status <= 1 s, no-op run <= 1.5 s. The load average is printed beside the figures.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from g2v.demo import generate_demo_corpus
    from g2v.engine.runner import run_stages
    from g2v.engine.session import open_plan
    with tempfile.TemporaryDirectory(prefix="g2v-bench-status-") as tmp:
        tmp = Path(tmp)
        src = tmp / "src"
        src.mkdir()
        generate_demo_corpus(src, n_clips=1, clip_seconds=4.0, seed=0)
        bvh = next((src / "Motion").glob("*.bvh"))
        transcript = next((src / "Transcripts").glob("*.json"))
        corpus = tmp / "corpus"
        (corpus / "Motion").mkdir(parents=True)
        (corpus / "Transcripts").mkdir()
        for i in range(args.clips):
            shutil.copyfile(bvh, corpus / "Motion" / f"Recording_{i:04d}.bvh")
            shutil.copyfile(transcript, corpus / "Transcripts" / f"Recording_{i:04d}.json")
        store = tmp / "artifacts"
        sets = [f"data.corpus={corpus}", "data.test=1", "runtime.progress=false", "runtime.threads=1"]
        t = time.perf_counter()
        run_stages(open_plan(ROOT / "params.yaml", sets, store, until="preprocess"))
        print(f"{args.clips} clips: ingest + preprocess in {time.perf_counter() - t:.1f} s")
        flags = [x for s in sets for x in ("--set", s)] + ["--store", str(store), "--params", str(ROOT / "params.yaml")]
        for label, cmd in (("g2v status", ["status", *flags]),
                           ("g2v run (no-op, --until preprocess)", ["run", "full-pipeline", *flags, "--until", "preprocess"])):
            times = []
            for _ in range(args.repeat):
                t = time.perf_counter()
                r = subprocess.run([sys.executable, "-m", "g2v.cli", *cmd], capture_output=True, text=True, cwd=ROOT)
                times.append(time.perf_counter() - t)
                assert r.returncode == 0, r.stderr
            print(f"{label}: best {min(times):.2f} s of {args.repeat} (load average {os.getloadavg()[0]:.1f})")
            if label.startswith("g2v status"):
                print("  " + "\n  ".join(r.stdout.splitlines()[:5]))


if __name__ == "__main__":
    main()
