"""Calibration of the planted-gesture detector (g2v/demo/relation.py) on a corpus spec's ground truth.

Generates the spec's corpus for each seed, reads the motion back from the written BVH files the way
preprocess does (built-in joint map, resampled to the model's fps) and prints the detector's ratio
(distance / distance from standing still; accepted below 0.5) at the planted events, at idle times, at
ordinary words (where beats are), at the spontaneous movements, the closest pair of templates, and the
ground truth's planted rate when delayed. These are the figures in relation.py's docstring.

    PYTHONPATH=. python bench/planted_calibration.py --spec trinity --clips 10 --seconds 30 --seeds 0 1 2
    PYTHONPATH=. python bench/planted_calibration.py --spec studio --clips 10 --seconds 60 --seeds 0 1 2
"""
from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

import numpy as np

from g2v.demo.corpus import generate_demo_corpus, read_back_rotations, relation_of
from g2v.demo.relation import Templates, onset_ratios, planted_rate
from g2v.demo.spec import LAYOUTS
from g2v.demo.specs import get_spec
from g2v.text.transcripts import read_transcript


def _best(ratios: dict[str, float]) -> tuple[float, str]:
    name = min(ratios, key=ratios.get)
    return ratios[name], name


def _busy(spans: list[tuple[float, float]], t: float, length: float = 1.7, gap: float = 0.3) -> bool:
    return any(t - gap < b and a < t + length for a, b in spans)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default="trinity")
    ap.add_argument("--clips", type=int, default=10)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--fps", type=float, default=20.0, help="the model's fps")
    args = ap.parse_args()
    spec, fps = get_spec(args.spec), args.fps

    planted: dict[str, list[float]] = {}
    idle, words, moves, rates, delayed = [], [], [], [], {}
    for seed in args.seeds:
        with tempfile.TemporaryDirectory() as tmp:
            root = Path(tmp)
            relation = generate_demo_corpus(root, spec=spec, n_clips=args.clips, clip_seconds=args.seconds,
                                            seed=seed)
            truth = read_back_rotations(root, fps)
            _, text_dir, suffix = LAYOUTS[spec.layout]
            tables = {clip: read_transcript(root / text_dir / f"{clip}{suffix}") for clip in truth}
        templates = Templates.from_relation(relation)
        rates.append(planted_rate(truth, relation, fps)["rate"])
        for delay in (0.1, 0.15, 0.2, 0.3, 0.4, 0.5):
            k = int(round(delay * fps))
            late = {c: np.concatenate([np.repeat(R[:1], k, axis=0), R[:len(R) - k]]) for c, R in truth.items()}
            delayed.setdefault(delay, []).append(planted_rate(late, relation, fps)["rate"])
        for e in relation["events"]:
            planted.setdefault(e["gesture"], []).append(
                onset_ratios(truth[e["clip"]], e["start"], templates, fps)[e["gesture"]])
        for m in relation["spontaneous"]:
            moves.append(_best(onset_ratios(truth[m["clip"]], m["start"], templates, fps)) + (m["kind"],))
        for clip, R in truth.items():
            events = [(e["start"], e["end"]) for e in relation["events"] if e["clip"] == clip]
            moving = events + [(m["start"], m["end"]) for m in relation["spontaneous"] if m["clip"] == clip]
            for t in np.arange(0.2, len(R) / fps - 1.7, 0.25):
                if not _busy(moving, t):
                    idle.append(_best(onset_ratios(R, t, templates, fps)))
            for t in tables[clip]["start"]:
                if not _busy(events, t):
                    words.append(_best(onset_ratios(R, t, templates, fps)))

    every = np.concatenate([np.array(v) for v in planted.values()])
    print(f"{spec.name}, {args.clips} x {args.seconds:g} s, seeds {args.seeds}, detector at {fps:g} fps")
    print(f"ground-truth planted rate per seed: {rates}")
    print(f"planted events ({len(every)}): ratio min {every.min():.3f}, median {np.median(every):.3f}, "
          f"max {every.max():.3f}; highest per gesture "
          + ", ".join(f"{g} {max(v):.3f}" for g, v in sorted(planted.items())))
    print(f"idle windows ({len(idle)}): lowest {min(idle)[0]:.3f} ({min(idle)[1]})")
    print(f"ordinary words, beats among them ({len(words)}): lowest {min(words)[0]:.3f} ({min(words)[1]})")
    if moves:
        low = min(moves)
        print(f"spontaneous movements ({len(moves)}): lowest {low[0]:.3f} ({low[2]} against {low[1]})")
    print("ground truth delayed: " + ", ".join(f"{d:g} s -> {np.mean(r):.3f}" for d, r in delayed.items()))

    still = Templates.from_relation(relation_of(spec, spec.fps, [], []))
    pairs = []
    for a in still.names:
        performed = still.sample(a, np.arange(-round(fps), round(4 * fps)) / fps)
        pairs += [(r, a, b) for b, r in onset_ratios(performed, 1.0, still, fps).items() if b != a]
    print("closest template pairs: " + ", ".join(f"{a} against {b} {r:.3f}" for r, a, b in sorted(pairs)[:3]))
    both = dataclasses.replace(spec, gestures={**spec.gestures, **{m.name: m for m in spec.base.spontaneous}})
    everything = Templates.from_relation(relation_of(both, spec.fps, [], []))
    for m in spec.base.spontaneous:
        performed = everything.sample(m.name, np.arange(-round(fps), round(4 * fps)) / fps)
        r, near = _best(onset_ratios(performed, 1.0, still, fps))
        print(f"spontaneous {m.name} noise-free: nearest {near} at {r:.3f}")


if __name__ == "__main__":
    main()
