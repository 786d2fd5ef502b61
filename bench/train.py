"""How fast the models train: the VQ-VAE training loop against a bare PyTorch loop, and the stage wall times.

1. Chunks per second of g2v.train.vqvae.train_vqvae (what the vqvae stage calls, validation, early-stopping
   bookkeeping and dead-code reseeding included) beside a bare loop over the same module, data, batch size and
   optimiser (forward + loss + backward + step, nothing else), in the same process, alternating so that a
   change in the machine's load hits both. Target: ratio >= 0.9.
2. The wall time (manifest duration_s) of the dae, encode, vqvae and chunk stages on the demo corpus with the
   default params (params.yaml), run with run_stages into a store (a temporary one unless --store).

    python bench/train.py                       # both, default params
    python bench/train.py --epochs 5 --repeat 3 --skip-stages
    python bench/train.py --store /tmp/g2v-bench --set vqvae.epochs=10
    python bench/train.py --epochs 3 --repeat 2 --skip-stages --busy 1 --threads 2     # beside a busy process
    python bench/train.py --epochs 3 --repeat 2 --skip-stages --busy 1 --threads auto  # as a stage chooses
    python bench/train.py --epochs 3 --repeat 1 --skip-stages --skip-bare --scale 4    # 4x the chunks

--busy N starts N processes that spin on a core each (pure Python) for the timed loops, the "busy machine".
--threads auto picks the count as a stage does with runtime.threads: auto (g2v/engine/threads.py), after the
busy processes have started. --scale K repeats the training chunks K times (the time should grow K-fold).

CPU seconds (this process, all threads) are printed beside wall seconds: on a shared machine the wall time
says what a user waits, the CPU time what the work costs.
"""
from __future__ import annotations

import argparse
import multiprocessing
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
from g2v.engine.store import read_manifest  # noqa: E402
from g2v.models.vqvae import VQVAE, VQVAEConfig  # noqa: E402
from g2v import sizing  # noqa: E402
from g2v.sizing import training_chunk_count  # noqa: E402
from g2v.stages.vqvae import clip_chunks  # noqa: E402
from g2v.tables import read_vectors  # noqa: E402
from g2v.models.batches import iterate_minibatches  # noqa: E402
from g2v.train.common import seed_everything  # noqa: E402
from g2v.train.vqvae import train_vqvae  # noqa: E402
from g2v.engine.threads import choose_threads  # noqa: E402

TIMED_STAGES = ("dae", "encode", "vqvae", "chunk")


def run_pipeline(store: Path, overrides: list[str], until: str) -> dict[str, dict]:
    """Stages up to `until` (cached ones reused); stage -> {"status", "duration_s", "cpu_s"}."""
    plan = open_plan(ROOT / "params.yaml", overrides + ["runtime.progress=false"], store, until=until)
    out: dict[str, dict] = {}
    last = [time.process_time()]

    def report(r) -> None:
        now = time.process_time()
        m = read_manifest(r.path)
        out[r.stage] = {"status": r.status, "duration_s": float(m["duration_s"]), "cpu_s": now - last[0]}
        last[0] = now

    run_stages(plan, report=report)
    return out


def resolve_sizes(p: dict, meta, z: np.ndarray) -> dict:
    """The vqvae section with every `auto` size replaced by what the stage's rule (g2v/sizing.py) picks."""
    p = dict(p)
    n = p["chunk_len"]
    N = training_chunk_count(meta, n)
    if p["stride"] == sizing.AUTO:
        p["stride"] = sizing.chunk_stride(N, n, "vqvae")[0]
    if p["codebook_size"] == sizing.AUTO:
        p["codebook_size"] = sizing.codebook_size(N)[0]
    if p["batch_size"] == sizing.AUTO:
        p["batch_size"] = sizing.batch_size(len(clip_chunks(meta, z, "train", n, p["stride"])), 16, 128)[0]
    return p


def vqvae_config(p: dict, input_dim: int) -> tuple[VQVAEConfig, dict]:
    config = VQVAEConfig(input_dim=input_dim, chunk_len=p["chunk_len"], hidden=p["hidden"],
                         latent_dim=p["latent_dim"], codebook_size=p["codebook_size"], quantizer=p["quantizer"],
                         beta=p["beta"], kl_weight=p["kl_weight"], reseed_dead_codes=p["reseed_dead_codes"])
    return config, p


def bare_loop(train: np.ndarray, config: VQVAEConfig, *, epochs: int, batch_size: int, lr: float,
              seed: int) -> None:
    """The floor: the same module and optimiser, forward + loss + backward + step and nothing else."""
    seed_everything(seed)
    generator = torch.Generator().manual_seed(seed)
    model = VQVAE(config)
    model.train()
    optimizer = torch.optim.Adam(model.parameters(), lr=lr)
    x_train = torch.from_numpy(np.asarray(train, dtype=np.float32))
    for _ in range(epochs):
        for idx in iterate_minibatches(len(x_train), batch_size, shuffle=True, generator=generator):
            _, _, losses = model(x_train[idx])
            optimizer.zero_grad(set_to_none=True)
            losses["total"].backward()
            optimizer.step()


def timed(fn) -> tuple[float, float]:
    w, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w, time.process_time() - c


def _spin() -> None:
    while True:
        pass


def loop_speed(store: Path, overrides: list[str], epochs: int, repeat: int, scale: int = 1,
               bare: bool = True, threads: str = "0", busy: int = 0) -> None:
    results = run_pipeline(store, overrides, "encode")
    spinners = [multiprocessing.Process(target=_spin, daemon=True) for _ in range(busy)]
    for b in spinners:
        b.start()
    try:
        if threads == "auto":
            time.sleep(0.5)  # the busy processes show in /proc/stat
            n, rule = choose_threads("auto")
            torch.set_num_threads(n)
            print(f"runtime.threads auto chose {n} ({rule}); {busy} busy processes beside")
        else:
            if int(threads):
                torch.set_num_threads(int(threads))
            if busy:
                print(f"{busy} busy processes beside")
        _loops(store, overrides, epochs, repeat, scale, bare, results)
    finally:
        for b in spinners:
            b.terminate()


def _loops(store: Path, overrides: list[str], epochs: int, repeat: int, scale: int, bare: bool,
           results: dict) -> None:
    plan = open_plan(ROOT / "params.yaml", overrides, store, until="encode")
    meta, z = read_vectors(plan.store.path("encode", plan.key("encode")) / "latents.parquet", "latent")
    config, p = vqvae_config(resolve_sizes(plan.params["vqvae"], meta, z), z.shape[1])
    n = p["chunk_len"]
    train = clip_chunks(meta, z, "train", n, p["stride"])
    val = clip_chunks(meta, z, "val", n, p["stride"])
    if scale > 1:
        train = np.concatenate([train] * scale)
    upstream = ", ".join(f"{s} {r['status']}" for s, r in results.items())
    print(f"VQ-VAE loop: {len(train)} training / {len(val)} validation chunks of {n} x {z.shape[1]}, hidden "
          f"{config.hidden}, codebook {config.codebook_size} ({config.quantizer}), batch {p['batch_size']}, "
          f"{epochs} epochs, {torch.get_num_threads()} torch threads (upstream: {upstream})")
    # The first optimiser built in a process imports torch._dynamo (~1.7 s here): not the loop's cost.
    torch.optim.Adam([torch.zeros(1, requires_grad=True)])
    chunks = epochs * len(train)
    stage_s, bare_s = [], []
    for i in range(repeat):
        w, c = timed(lambda: train_vqvae(train, val, config, epochs=epochs, batch_size=p["batch_size"],
                                         lr=p["lr"], patience=None, seed=p["seed"]))
        stage_s.append(w)
        print(f"  run {i}: train_vqvae {chunks / w:7.1f} chunks/s ({w:.2f} s wall, {c:.2f} s CPU)",
              end="" if bare else "\n", flush=True)
        if not bare:
            continue
        w, c = timed(lambda: bare_loop(train, config, epochs=epochs, batch_size=p["batch_size"], lr=p["lr"],
                                       seed=p["seed"]))
        bare_s.append(w)
        print(f"   bare loop {chunks / w:7.1f} chunks/s ({w:.2f} s wall, {c:.2f} s CPU)   "
              f"ratio {w / stage_s[-1]:.3f}")
    if not bare:
        s = statistics.median(stage_s)
        print(f"median: train_vqvae {chunks / s:.1f} chunks/s, {s:.2f} s for {chunks} chunk presentations")
        return
    s, b = statistics.median(stage_s), statistics.median(bare_s)
    # Each pair ran back to back, so its ratio is the least disturbed by the machine's load drifting.
    pair = statistics.median(bs / ss for bs, ss in zip(bare_s, stage_s))
    print(f"median: train_vqvae {chunks / s:.1f} chunks/s, bare loop {chunks / b:.1f} chunks/s, "
          f"ratio of medians {b / s:.3f}, median pair ratio {pair:.3f} (target >= 0.9)")


def stage_times(store: Path, overrides: list[str]) -> None:
    t0 = time.perf_counter()
    results = run_pipeline(store, overrides, "chunk")
    print(f"stages on the demo corpus, default params{' + ' + ' '.join(overrides) if overrides else ''} "
          f"({time.perf_counter() - t0:.1f} s in all):")
    for s in TIMED_STAGES:
        r = results[s]
        print(f"  {s:<8} {r['duration_s']:8.2f} s wall  {r['cpu_s']:8.2f} s CPU  ({r['status']}"
              f"{': the duration is that of the run that made it' if r['status'] == 'cached' else ''})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", type=Path, help="artifact store to run into (default: a temporary one)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE")
    ap.add_argument("--epochs", type=int, default=5, help="epochs per timed VQ-VAE run (default 5)")
    ap.add_argument("--repeat", type=int, default=3, help="timed pairs of runs (default 3)")
    ap.add_argument("--threads", default="0",
                    help="torch threads: a number, or auto (as runtime.threads: auto); default torch's own")
    ap.add_argument("--busy", type=int, default=0, help="busy processes beside the timed loops (default 0)")
    ap.add_argument("--scale", type=int, default=1, help="repeat the training chunks K times (default 1)")
    ap.add_argument("--skip-bare", action="store_true", help="time train_vqvae alone")
    ap.add_argument("--skip-loop", action="store_true")
    ap.add_argument("--skip-stages", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="g2v-bench-train-") as tmp:
        store = args.store or Path(tmp) / "artifacts"
        if not args.skip_stages:
            stage_times(store, args.overrides)
        if not args.skip_loop:
            loop_speed(store, args.overrides, args.epochs, args.repeat, args.scale, not args.skip_bare,
                       args.threads, args.busy)

if __name__ == "__main__":
    main()
