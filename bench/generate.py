"""Warm latency of text -> BVH file: a 10-second utterance (25 words) through the models of one pipeline run.

Loads the models once (Generator.load, as `g2v generate` does), warms up, then times `runs` calls of
g2v.generation.utterance_to_bvh, each split into translation, decoding (VQ-VAE decoder + DAE decoder +
un-standardising), smoothing (projection onto SO(3) + boundary blending + Savitzky-Golay) and writing the BVH.
Prints the median and p95 of each part and of the whole. Target: median <= 50 ms.

    python bench/generate.py                         # trains the models first (default params, temp store)
    python bench/generate.py --store artifacts       # the last run's models in an existing store
    python bench/generate.py --store artifacts --key 1a2b3c   # a translator or generate key
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from g2v.engine.runner import run_stages  # noqa: E402
from g2v.engine.session import open_plan  # noqa: E402
from g2v.engine.store import Store  # noqa: E402
from g2v.generation import Generator, resolve_models, timed_words, utterance_to_bvh  # noqa: E402
from g2v.params import load_params  # noqa: E402
from g2v.systems import load_corpus_context  # noqa: E402

# 24 words, trigger words included: at the default 2.5 words per second, 10.1 s of motion.
TEXT = ("so I think that everything we built up there is mostly about the people yes and maybe "
        "I should say that myself right now")
PARTS = ("translate", "decode", "smooth", "write", "total")


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", type=Path, help="store holding a trained pipeline (default: train one in a temp dir)")
    ap.add_argument("--key", help="translator or generate key prefix (default: the store's last run)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="params for the training run (and the generate section)")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (default: torch's own choice)")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    params = load_params(ROOT / "params.yaml", args.overrides)
    with tempfile.TemporaryDirectory(prefix="g2v-bench-generate-") as tmp:
        store_root = args.store or Path(tmp) / "artifacts"
        if args.store is None:
            t0 = time.perf_counter()
            run_stages(open_plan(ROOT / "params.yaml", args.overrides + ["runtime.progress=false"], store_root,
                                 until="translator"))
            print(f"trained the models with default params in {time.perf_counter() - t0:.1f} s")
        dirs = resolve_models(Store(store_root), args.key)
        g = params["generate"]
        corpus = load_corpus_context(dirs["ingest"], dirs["preprocess"])
        t0 = time.perf_counter()
        gen = Generator.load(dirs["preprocess"], dirs["dae"], dirs["vqvae"], dirs["chunk"], dirs["translator"],
                             corpus.fps, retrieval=g["decoder"] == "retrieval")
        print(f"loaded the models in {time.perf_counter() - t0:.2f} s (translator {dirs['translator'].name[:8]})")
        words, starts, ends, duration = timed_words(TEXT, g["speaking_rate"])
        out = Path(tmp) / "utterance.bvh"
        times: dict[str, list[float]] = {p: [] for p in PARTS}
        for i in range(args.warmup + args.runs):
            t0 = time.perf_counter()
            info = utterance_to_bvh(gen, corpus, words, starts, ends, duration, out, g)
            total = time.perf_counter() - t0
            if i < args.warmup:
                continue
            t = gen.timings
            for part, value in (("translate", t.translate), ("decode", t.decode), ("smooth", t.smooth),
                                ("write", info["write"]), ("total", total)):
                times[part].append(value)
        print(f"{len(words)} words -> {info['seconds']:.2f} s of motion ({info['frames']} frames at "
              f"{corpus.fps:g} fps, {len(info['tokens'])} tokens), {args.runs} warm runs, "
              f"{torch.get_num_threads()} torch threads:")
        for part in PARTS:
            v = [x * 1000 for x in times[part]]
            print(f"  {part:<10} median {statistics.median(v):7.2f} ms   p95 {percentile(v, 95):7.2f} ms")
        med = statistics.median(times["total"]) * 1000
        print(f"median total {med:.1f} ms (target <= 50 ms): {'met' if med <= 50 else 'NOT met'}")


if __name__ == "__main__":
    main()
