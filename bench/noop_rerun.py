"""Engine overhead: a fully cached run, `g2v status`, a run with only the last stage stale, an empty Prefect flow.

    python bench/noop_rerun.py [--store DIR] [--repeat 3]

Uses the tests' tiny params (the overhead does not depend on what the stages compute). Every command runs as a
fresh `g2v` process, the way a user runs it, with Prefect in its default temporary-server mode; the empty flow
runs in the same mode with the same PREFECT_HOME.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "tests" / "tiny_params.yaml"

EMPTY_FLOW = """
import os, sys
sys.path.insert(0, {root!r})
from pathlib import Path
from g2v.engine.prefect_env import configure
configure(Path({home!r}))
from prefect import flow
@flow(name="empty")
def empty():
    return None
empty()
"""


def timed(cmd: list[str], env: dict) -> tuple[float, str]:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{r.stdout}\n{r.stderr}")
    return wall, r.stdout


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--store", default=None)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    store = Path(args.store or tempfile.mkdtemp(prefix="g2v-bench-")) / "artifacts"
    env = dict(os.environ)
    g2v = [sys.executable, "-m", "g2v.cli"]
    base = ["--params", str(TINY), "--store", str(store)]

    print(f"store: {store}")
    wall, _ = timed(g2v + ["run", "full-pipeline", *base], env)
    print(f"first run (builds the store, tiny params): {wall:.1f} s")
    last = json.loads(subprocess.run(g2v + ["status", "--json", *base], cwd=ROOT, capture_output=True,
                                     text=True).stdout)["stages"][-1]["stage"]

    cached = [timed(g2v + ["run", "full-pipeline", *base], env)[0] for _ in range(args.repeat)]
    status = [timed(g2v + ["status", *base], env)[0] for _ in range(args.repeat)]
    stale, own = [], []
    for i in range(args.repeat):
        # A new value each time, so the last stage is stale on every repeat.
        widths = (0.5, 0.25, 0.2, 0.1, 0.05)  # each divides the histograms' 59 cm/s range into whole bins
        override = f"evaluate.hist_bin_width={widths[i % len(widths)]}" if last == "evaluate" \
            else f"{last}.seed={100 + i}"
        wall, out = timed(g2v + ["run", "full-pipeline", *base, "--set", override], env)
        line = next(l for l in out.splitlines() if l.startswith(last + " "))
        stale.append(wall)
        own.append(float(line.split()[-1].rstrip("s")))
    script = EMPTY_FLOW.format(root=str(ROOT), home=str(store / ".prefect"))
    empty = [timed([sys.executable, "-c", script], env)[0] for _ in range(args.repeat)]

    med = statistics.median
    print(f"fully cached `g2v run full-pipeline`: {med(cached):.2f} s (median of {args.repeat}; target < 1.5 s)")
    print(f"`g2v status`:                        {med(status):.2f} s (target < 1 s)")
    print(f"only `{last}` stale:                  {med(stale):.2f} s, of which the stage itself {med(own):.2f} s")
    print(f"empty Prefect flow, same mode:       {med(empty):.2f} s")
    over = med(stale) - med(own) - med(empty)
    print(f"one-stale overhead beyond the empty flow: {over:+.2f} s (target <= 2 s)")


if __name__ == "__main__":
    main()
