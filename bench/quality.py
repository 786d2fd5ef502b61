"""Do the words drive the gestures on a planted corpus that is not the demo? The planted-rate benchmark.

Generates the `studio` corpus of g2v/demo (a 63-joint `b_` skeleton in the GENEA 2022 layout, every joint
`Xrotation Yrotation Zrotation`, 30 fps, TSV transcripts; five trigger words none of which the demo has, each
starting its own 1.1-1.6 s gesture at the word's onset, anywhere in time; speakers that stand and drift
differently, spontaneous movements tied to no word), writes it to a folder as a user's corpus would be, runs the
default pipeline on it (data.corpus = that folder, nothing else changed unless --set says so) and prints, for
the ground truth, the proposed system, random chunks and BT, the share of trigger words at which the motion
performs the planted gesture (the detector of g2v/demo/relation.py), FGD and the velocity-histogram Hellinger
distance, and the ratio proposed / ground truth.

    python bench/quality.py                          # 10 clips of 60 s (7 train, 3 test)
    python bench/quality.py --clips 6 --seconds 30   # smaller and faster
    python bench/quality.py --set vqvae.codebook_size=16

The store (default bench/.cache/quality/) keeps every artifact, so a rerun after a change retrains only what the
change touches.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from g2v.demo import generate_demo_corpus  # noqa: E402
from g2v.engine.runner import run_stages  # noqa: E402
from g2v.engine.session import open_plan  # noqa: E402
from g2v.engine.store import read_manifest  # noqa: E402

SYSTEMS = (("ground_truth", "ground truth"), ("proposed", "Gesture2Vec (proposed)"),
           ("baseline_random", "random chunks"), ("baseline_bt", "BT (Yoon et al. 2019)"),
           ("baseline_mean", "mean pose"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=int, default=10)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--spec", default="studio")
    ap.add_argument("--store", type=Path, default=ROOT / "bench" / ".cache" / "quality")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE")
    args = ap.parse_args()

    corpus = args.store / f"corpus-{args.spec}-{args.clips}x{args.seconds:g}s-seed{args.seed}"
    if not (corpus / "relation.json").is_file():
        corpus.mkdir(parents=True, exist_ok=True)
        generate_demo_corpus(corpus, spec=args.spec, n_clips=args.clips, clip_seconds=args.seconds,
                             seed=args.seed)
    t0 = time.perf_counter()
    plan = open_plan(None, [f"data.corpus={corpus}", *args.overrides], args.store / "artifacts")
    results = {r.stage: r for r in run_stages(plan, report=lambda r: print(
        f"  {r.stage:16s} {r.status:6s} {r.seconds:7.1f} s", flush=True))}
    wall = time.perf_counter() - t0

    evaluate = results["evaluate"].path
    m = json.loads((evaluate / "metrics.json").read_text())
    metrics, planted = m["metrics"], m["planted"]
    relation = json.loads((corpus / "relation.json").read_text())
    vq = read_manifest(results["vqvae"].path)
    tr = read_manifest(results["translator"].path)
    print(f"\ncorpus: {args.spec}, {args.clips} clips x {args.seconds:g} s at {relation['fps']:g} fps, "
          f"triggers {', '.join(f'{w}->{g}' for w, g in relation['triggers'].items())}")
    print(f"pipeline: {wall:.0f} s; codebook {int(vq['metrics']['codebook_size'])} codes "
          f"(token_ratio {vq['metrics']['token_ratio']:.3f}, {int(vq['metrics']['codes_used'])} used); "
          f"translator val token accuracy {tr['metrics']['val_token_acc']:.3f} "
          f"(majority {tr['metrics']['majority_acc']:.3f})")
    for stage in ("vqvae", "chunk", "translator"):
        for param, c in (read_manifest(results[stage].path).get("chosen") or {}).items():
            print(f"  chosen {param} = {c['value']} ({c['rule']})")
    print(f"\n{'system':24s} {'planted':>8s} {'FGD':>8s} {'Hell. vel':>9s}  per gesture")
    for key, label in SYSTEMS:
        p = planted.get(key) or {}
        val = lambda k: (metrics.get(key, {}).get(k) or {}).get("value")  # noqa: E731
        per = ", ".join(f"{g} {r:.2f}" for g, r in p.get("per_gesture", {}).items())
        print(f"{label:24s} {val('planted_rate') or 0:8.3f} {val('fgd') or 0:8.3f} "
              f"{val('hellinger_velocity') or 0:9.3f}  {per}")
    gt = (metrics["ground_truth"]["planted_rate"] or {}).get("value") or 0.0
    pr = (metrics["proposed"]["planted_rate"] or {}).get("value") or 0.0
    n = (planted.get("proposed") or {}).get("n_events", 0)
    print(f"\nproposed / ground truth: {pr / gt if gt else float('nan'):.3f}  ({n} planted events in the test clips)")


if __name__ == "__main__":
    main()
