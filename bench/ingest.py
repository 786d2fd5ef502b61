"""Benchmark: reading a Trinity-size BVH, and BVH -> standardised 135-D features, beside np.loadtxt.

Generates (once, into --dir) a 36,000-frame, 69-joint BVH at 59.94 fps with Trinity-like joint names and
smooth random motion, then times each step in a fresh subprocess so that peak RSS figures do not mix.
The features path (b) calls what the preprocess stage calls, in its order and with params.yaml's defaults:
read_bvh, the joint map's rotations, resample_rotations to 20 fps, features_from_rotations, Standardiser
fit and apply. (The stage reads the values from ingest's Parquet table rather than the BVH itself.)

    python bench/ingest.py [--dir bench/.cache] [--repeat 3] [--skip-functions]

Then the stages themselves, what users wait for: the same file as a one-clip corpus (Trinity layout, no
transcript), ingest and preprocess run into a fresh store with params.yaml's defaults, each stage's duration
from its manifest (duration_s, as `g2v show` reports it) and the clip units' inside them, in MB/s of BVH.

Prints seconds (wall, best of --repeat), CPU seconds, MB/s of file bytes and peak RSS (absolute and above
the interpreter's RSS after imports), and the ratio to np.loadtxt on the same MOTION block; then
project_to_so3 on 12,012 x 15 nearly orthonormal matrices (what smoothing and generation hand it) beside
the SVD it replaces. Wall figures are only as good as the machine is idle: the load average is printed.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from g2v.motion.bvh import Joint, Skeleton, read_bvh, write_bvh  # noqa: E402
from g2v.motion.canonical import features_from_rotations  # noqa: E402
from g2v.motion.resample import resample_rotations  # noqa: E402
from g2v.motion.rotations import euler_to_matrix, project_to_so3  # noqa: E402
from g2v.motion.skeleton import guess_joint_map, resolve_joint_map  # noqa: E402
from g2v.motion.standardise import Standardiser  # noqa: E402

N_FRAMES = 36_000
FRAME_TIME = 0.016683  # 59.94 fps, as Trinity's files say
ROT = ["Zrotation", "Xrotation", "Yrotation"]


def trinity_like_skeleton() -> Skeleton:
    """69 joints named as in Trinity: trunk, arms with full hands, legs; offsets in cm."""
    joints: list[Joint] = []

    def add(name: str, parent: int, offset: tuple[float, float, float], end: tuple | None = None) -> int:
        chans = (["Xposition", "Yposition", "Zposition"] + ROT) if parent < 0 else list(ROT)
        joints.append(Joint(name, parent, np.array(offset, dtype=np.float64), chans,
                            None if end is None else np.array(end, dtype=np.float64)))
        return len(joints) - 1

    hips = add("Hips", -1, (0.0, 95.0, 0.0))
    p = hips
    for name, dy in [("Spine", 8.0), ("Spine1", 9.0), ("Spine2", 9.0), ("Spine3", 9.0)]:
        p = add(name, p, (0.0, dy, 0.0))
    spine3 = p
    neck = add("Neck", spine3, (0.0, 12.0, 1.0))
    neck1 = add("Neck1", neck, (0.0, 4.0, 0.5))
    head = add("Head", neck1, (0.0, 6.0, 1.0))
    add("HeadEnd", head, (0.0, 18.0, 0.0), end=(0.0, 2.0, 0.0))
    for side, sx in (("Right", -1.0), ("Left", 1.0)):
        sh = add(f"{side}Shoulder", spine3, (sx * 3.0, 10.0, 0.0))
        arm = add(f"{side}Arm", sh, (sx * 14.0, 0.0, 0.0))
        fore = add(f"{side}ForeArm", arm, (sx * 28.0, 0.0, 0.0))
        hand = add(f"{side}Hand", fore, (sx * 25.0, 0.0, 0.0))
        for finger, dz, n in (("Thumb", 3.0, 4), ("Index", 1.5, 4), ("Middle", 0.0, 3), ("Ring", -1.5, 3),
                              ("Pinky", -3.0, 3)):
            q = add(f"{side}InHand{finger}", hand, (sx * 3.0, 0.0, dz)) if finger != "Thumb" else hand
            for k in range(1, n + 1):
                q = add(f"{side}Hand{finger}{k}", q, (sx * 3.0, 0.0, dz if k == 1 else 0.0),
                        end=(sx * 2.0, 0.0, 0.0) if k == n else None)
    for side, sx in (("Right", -1.0), ("Left", 1.0)):
        up = add(f"{side}UpLeg", hips, (sx * 9.0, -5.0, 0.0))
        leg = add(f"{side}Leg", up, (0.0, -43.0, 0.0))
        foot = add(f"{side}Foot", leg, (0.0, -42.0, 0.0))
        fore = add(f"{side}ForeFoot", foot, (0.0, -6.0, 10.0))
        add(f"{side}ToeBase", fore, (0.0, 0.0, 5.0), end=(0.0, 0.0, 4.0))
    sk = Skeleton(joints)
    assert len(joints) == 69, len(joints)
    return sk


def smooth_motion(skeleton: Skeleton, n_frames: int, frame_time: float, seed: int = 0) -> np.ndarray:
    """Sums of a few slow sinusoids per channel: smooth, gesture-like ranges, deterministic."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) * frame_time
    C = skeleton.n_channels
    freq = rng.uniform(0.05, 1.5, (4, C))
    phase = rng.uniform(0, 2 * np.pi, (4, C))
    amp = rng.uniform(2.0, 25.0, (4, C))
    values = np.zeros((n_frames, C))
    for k in range(4):
        values += amp[k] * np.sin(2 * np.pi * freq[k] * t[:, None] + phase[k])
    root = skeleton.position_columns(0)[0]
    values[:, root] = values[:, root] * 0.2 + skeleton.joints[0].offset
    return values


def ensure_file(cache: Path) -> Path:
    cache.mkdir(parents=True, exist_ok=True)
    path = cache / "trinity_like_36000x69.bvh"
    if not path.exists():
        sk = trinity_like_skeleton()
        t0 = time.perf_counter()
        write_bvh(path, sk, FRAME_TIME, smooth_motion(sk, N_FRAMES, FRAME_TIME))
        print(f"generated {path} ({path.stat().st_size / 1e6:.1f} MB) in {time.perf_counter() - t0:.1f} s")
    return path


def motion_block_start_line(path: Path) -> int:
    """Number of lines before the first motion row (what np.loadtxt must skip)."""
    with open(path, "rb") as f:
        for n, line in enumerate(f, start=1):
            if line.startswith(b"Frame Time:"):
                return n
    raise ValueError(f"{path}: no 'Frame Time:' line")


def features(path: Path, times: dict[str, float] | None = None) -> np.ndarray:
    """The preprocess stage's path for one clip: (F', 135) standardised float32 features at 20 fps."""
    times = {} if times is None else times
    t = time.perf_counter()
    motion = read_bvh(path)
    times["read"] = time.perf_counter() - t
    t = time.perf_counter()
    names = motion.skeleton.names
    jm = resolve_joint_map(names, guess_joint_map(names))  # params.yaml's defaults: joint_map auto
    R = motion.rotations(list(jm.source))  # (F, 15, 3, 3)
    times["euler->matrix"] = time.perf_counter() - t
    t = time.perf_counter()
    R = resample_rotations(R, motion.fps, 20.0, method="interp")  # (F', 15, 3, 3)
    times["resample+project"] = time.perf_counter() - t
    t = time.perf_counter()
    x = features_from_rotations(R).astype(np.float64)  # (F', 135)
    z = Standardiser.fit(x, "paper").apply(x)  # normalisation: paper
    times["standardise"] = time.perf_counter() - t
    return z


def _nearly_orthonormal(n: int, noise: float = 1e-4, seed: int = 0) -> np.ndarray:
    """(n, 3, 3) random rotations with entry noise of the size resampling and smoothing leave."""
    rng = np.random.default_rng(seed)
    R = euler_to_matrix(rng.uniform(-180.0, 180.0, (n, 3)), "ZXY")
    return R + rng.normal(0.0, noise, R.shape)


def _svd_projection(M: np.ndarray) -> np.ndarray:
    """What project_to_so3 did before: an SVD of every matrix, det forced to +1."""
    U, _, Vt = np.linalg.svd(M)
    U[..., :, 2] *= np.sign(np.linalg.det(U @ Vt))[..., None]
    return U @ Vt


def _vm_kb(field: str) -> int:
    """A /proc/self/status figure in kB. VmHWM is this process's own peak RSS: unlike ru_maxrss it does not
    carry over the parent's peak across fork and exec."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    raise RuntimeError(f"{field} not in /proc/self/status")


def measure(kind: str, path: Path) -> dict:
    import pyarrow.csv  # noqa: F401  (imported before the baseline so it is not counted as work)
    M = _nearly_orthonormal(12_012 * 15) if kind.startswith("project") else None  # input, not work
    base_rss = _vm_kb("VmHWM") / 1024
    steps: dict[str, float] = {}
    c0 = time.process_time()
    t0 = time.perf_counter()
    if kind == "parse":
        shape = read_bvh(path).values.shape
    elif kind == "features":
        shape = features(path, steps).shape
    elif kind == "loadtxt":
        shape = np.loadtxt(path, skiprows=motion_block_start_line(path), dtype=np.float64).shape
    elif kind == "project":
        shape = project_to_so3(M).shape
    elif kind == "project_svd":
        shape = _svd_projection(M).shape
    else:
        raise ValueError(kind)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    peak = _vm_kb("VmHWM") / 1024
    return {"kind": kind, "wall_s": wall, "cpu_s": cpu, "peak_rss_mb": peak, "base_rss_mb": base_rss,
            "shape": list(shape), "steps": steps}


def run_fresh(kind: str, path: Path) -> dict:
    out = subprocess.run([sys.executable, __file__, "--measure", kind, "--file", str(path)],
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def stage_times(path: Path, repeat: int) -> None:
    """ingest + preprocess on a one-clip corpus of `path`, by their manifests' durations; best of `repeat`."""
    import shutil
    import tempfile

    from g2v.engine.runner import run_stages
    from g2v.engine.session import open_plan
    from g2v.engine.store import read_manifest

    # The modules the stages use are imported first, as the function timings above have them (scipy.signal
    # alone takes seconds to import on a loaded machine; a user pays it once per process, not per MB).
    import g2v.motion.canonical  # noqa: F401
    import g2v.motion.resample  # noqa: F401
    import g2v.perclip  # noqa: F401
    import g2v.stages.ingest  # noqa: F401
    import g2v.stages.preprocess  # noqa: F401
    mb = path.stat().st_size / 1e6
    best = None
    for _ in range(repeat):
        with tempfile.TemporaryDirectory(prefix="g2v-bench-ingest-") as tmp:
            corpus = Path(tmp) / "corpus"
            (corpus / "Motion").mkdir(parents=True)
            (corpus / "Transcripts").mkdir()
            os.link(path, corpus / "Motion" / "Recording_001.bvh") if path.stat().st_dev == Path(tmp).stat().st_dev \
                else shutil.copyfile(path, corpus / "Motion" / "Recording_001.bvh")
            plan = open_plan(REPO / "params.yaml", [f"data.corpus={corpus}", "data.layout=trinity", "data.val=0",
                                                   "data.test=0", "data.missing_transcript=warn",
                                                   "runtime.progress=false"], Path(tmp) / "artifacts",
                             until="preprocess")
            t = time.perf_counter()
            run_stages(plan)
            wall = time.perf_counter() - t
            m = {s: read_manifest(plan.store.path(s, plan.key(s))) for s in ("ingest", "preprocess")}
            units = {}
            for kind in ("ingest.clip", "preprocess.clip"):
                for art in (plan.store.root / kind).iterdir():
                    if not art.name.startswith("."):
                        units[kind] = read_manifest(art)["duration_s"]
            run = {"ingest": m["ingest"]["duration_s"], "preprocess": m["preprocess"]["duration_s"],
                   "units": units, "wall": wall}
            if best is None or run["ingest"] + run["preprocess"] < best["ingest"] + best["preprocess"]:
                best = run
    total = best["ingest"] + best["preprocess"]
    print(f"stages (manifest durations, best of {repeat}): ingest {best['ingest']:.2f} s "
          f"(its clip unit {best['units'].get('ingest.clip', 0):.2f} s), preprocess {best['preprocess']:.2f} s "
          f"(its clip unit {best['units'].get('preprocess.clip', 0):.2f} s): {mb / total:.0f} MB/s "
          f"(goal >= 150); run_stages wall {best['wall']:.2f} s with the plan's hashing; "
          f"load average {os.getloadavg()[0]:.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dir", type=Path, default=Path(__file__).resolve().parent / ".cache")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip-functions", action="store_true", help="time the stages only")
    ap.add_argument("--measure", help=argparse.SUPPRESS)
    ap.add_argument("--file", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.measure:
        print(json.dumps(measure(args.measure, args.file)))
        return
    path = ensure_file(args.dir)
    mb = path.stat().st_size / 1e6
    print(f"file: {path.name}, {mb:.1f} MB, {N_FRAMES} frames x 69 joints; best of {args.repeat}, "
          f"each run in a fresh process; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    if args.skip_functions:
        stage_times(path, args.repeat)
        return
    best: dict[str, dict] = {}
    for kind in ("parse", "features", "loadtxt"):
        runs = [run_fresh(kind, path) for _ in range(args.repeat)]
        best[kind] = min(runs, key=lambda r: r["wall_s"])
    print(f"{'step':<34}{'wall s':>8}{'cpu s':>8}{'MB/s':>8}{'peak RSS MB':>13}{'above base':>12}{'x size':>8}")
    labels = {"parse": "(a) read_bvh (bytes -> values)", "features": "(b) BVH -> 135-D features @20fps",
              "loadtxt": "np.loadtxt on the MOTION block"}
    for kind, r in best.items():
        above = r["peak_rss_mb"] - r["base_rss_mb"]
        print(f"{labels[kind]:<34}{r['wall_s']:>8.3f}{r['cpu_s']:>8.3f}{mb / r['wall_s']:>8.0f}"
              f"{r['peak_rss_mb']:>13.0f}{above:>12.0f}{above / mb:>8.2f}   shape {tuple(r['shape'])}")
    print("  (b) by step: " + ", ".join(f"{k} {v:.3f} s" for k, v in best["features"]["steps"].items()))
    lt = best["loadtxt"]["wall_s"]
    print(f"speed-up over np.loadtxt: parse {lt / best['parse']['wall_s']:.1f}x, "
          f"features end to end {lt / best['features']['wall_s']:.1f}x")
    proj = {kind: min((run_fresh(kind, path) for _ in range(args.repeat)), key=lambda r: r["wall_s"])
            for kind in ("project", "project_svd")}
    print(f"project_to_so3, 12012 x 15 matrices: {proj['project']['wall_s']:.3f} s wall "
          f"({proj['project']['cpu_s']:.3f} s cpu); SVD {proj['project_svd']['wall_s']:.3f} s "
          f"({proj['project_svd']['cpu_s']:.3f} s cpu)")
    stage_times(path, args.repeat)
    print(f"load average after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
