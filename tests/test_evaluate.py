"""The evaluate stage (g2v/stages/evaluate.py) and the fgd_extractor stage on the tiny pipeline.

Two levels:
- with systems made up here from the real test motion (an exact copy of the ground truth, a smoothed copy, the
  mean pose, frozen clips), written with g2v.systems.write_system and evaluated by calling the stage's `run`
  on the built store's artifacts: known answers (a copy of the truth scores like the truth, the mean pose has
  zero jerk and one token);
- end to end through the engine, once every input of evaluate is implemented (skipped before): every system x
  metric present, the reference row, images valid, and a histogram parameter reruns evaluate alone.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from g2v.engine.runner import StageContext
from g2v.params import load_params
from g2v.stages import evaluate
from g2v.systems import ground_truth, load_corpus_context, write_system

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "tests" / "tiny_params.yaml"
UPSTREAM = ("ingest", "preprocess", "dae", "vqvae", "chunk", "translator", "fgd_extractor")
TABLE_METRICS = {"jerk", "acceleration", "hellinger_velocity", "hellinger_acceleration", "fgd", "ppl_mt",
                 "diversity", "bleu4", "planted_rate"}
PNGS = ("velocity_histogram.png", "acceleration_histogram.png", "codebook_usage.png", "training_curves.png")


def _latest(store: Path, stage: str) -> Path:
    path = store / "latest" / stage
    if not path.exists():
        pytest.skip(f"stage {stage} is not in the built store yet")
    return path.resolve()


def _smooth(R: np.ndarray, k: int = 9) -> np.ndarray:
    """Moving average of the matrices over k frames (edges held), projected back near SO(3) by SVD."""
    pad = np.concatenate([R[:1].repeat(k // 2, 0), R, R[-1:].repeat(k // 2, 0)])
    avg = np.stack([pad[i:i + len(R)] for i in range(k)]).mean(axis=0)
    u, _, vt = np.linalg.svd(avg)
    return u @ vt


def _fake_systems(root: Path, corpus, truth: dict[str, np.ndarray]) -> dict[str, Path]:
    """proposed = the truth exactly; BT = smoothed truth; mean = the clips' mean pose held; random = frozen on
    each clip's first frame for its first half, then the truth (a crude but fully known system)."""
    mean_pose = np.concatenate(list(truth.values())).mean(axis=0)
    u, _, vt = np.linalg.svd(mean_pose)
    mean_pose = u @ vt
    made = {
        "generate": truth,
        "baseline_bt": {c: _smooth(R) for c, R in truth.items()},
        "baseline_mean": {c: np.broadcast_to(mean_pose, R.shape).copy() for c, R in truth.items()},
        "baseline_random": {c: np.concatenate([R[:1].repeat(len(R) // 2, 0), R[len(R) // 2:]])
                            for c, R in truth.items()},
    }
    dirs = {}
    for stage, motions in made.items():
        d = root / stage
        write_system(d, stage, motions, corpus, corpus.fps)
        dirs[stage] = d
    return dirs


@pytest.fixture(scope="module")
def faked(built_store, tmp_path_factory):
    """Evaluate run by hand on the built store's upstream artifacts and the made-up systems (video on, 1 s)."""
    inputs = {s: _latest(built_store, s) for s in UPSTREAM}
    corpus = load_corpus_context(inputs["ingest"], inputs["preprocess"])
    clips = corpus.test_clips()
    truth = ground_truth(inputs["preprocess"], corpus, clips)
    root = tmp_path_factory.mktemp("evaluate")
    inputs.update(_fake_systems(root / "systems", corpus, truth))
    params = load_params(TINY, ["evaluate.video=true", "evaluate.video_seconds=1"])
    out = root / "out"
    out.mkdir()
    ctx = StageContext(stage="evaluate", key="test", params={"evaluate": params["evaluate"],
                                                             "vqvae": {"chunk_len": params["vqvae"]["chunk_len"]}},
                       inputs=inputs, out=out, runtime={"progress": False})
    flat = evaluate.run(ctx)
    return {"out": out, "ctx": ctx, "flat": flat, "clips": clips,
            "metrics": pd.read_parquet(out / "metrics.parquet")}


def _value(metrics: pd.DataFrame, system: str, metric: str) -> float:
    row = metrics[(metrics["system"] == system) & (metrics["metric"] == metric)]
    assert len(row) == 1, (system, metric)
    return float(row["value"].iloc[0])


def test_every_system_has_every_metric(faked):
    m = faked["metrics"]
    systems = ["ground_truth", "proposed", "baseline_bt", "baseline_mean", "baseline_random"]
    assert list(dict.fromkeys(m["system"])) == systems
    per = m.groupby("system")["metric"].apply(set)
    for s in systems:
        assert TABLE_METRICS <= per[s], s
        assert per[s] == per["ground_truth"]
    assert faked["flat"]["ground_truth.fgd"] == _value(m, "ground_truth", "fgd")


def test_reference_row_and_exact_copy(faked):
    m = faked["metrics"]
    # The reference row: 0 / 1 by construction.
    for metric in ("hellinger_velocity", "hellinger_acceleration", "diversity"):
        assert _value(m, "ground_truth", metric) == 0.0, metric
    assert _value(m, "ground_truth", "fgd") == pytest.approx(0.0, abs=1e-9)
    assert _value(m, "ground_truth", "bleu4") == 1.0
    # The proposed system here is the truth itself, stored as float32 in poses.parquet: the rounding moves a
    # few joint-frames across a bin edge (Hellinger is a square root, so ~1e-6 of mass shows as ~1e-3).
    assert _value(m, "proposed", "hellinger_velocity") < 0.01
    assert _value(m, "proposed", "hellinger_acceleration") < 0.01
    assert _value(m, "proposed", "fgd") == pytest.approx(0.0, abs=1e-6)
    assert _value(m, "proposed", "diversity") == 0.0 and _value(m, "proposed", "bleu4") == 1.0
    assert _value(m, "proposed", "jerk") == pytest.approx(_value(m, "ground_truth", "jerk"), rel=1e-4)
    assert _value(m, "proposed", "planted_rate") == _value(m, "ground_truth", "planted_rate") == 1.0


def test_known_answers_of_the_made_up_baselines(faked):
    m = faked["metrics"]
    # A held pose does not move: no jerk, no acceleration, one token for every chunk.
    assert _value(m, "baseline_mean", "jerk") == pytest.approx(0.0, abs=1e-6)
    assert _value(m, "baseline_mean", "acceleration") == pytest.approx(0.0, abs=1e-6)
    assert _value(m, "baseline_mean", "ppl_mt") == pytest.approx(1.0)
    assert _value(m, "baseline_mean", "codes_used") == 1.0
    assert _value(m, "baseline_mean", "planted_rate") == 0.0
    # Smoothing lowers jerk and moves the histograms away from the truth's.
    assert _value(m, "baseline_bt", "jerk") < 0.5 * _value(m, "ground_truth", "jerk")
    assert _value(m, "baseline_bt", "hellinger_acceleration") > 0.05
    assert _value(m, "baseline_mean", "fgd") > _value(m, "baseline_bt", "fgd") > 0
    # Frozen for half of each clip: about half the chunks differ from the truth's.
    assert 0 < _value(m, "baseline_random", "bleu4") < 1
    assert (m["value"].drop(m.index[m["metric"] == "planted_rate"]).notna()).all()


def test_outputs_written(faked):
    out = faked["out"]
    for name in PNGS:
        with Image.open(out / name) as img:
            img.verify()
        with Image.open(out / name) as img:
            assert img.format == "PNG" and img.width > 300 and img.height > 200
    video = out / "video.mp4"
    assert video.is_file() and video.stat().st_size > 1000
    import imageio_ffmpeg
    reader = imageio_ffmpeg.read_frames(str(video))
    meta = next(reader)
    frames = list(reader)
    assert meta["size"] == (960, 480) and len(frames) == 20  # evaluate.video_seconds 1 at 20 fps
    report = (out / "report.md").read_text()
    for name in PNGS + ("video.mp4",):
        assert f"({name})" in report
    assert "| Ground truth |" in report and "| Gesture2Vec (proposed) |" in report
    doc = json.loads((out / "metrics.json").read_text())
    assert set(doc["metrics"]) == set(faked["metrics"]["system"])
    assert doc["planted"]["ground_truth"]["n_events"] > 0
    # Tokens recomputed from the truth's rotations match the chunk stage's (float rounding aside).
    assert doc["info"]["truth_token_agreement"] >= 0.9
    hist = pd.read_parquet(out / "histograms.parquet")
    assert set(hist["kind"]) == {"velocity", "acceleration"}
    assert len(hist[(hist["system"] == "ground_truth") & (hist["kind"] == "velocity")]) == 59
    tokens = pd.read_parquet(out / "tokens.parquet")
    n = load_params(TINY)["vqvae"]["chunk_len"]
    gt = tokens[tokens["system"] == "ground_truth"]
    assert len(gt) == sum(240 // n for _ in faked["clips"])  # tiny clips: 12 s at 20 fps
    names = [n for n, _ in faked["ctx"].tables]
    assert "table1" in names and [n for n, _ in faked["ctx"].markdown] == ["report"]


def test_missing_test_clip_is_named(faked, tmp_path):
    ctx = faked["ctx"]
    bad = tmp_path / "bt"
    corpus = load_corpus_context(ctx.input("ingest"), ctx.input("preprocess"))
    clips = corpus.test_clips()
    truth = ground_truth(ctx.input("preprocess"), corpus, clips[:1])
    write_system(bad, "baseline_bt", truth, corpus, corpus.fps)
    out = tmp_path / "out"
    out.mkdir()
    broken = StageContext(stage="evaluate", key="x", params=ctx.params, inputs={**ctx.inputs, "baseline_bt": bad},
                          out=out, runtime=ctx.runtime)
    with pytest.raises(ValueError, match=rf"baseline_bt .*{clips[1]}"):
        evaluate.run(broken)


def test_real_corpus_without_relation_and_finer_bins(faked, tmp_path):
    """Without relation.json (any real corpus) there is no planted rate; bins of 0.5 give 118 bins."""
    import shutil
    ctx = faked["ctx"]
    ingest = tmp_path / "ingest"
    shutil.copytree(ctx.input("ingest"), ingest, ignore=shutil.ignore_patterns("relation.json", "demo_corpus"))
    out = tmp_path / "out"
    out.mkdir()
    params = {**ctx.params, "evaluate": {**ctx.params["evaluate"], "hist_bin_width": 0.5, "video": False}}
    run = StageContext(stage="evaluate", key="x", params=params, inputs={**ctx.inputs, "ingest": ingest}, out=out,
                       runtime=ctx.runtime)
    evaluate.run(run)
    m = pd.read_parquet(out / "metrics.parquet")
    assert "planted_rate" not in set(m["metric"])
    assert set(faked["metrics"]["metric"]) - set(m["metric"]) == {"planted_rate"}
    hist = pd.read_parquet(out / "histograms.parquet")
    assert len(hist[(hist["system"] == "ground_truth") & (hist["kind"] == "acceleration")]) == 118
    report = (out / "report.md").read_text()
    assert "Planted" not in report and "video" not in report.lower()
    assert not any(out.glob("video.*"))


def test_fgd_extractor_artifact(built_store):
    d = _latest(built_store, "fgd_extractor")
    from g2v.models.checkpoint import load_model
    from g2v.models.fgd import FGDExtractor, FGDExtractorConfig
    model = load_model(d / "model.pt", FGDExtractor, FGDExtractorConfig)
    manifest = json.loads((d / "manifest.json").read_text())
    curve = pd.read_parquet(d / "curve.parquet")
    params = load_params(TINY)["fgd_extractor"]
    assert len(curve) == params["epochs"] and list(curve.columns) == ["epoch", "train_loss", "val_loss"]
    assert model.config.window == params["window"] and model.config.n_joints == 15
    # Tiny corpus: one 240-frame training clip -> 1 + (240 - 30) // 10 windows.
    assert manifest["metrics"]["n_train_windows"] == 1 + (240 - params["window"]) // params["stride"]
    assert math.isfinite(manifest["metrics"]["best_val_loss"])


# End to end through the engine: needs every input of evaluate implemented.

def _evaluate_artifact(store: Path) -> Path:
    path = store / "latest" / "evaluate"
    if not path.exists():
        pytest.skip("evaluate is not in the pipeline yet (some of its inputs are not implemented)")
    return path.resolve()


def test_end_to_end_evaluate(built_store):
    d = _evaluate_artifact(built_store)
    m = pd.read_parquet(d / "metrics.parquet")
    for s in ("ground_truth", "proposed", "baseline_bt", "baseline_mean", "baseline_random"):
        assert TABLE_METRICS <= set(m.loc[m["system"] == s, "metric"]), s
    assert _value(m, "ground_truth", "hellinger_velocity") == pytest.approx(0.0, abs=1e-7)
    assert _value(m, "ground_truth", "hellinger_acceleration") == pytest.approx(0.0, abs=1e-7)
    assert _value(m, "ground_truth", "fgd") == pytest.approx(0.0, abs=1e-6)
    for name in PNGS:
        with Image.open(d / name) as img:
            assert img.format == "PNG"
    assert not (d / "video.mp4").exists()  # tiny_params: evaluate.video false


def test_hist_bin_width_reruns_only_evaluate(built_store, store_copy):
    _evaluate_artifact(built_store)
    from g2v.engine.plan import status
    from g2v.engine.session import open_plan
    base = open_plan(TINY, [], store_copy)
    changed = open_plan(TINY, ["evaluate.hist_bin_width=0.5"], store_copy)
    assert [s for s in base.order if base.key(s) != changed.key(s)] == ["evaluate"]
    # Against what the store holds: evaluate becomes stale, for that param. (Compared with the unchanged plan's
    # status, so that code edited since the store was built does not count.)
    stale_base = {r["stage"] for r in status(base) if not r["up_to_date"]}
    rows = {r["stage"]: r for r in status(changed)}
    stale = {s for s, r in rows.items() if not r["up_to_date"]}
    assert "evaluate" in stale and stale - stale_base <= {"evaluate"}
    assert any("evaluate.hist_bin_width: 1.0 -> 0.5" in r for r in rows["evaluate"]["reasons"])


def test_a_planted_corpus_folder_is_evaluated_like_the_built_in_demo(faked, tmp_path):
    """A planted corpus written to a folder (as bench/quality.py does) brings its relation.json through ingest to
    evaluate: the built-in tiny demo's own files, read as a user corpus, give the same planted figures."""
    import shutil

    from g2v.engine.runner import run_stages
    from g2v.engine.session import open_plan

    ctx = faked["ctx"]
    corpus = tmp_path / "corpus"
    shutil.copytree(ctx.input("ingest") / "demo_corpus", corpus)
    plan = open_plan(TINY, [f"data.corpus={corpus}"], tmp_path / "store", until="preprocess")
    run_stages(plan)
    ingest, preprocess = (plan.store.path(s, plan.key(s)) for s in ("ingest", "preprocess"))
    assert (ingest / "relation.json").read_bytes() == (ctx.input("ingest") / "relation.json").read_bytes()
    assert not (ingest / "demo_corpus").exists()
    out = tmp_path / "out"
    out.mkdir()
    params = {**ctx.params, "evaluate": {**ctx.params["evaluate"], "video": False}}
    run = StageContext(stage="evaluate", key="x", params=params,
                       inputs={**ctx.inputs, "ingest": ingest, "preprocess": preprocess}, out=out, runtime=ctx.runtime)
    evaluate.run(run)
    mine = json.loads((out / "metrics.json").read_text())["planted"]
    theirs = json.loads((faked["out"] / "metrics.json").read_text())["planted"]
    assert mine == theirs
    # The made-up proposed system is the truth itself: the planted gestures are all there.
    assert mine["ground_truth"]["n_events"] > 0 and mine["ground_truth"]["rate"] >= 0.95
    assert mine["proposed"]["rate"] == mine["ground_truth"]["rate"]
    assert "Planted" in (out / "report.md").read_text()
