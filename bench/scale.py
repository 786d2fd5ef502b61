"""Ingest + preprocess of a generated corpus: in-process against a two-worker local Dask cluster, and the
time to reprocess after adding one clip (the clip units of g2v/perclip.py).

    python bench/scale.py                      # 32 clips of 20 s (+1 added), 2 Dask workers
    python bench/scale.py --clips 32 --seconds 30 --workers 2

1. in-process: run_stages(..., until=preprocess) into a fresh store, what `g2v run` does with
   runtime.executor local (without Prefect's start-up, the same for both).
2. Dask: a LocalCluster of --workers single-threaded processes, started before the clock; the clip units
   mapped over it (what the full-pipeline flow's dask path submits as tasks), then the two merges, into a
   fresh store. The cluster's start-up and Prefect's are not counted.
3. one clip added to the corpus, in-process into the first store: only that clip's units and the merges run.
The machine's load average is printed beside the figures: on a shared machine they are indications.
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from g2v.demo import generate_demo_corpus  # noqa: E402
from g2v.engine.runner import execute, run_stages  # noqa: E402
from g2v.engine.session import open_plan  # noqa: E402
from g2v.engine.store import Store  # noqa: E402
from g2v.engine.units import run_units  # noqa: E402
from g2v.perclip import specs_from_ingest  # noqa: E402


def _load() -> str:
    return "load average " + " ".join(f"{v:.2f}" for v in os.getloadavg())


def _overrides(corpus: Path) -> list[str]:
    return [f"data.corpus={corpus}", "data.test=2", "runtime.progress=false", "runtime.threads=1"]


def _units_on(client, store: Store, specs) -> None:
    def one(spec, root=str(store.root)):
        from g2v.engine.store import Store as S
        from g2v.engine.units import run_unit
        run_unit(S(root), spec)
        return spec.clip
    client.gather(client.map(one, specs, pure=False))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=int, default=32)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="g2v-bench-scale-") as tmp:
        tmp = Path(tmp)
        full = tmp / "full"
        full.mkdir()
        t = time.perf_counter()
        generate_demo_corpus(full, n_clips=args.clips + 1, clip_seconds=args.seconds, seed=0)
        (full / "relation.json").unlink()
        # The corpus without its last training clip; that one is added in part 3.
        extra = sorted(p.stem for p in (full / "Motion").glob("Recording_*.bvh"))[-1]
        corpus = tmp / "corpus"
        shutil.copytree(full, corpus, ignore=shutil.ignore_patterns(f"{extra}.*"))
        size = sum(p.stat().st_size for p in (corpus / "Motion").glob("*.bvh")) / 1e6
        print(f"corpus: {args.clips} clips of {args.seconds:g} s, {size:.1f} MB of BVH "
              f"(generated in {time.perf_counter() - t:.1f} s)")

        store_a = tmp / "a"
        plan = open_plan(ROOT / "params.yaml", _overrides(corpus), store_a, until="preprocess")
        print(f"  before: {_load()}")
        t = time.perf_counter()
        run_stages(plan)
        local = time.perf_counter() - t
        print(f"in-process: ingest + preprocess {local:.2f} s  ({_load()})")

        from distributed import Client, LocalCluster
        with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                          dashboard_address=None, silence_logs=40) as cluster, Client(cluster) as client:
            # The workers import the code before the clock, as a long-lived cluster has.
            client.run(lambda: __import__("g2v.engine.units") and __import__("g2v.motion.bvh")
                       and __import__("g2v.text.transcripts") and __import__("g2v.motion.canonical")
                       and __import__("g2v.perclip").perclip.unit_code())
            store_b = tmp / "b"
            plan = open_plan(ROOT / "params.yaml", _overrides(corpus), store_b, until="preprocess")
            t = time.perf_counter()
            _units_on(client, plan.store, plan.stages["ingest"].units)
            execute(plan, "ingest")
            _units_on(client, plan.store, specs_from_ingest(plan.store.path("ingest", plan.key("ingest")),
                                                            plan.params["preprocess"]))
            execute(plan, "preprocess")
            dask = time.perf_counter() - t
        print(f"Dask, {args.workers} workers: ingest + preprocess {dask:.2f} s, {local / dask:.2f}x the "
              f"in-process time (goal >= 1.6x)  ({_load()})")

        for f in (full / "Motion").glob(f"{extra}.*"):
            shutil.copy2(f, corpus / "Motion" / f.name)
        for f in (full / "Transcripts").glob(f"{extra}.*"):
            shutil.copy2(f, corpus / "Transcripts" / f.name)
        t = time.perf_counter()
        plan = open_plan(ROOT / "params.yaml", _overrides(corpus), store_a, until="preprocess")
        results = run_stages(plan)
        again = time.perf_counter() - t
        print(f"one clip added ({extra}): planning + ingest + preprocess {again:.2f} s, "
              f"{again / local:.3f} of the full in-process run (goal <= 0.1); "
              + ", ".join(f"{r.stage} {r.status} {r.seconds:.2f} s" for r in results) + f"  ({_load()})")


if __name__ == "__main__":
    main()
