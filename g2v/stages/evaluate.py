"""evaluate: objective metrics of every system on the test clips, and the report (the paper's Table I).

Reads:  ingest (clips.parquet, words.parquet, skeletons.json, relation.json for a planted corpus), preprocess
        (frames.parquet, clips.parquet, standardiser.npz, joint_map.json), dae (model.pt or disabled.json),
        vqvae (model.pt), chunk (chunks.parquet: to check the tokens), the systems generate (as "proposed"), baseline_bt, baseline_mean, baseline_random
        (poses.parquet each, g2v/systems.py), fgd_extractor (model.pt); training curves (curve.parquet) of dae,
        vqvae, translator, fgd_extractor and baseline_bt where they exist; params `evaluate`,
        `vqvae.chunk_len`.
Writes: metrics.parquet     system, metric, value, std (NaN where a metric has no spread over clips)
        metrics.json        {"metrics": {system: {metric: {"value", "std"}}}, "planted": {system: detail},
                            "info": {...}}
        histograms.parquet  system, kind (velocity | acceleration), bin_start, bin_end, count
        tokens.parquet      system, clip, chunk, token (the VQ-VAE's token of each non-overlapping chunk)
        report.md           Table I, notes, and the PNGs (and video) below by relative path
        velocity_histogram.png, acceleration_histogram.png, codebook_usage.png, training_curves.png,
        video.mp4 (video.gif when MP4 writing fails; none with `evaluate.video: false`)

Every system's motion, ground truth included, goes through the same path: rotations (F, 15, 3, 3) -> joint
positions by forward kinematics of the clip's own skeleton (g2v.motion.canonical), and rotations -> features ->
the training standardiser -> DAE encoder -> n-frame chunks -> VQ-VAE tokens. The ground truth is therefore the
reference row, as in the paper: Hellinger 0, FGD 0, diversity 0 and BLEU-4 1 by construction.
"""
from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from g2v.metrics.kinematic import histogram_edges
from g2v.metrics.systems import KINDS, SystemData, kinematic_histograms, system_metrics
from g2v.motion.canonical import canonical_positions, features_from_rotations
from g2v.motion.posture import centre_clip
from g2v.models.checkpoint import load_model
from g2v.models.dae import DAE
from g2v.models.fgd import FGDExtractor, FGDExtractorConfig, extract_features
from g2v.models.latents import encode_frames, load_frame_codec
from g2v.models.vqvae import VQVAE, VQVAEConfig, tokenize
from g2v.report.markdown import ReportInfo, report_markdown
from g2v.report.plots import plot_codebook_usage, plot_histograms, plot_training_curves
from g2v.report.style import GROUND_TRUTH
from g2v.report.tables import table1_records
from g2v.report.video import StickFigureVideo, Word, stick_bones, write_video
from g2v.systems import CorpusContext, ground_truth, load_corpus_context, read_system

# System id -> the stage whose artifact holds its motion; the ground truth comes from preprocess.
SYSTEM_STAGES = {"proposed": "generate", "baseline_bt": "baseline_bt", "baseline_mean": "baseline_mean",
                 "baseline_random": "baseline_random"}
CURVE_STAGES = ("dae", "vqvae", "translator", "fgd_extractor", "baseline_bt")
CHOSEN_STAGES = ("vqvae", "chunk", "translator")  # stages whose `auto` params the report lists
VIDEO_SYSTEMS = (GROUND_TRUTH, "proposed", "baseline_bt")


@dataclass
class TokenModels:
    codec: DAE | None    # None when the DAE is disabled (the features are the latents)
    vqvae: VQVAE
    chunk_len: int
    posture: dict        # preprocess's posture.json: every system's clips are centred as the training clips were

    @property
    def codebook_size(self) -> int:
        return int(self.vqvae.config.codebook_size)


def load_systems(ctx, corpus: CorpusContext, clips: list[str]) -> dict[str, dict[str, np.ndarray]]:
    """system id -> clip -> rotations, ground truth first; every system must have every test clip."""
    systems = {GROUND_TRUTH: ground_truth(ctx.input("preprocess"), corpus, clips)}
    for system, stage in SYSTEM_STAGES.items():
        motions = read_system(ctx.input(stage))
        missing = [c for c in clips if c not in motions]
        if missing:
            raise ValueError(f"evaluate: system {system} ({ctx.input(stage, 'poses')}) has no motion "
                             f"for test clips {missing}")
        for c in clips:
            bad = ~np.isfinite(motions[c]).all(axis=(1, 2, 3))
            if bad.any():
                raise ValueError(f"evaluate: system {system}, clip {c}: rotations are not finite from frame "
                                 f"{int(np.argmax(bad))} ({ctx.input(stage, 'poses')})")
        systems[system] = {c: motions[c] for c in clips}
    return systems


def positions_of(corpus: CorpusContext, motions: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    out = {}
    for clip, R in motions.items():
        info = corpus.clip(clip)
        out[clip], _ = canonical_positions(info.skeleton, info.joint_map, R)
    return out


def tokens_of(corpus: CorpusContext, models: TokenModels, motions: Mapping[str, np.ndarray]
              ) -> dict[str, np.ndarray]:
    """clip -> tokens of the non-overlapping n-frame chunks from frame 0 (a last partial chunk is dropped)."""
    n = models.chunk_len
    out = {}
    for clip, R in motions.items():
        x = corpus.standardiser.apply(features_from_rotations(np.asarray(R, dtype=np.float64)))
        x = centre_clip(x, models.posture["method"], int(models.posture["window_frames"]))
        z = encode_frames(models.codec, x)                                # (F, D)
        m = len(z) // n
        out[clip] = tokenize(models.vqvae, z[:m * n].reshape(m, n, z.shape[1]))  # (m,)
    return out


def system_data(corpus: CorpusContext, models: TokenModels, motions: Mapping[str, np.ndarray]) -> SystemData:
    return SystemData(dict(motions), positions_of(corpus, motions), tokens_of(corpus, models, motions))


def metrics_frame(per_system: Mapping[str, Mapping[str, tuple[float, float]]]) -> pd.DataFrame:
    rows = [{"system": s, "metric": m, "value": float(v), "std": float(sd)}
            for s, metrics in per_system.items() for m, (v, sd) in metrics.items()]
    return pd.DataFrame(rows, columns=["system", "metric", "value", "std"])


def histograms_frame(per_system: Mapping[str, Mapping[str, np.ndarray]], edges: Mapping[str, np.ndarray]
                     ) -> pd.DataFrame:
    parts = [pd.DataFrame({"system": s, "kind": kind, "bin_start": edges[kind][:-1], "bin_end": edges[kind][1:],
                           "count": counts[kind]})
             for s, counts in per_system.items() for kind in KINDS]
    return pd.concat(parts, ignore_index=True)


def tokens_frame(data: Mapping[str, SystemData]) -> pd.DataFrame:
    parts = [pd.DataFrame({"system": s, "clip": clip, "chunk": np.arange(len(t), dtype=np.int32), "token": t})
             for s, d in data.items() for clip, t in d.tokens.items()]
    return pd.concat(parts, ignore_index=True)


def token_agreement(chunks: pd.DataFrame, truth_tokens: Mapping[str, np.ndarray]) -> float:
    """Share of the test chunks whose token, recomputed here from the ground truth's rotations, equals the one
    the chunk stage found from the encoded frames: a check that both paths to the tokens agree (they differ
    only by float rounding through the standardiser)."""
    same = total = 0
    for clip, t in truth_tokens.items():
        theirs = chunks[(chunks["clip"] == clip) & ~chunks["mirrored"].astype(bool)].sort_values("chunk")
        k = min(len(t), len(theirs))
        same += int((theirs["token"].to_numpy()[:k] == t[:k]).sum())
        total += k
    return same / total if total else math.nan


def _json_number(v: float) -> float | None:
    return None if isinstance(v, float) and math.isnan(v) else v


def training_curves(ctx) -> dict[str, pd.DataFrame]:
    curves = {}
    for stage in CURVE_STAGES:
        path = ctx.input(stage, "curve")
        if path.is_file():
            curves[stage] = pd.read_parquet(path)
    return curves


def clip_words(words: pd.DataFrame, clip: str) -> list[Word]:
    rows = words[words["clip"] == clip].sort_values("start")
    return [Word(str(r.word), float(r.start), float(r.end)) for r in rows.itertuples(index=False)]


def make_video(ctx, corpus: CorpusContext, data: Mapping[str, SystemData], clip: str, seconds: float,
               words: pd.DataFrame) -> Path:
    info = corpus.clip(clip)
    bones = stick_bones(info.skeleton, info.joint_map, corpus.positions_joints)
    panels = {s: data[s].positions[clip] for s in VIDEO_SYSTEMS if s in data}
    video = StickFigureVideo(panels, bones, corpus.fps, positions_joints=corpus.positions_joints,
                             words=clip_words(words, clip), title=f"{clip}, front view", seconds=seconds)
    # The stem: write_video adds .mp4, or .gif where MP4 writing fails (both declared, optional).
    return write_video(video, ctx.output("video").with_suffix(""), log=ctx.log)


def _video_clip(p: dict, clips: list[str]) -> str:
    wanted = str(p.get("video_clip") or "")
    if not wanted:
        return clips[0]
    if wanted not in clips:
        raise ValueError(f"evaluate.video_clip: {wanted!r} is not a test clip ({', '.join(clips)})")
    return wanted


def run(ctx) -> dict:
    p = ctx.params["evaluate"]
    n = int(ctx.params["vqvae"]["chunk_len"])
    ingest = ctx.input("ingest")
    corpus = load_corpus_context(ingest, ctx.input("preprocess"))
    clips = corpus.test_clips()
    if not clips:
        raise ValueError("evaluate: the corpus has no test clips (data.test)")
    fps = corpus.fps
    relation_path = ctx.input("ingest", "relation")
    relation = json.loads(relation_path.read_text()) if relation_path.is_file() else None

    models = TokenModels(load_frame_codec(ctx.input("dae")),
                         load_model(ctx.input("vqvae", "model"), VQVAE, VQVAEConfig), n,
                         json.loads((ctx.input("preprocess", "posture")).read_text()))
    if models.vqvae.config.chunk_len != n:
        raise ValueError(f"evaluate: the VQ-VAE was trained on {models.vqvae.config.chunk_len}-frame chunks, "
                         f"vqvae.chunk_len is {n}")
    extractor = load_model(ctx.input("fgd_extractor", "model"), FGDExtractor, FGDExtractorConfig)
    bin_width = float(p["hist_bin_width"])
    max_values = {"velocity": float(p["hist_max_velocity"]), "acceleration": float(p["hist_max_acceleration"])}
    edges = {k: histogram_edges(bin_width, max_values[k]) for k in KINDS}

    data = {s: system_data(corpus, models, m) for s, m in load_systems(ctx, corpus, clips).items()}
    truth = data[GROUND_TRUTH]
    stride = int(p["fgd_stride"])
    features = {s: extract_features(extractor, [d.positions[c] for c in clips], stride=stride)
                for s, d in data.items()}
    truth_counts, _ = kinematic_histograms(truth.positions, fps, bin_width, max_values)
    per_system, hists, planted = {}, {}, {}
    for s, d in data.items():
        per_system[s], hists[s], planted[s] = system_metrics(
            d, truth, fps=fps, bin_width=bin_width, max_values=max_values, truth_counts=truth_counts,
            fgd_features=features[s], truth_features=features[GROUND_TRUTH], codebook_size=models.codebook_size,
            relation=relation, clips=clips)
        ctx.log(f"{s}: FGD {per_system[s]['fgd'][0]:.3f}, PPL {per_system[s]['ppl_mt'][0]:.1f}")

    metrics = metrics_frame(per_system)
    metrics.to_parquet(ctx.output("metrics"), index=False)
    histograms_frame(hists, edges).to_parquet(ctx.output("histograms"), index=False)
    tokens_frame(data).to_parquet(ctx.output("tokens"), index=False)

    figures = {
        "velocity": plot_histograms({s: h["velocity"] for s, h in hists.items()}, edges["velocity"],
                                    ctx.output("velocity_histogram"), title="Joint speed on the test clips",
                                    xlabel="speed (cm/s)"),
        "acceleration": plot_histograms({s: h["acceleration"] for s, h in hists.items()}, edges["acceleration"],
                                        ctx.output("acceleration_histogram"),
                                        title="Joint acceleration on the test clips",
                                        xlabel="acceleration (cm/s²)"),
        "codebook": plot_codebook_usage({s: np.concatenate([data[s].tokens[c] for c in clips])
                                         for s in (GROUND_TRUTH, "proposed")},
                                        models.codebook_size, ctx.output("codebook_usage")),
    }
    curves = training_curves(ctx)
    if curves:
        figures["curves"] = plot_training_curves(curves, ctx.output("training_curves"))
    video = None
    if p["video"]:
        clip = _video_clip(p, clips)
        video = make_video(ctx, corpus, data, clip, float(p["video_seconds"]),
                           pd.read_parquet(ctx.input("ingest", "words")))
        ctx.log(f"video of {clip}: {video.name}")

    agreement = token_agreement(pd.read_parquet(ctx.input("chunk", "chunks")), truth.tokens)
    ctx.log(f"ground-truth tokens agree with the chunk stage's on {100 * agreement:.1f} % of test chunks")
    info = ReportInfo(clips=clips, seconds=float(sum(len(truth.rotations[c]) for c in clips) / fps), fps=fps,
                      chunk_len=n, codebook_size=models.codebook_size, bin_width=bin_width,
                      max_values=max_values, fgd_window=extractor.config.window, fgd_stride=stride,
                      fgd_windows=int(len(features[GROUND_TRUTH])), dae=models.codec is not None,
                      curve_stages=list(curves), truth_token_agreement=agreement)
    chosen = {stage: ctx.input_manifest(stage).get("chosen") or {} for stage in CHOSEN_STAGES}
    markdown = report_markdown(metrics, info, figures={k: v.name for k, v in figures.items()},
                               video=None if video is None else video.name,
                               planted=planted if relation is not None else None,
                               chosen={s: c for s, c in chosen.items() if c})
    ctx.output("report").write_text(markdown, encoding="utf-8")
    ctx.output("metrics_json").write_text(json.dumps({
        "metrics": {s: {m: {"value": _json_number(v), "std": _json_number(sd)} for m, (v, sd) in ms.items()}
                    for s, ms in per_system.items()},
        "planted": planted if relation is not None else {},
        "chosen": chosen,
        "info": info.as_dict(),
    }, indent=1), encoding="utf-8")
    ctx.table("table1", table1_records(metrics))
    ctx.report("report", markdown)
    return {f"{r.system}.{r.metric}": _json_number(float(r.value)) for r in metrics.itertuples(index=False)}
