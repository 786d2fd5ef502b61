"""The rule of every key in params.yaml, one line each, and the few checks that span several keys.

A key missing here, or a rule for a key params.yaml lacks, fails tests/test_params.py. A new key is one line:
    "vqvae.codebook_size": AutoOr(Int(min=1)),
    "generate.decoder": Choice("vqvae", "retrieval"),
"""
from __future__ import annotations

from typing import Callable, NamedTuple

from g2v.paramrules import (AutoOr, Bool, Choice, CountOrNames, Float, Int, JointMap, Nullable, OddOrOff, OneOf,
                            Options, Pattern, Rule, Str, WordVectors)

SEED = Int(min=0)
POSITIVE = Int(min=1)
LR = Float(above=0)
RATE = Float(min=0, below=1)            # dropout-like probabilities
WEIGHT = Float(min=0)
PATIENCE = Nullable(Int(min=1), "never stop early")
POLICY = Choice("error", "warn")

RULES: dict[str, Rule] = {
    "data.corpus": Str(),
    "data.layout": Choice("auto", "trinity", "genea2022", "beat"),
    "data.motion_glob": Str(),
    "data.transcript_glob": Str(),
    "data.transcript_format": Choice("auto", "google", "tsv", "textgrid", "gentle"),
    "data.val": CountOrNames(),
    "data.test": CountOrNames(),
    "data.missing_transcript": POLICY,
    "data.transcript_overrun": POLICY,
    "data.demo.n_clips": POSITIVE,
    "data.demo.clip_seconds": Float(min=3.0),   # room for one planted gesture of 1 s (g2v/demo/corpus.py)
    "data.demo.spec": Choice("trinity", "studio"),
    "data.demo.fps": AutoOr(Float(above=0)),
    "data.demo.seed": SEED,
    "data.demo.variability": Float(min=0),

    "preprocess.fps": POSITIVE,
    "preprocess.resample": Choice("interp", "nth"),
    "preprocess.joint_map": Choice("auto", "trinity", "twh", "beat", "cmu", "custom"),
    "preprocess.custom_joint_map": JointMap(),
    "preprocess.mirror": Bool(),
    "preprocess.mirror_axis": Choice("x", "y", "z"),
    "preprocess.normalisation": Choice("paper", "released"),
    "preprocess.posture": Choice("clip", "moving", "none"),
    "preprocess.posture_seconds": Float(above=0),

    "dae.enabled": Bool(),
    "dae.latent_dim": POSITIVE,
    "dae.activation": Choice("tanh", "relu"),
    "dae.noise": Choice("gaussian", "dropout"),
    "dae.noise_rho": WEIGHT,
    "dae.dropout": RATE,
    "dae.lr": LR,
    "dae.epochs": POSITIVE,
    "dae.batch_size": POSITIVE,
    "dae.patience": PATIENCE,
    "dae.seed": SEED,

    "encode.batch_size": POSITIVE,

    "vqvae.chunk_len": POSITIVE,
    "vqvae.stride": AutoOr(POSITIVE),
    "vqvae.hidden": POSITIVE,
    "vqvae.latent_dim": POSITIVE,
    "vqvae.codebook_size": AutoOr(POSITIVE),
    "vqvae.quantizer": Choice("soft", "hard", "none"),
    "vqvae.beta": WEIGHT,
    "vqvae.kl_weight": WEIGHT,
    "vqvae.reseed_dead_codes": Bool(),
    "vqvae.soft_decode": Choice("code", "mixture"),
    "vqvae.soft_codebook_loss": Choice("expected", "mixture"),
    "vqvae.anneal_to": Float(min=1),
    "vqvae.assign": Choice("decoded", "encoder"),
    "vqvae.velocity_weight": WEIGHT,
    "vqvae.lr": LR,
    "vqvae.epochs": AutoOr(POSITIVE),
    "vqvae.batch_size": AutoOr(POSITIVE),
    "vqvae.patience": PATIENCE,
    "vqvae.seed": SEED,

    "chunk.window_frames": POSITIVE,
    "chunk.window_stride": AutoOr(POSITIVE),
    "chunk.min_words": Int(min=0),

    "translator.embedding": WordVectors(),
    "translator.finetune_embeddings": Bool(),
    "translator.hidden": POSITIVE,
    "translator.encoder_layers": POSITIVE,
    "translator.decoder_layers": POSITIVE,
    "translator.token_embed": POSITIVE,
    "translator.dropout": RATE,
    "translator.first_token": Choice("predict", "given"),
    "translator.timing": Choice("relative", "chunk", "none"),
    "translator.teacher_forcing": Float(min=0, max=1),
    "translator.target_smoothing": RATE,
    "translator.monitor": Choice("val_token_acc", "val_loss", "last"),
    "translator.lr": LR,
    "translator.epochs": AutoOr(POSITIVE),
    "translator.batch_size": POSITIVE,
    "translator.patience": PATIENCE,
    "translator.min_count": POSITIVE,
    "translator.seed": SEED,

    "generate.strategy": Choice("greedy", "sample"),
    # Sampling divides the logits by the temperature: far below 0.01 they overflow float32 and the sampler gets
    # NaN; that cold, sampling is greedy choice anyway (g2v serve takes the same range).
    "generate.temperature": Float(min=0.01, max=100),
    "generate.top_k": Int(min=0),
    "generate.decoder": Choice("vqvae", "retrieval"),
    "generate.boundary_frames": Int(min=0),
    "generate.savgol_window": OddOrOff(),
    "generate.savgol_order": Int(min=0),
    "generate.speaking_rate": Float(above=0),
    "generate.seed": SEED,

    "baseline_bt.embedding": WordVectors(),
    "baseline_bt.finetune_embeddings": Bool(),
    "baseline_bt.window": Int(min=2),
    "baseline_bt.seed_frames": POSITIVE,
    "baseline_bt.stride": POSITIVE,
    "baseline_bt.hidden": POSITIVE,
    "baseline_bt.encoder_layers": POSITIVE,
    "baseline_bt.decoder_layers": POSITIVE,
    "baseline_bt.dropout": RATE,
    "baseline_bt.lr": LR,
    "baseline_bt.epochs": POSITIVE,
    "baseline_bt.batch_size": POSITIVE,
    "baseline_bt.patience": PATIENCE,
    "baseline_bt.l1_weight": WEIGHT,
    "baseline_bt.continuity_weight": WEIGHT,
    "baseline_bt.variance_weight": WEIGHT,
    "baseline_bt.continuity": Choice("velocity", "smoothness"),
    "baseline_bt.savgol_window": OddOrOff(),
    "baseline_bt.savgol_order": Int(min=0),
    "baseline_bt.seed": SEED,

    "baseline_random.seed": SEED,

    "fgd_extractor.window": Int(min=2),
    "fgd_extractor.stride": POSITIVE,
    "fgd_extractor.feature_dim": POSITIVE,
    "fgd_extractor.lr": LR,
    "fgd_extractor.epochs": POSITIVE,
    "fgd_extractor.batch_size": Int(min=2),     # batch norm needs two windows per batch
    "fgd_extractor.seed": SEED,

    "evaluate.hist_bin_width": Float(above=0),
    "evaluate.hist_max_velocity": Float(above=0),
    "evaluate.hist_max_acceleration": Float(above=0),
    "evaluate.fgd_stride": POSITIVE,
    "evaluate.video": Bool(),
    "evaluate.video_seconds": POSITIVE,
    "evaluate.video_clip": Str(),

    "runtime.device": OneOf(Choice("cpu", "cuda", "auto"), Pattern(r"cuda:\d+", "cuda:N", "cuda:0")),
    "runtime.threads": AutoOr(Int(min=1)),
    "runtime.executor": Choice("local", "dask"),
    "runtime.dask_address": OneOf(Choice(""), Pattern(r"(tcp|tls|inproc|ucx)://\S+", "tcp://host:port", "tcp://127.0.0.1:8786")),
    "runtime.progress": Bool(),
    "runtime.max_generate_seconds": Float(above=0),
    "runtime.storage_options": Options(),
    "runtime.lease_seconds": Float(min=1),
}


class Problem(NamedTuple):
    key: str
    why: str
    nearest: object = None


def _numbers(*values: object) -> bool:
    """Cross checks compare numbers; a key set to auto (its stage decides) has nothing to compare yet."""
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _savgol(section: str) -> Callable[[dict], list[Problem]]:
    def check(p: dict) -> list[Problem]:
        window, order = p[section]["savgol_window"], p[section]["savgol_order"]
        if _numbers(window, order) and window and order >= window:
            return [Problem(f"{section}.savgol_order", f"must be less than {section}.savgol_window ({window})",
                            window - 1)]
        return []
    return check


def _bt_stride(p: dict) -> list[Problem]:
    b = p["baseline_bt"]
    out: list[Problem] = []
    if not _numbers(b["window"], b["seed_frames"], b["stride"]):
        return out
    if b["seed_frames"] >= b["window"]:
        out.append(Problem("baseline_bt.seed_frames", f"must be less than baseline_bt.window ({b['window']})",
                           b["window"] - 1))
    elif b["stride"] != b["window"] - b["seed_frames"]:
        # Generation overlaps consecutive windows by exactly the seed frames, so the stride is not free.
        out.append(Problem("baseline_bt.stride", f"must equal baseline_bt.window - baseline_bt.seed_frames "
                           f"({b['window']} - {b['seed_frames']})", b["window"] - b["seed_frames"]))
    return out


def _chunks_fit(p: dict) -> list[Problem]:
    n, out = p["vqvae"]["chunk_len"], []
    W, m = p["chunk"]["window_frames"], p["generate"]["boundary_frames"]
    if not _numbers(n, W, m):
        return out
    if W % n:
        out.append(Problem("chunk.window_frames", f"must be a multiple of vqvae.chunk_len ({n})",
                           max(n, round(W / n) * n)))
    if m and 2 * m >= n:
        # Neighbouring seams' blends must leave a frame between them (g2v.motion.smooth.blend_boundaries).
        out.append(Problem("generate.boundary_frames", f"must be less than half of vqvae.chunk_len ({n})",
                           (n - 1) // 2))
    return out


def _whole_bins(p: dict) -> list[Problem]:
    """GENEA's histograms end on an edge: each maximum must be a whole number of bins."""
    e = p["evaluate"]
    width = e["hist_bin_width"]
    if not _numbers(width, e["hist_max_velocity"], e["hist_max_acceleration"]):
        return []
    for key in ("hist_max_velocity", "hist_max_acceleration"):
        bins = round(e[key] / width)
        if bins < 1 or abs(bins * width - e[key]) > 1e-9 * max(1.0, e[key]):
            return [Problem("evaluate.hist_bin_width", f"must divide evaluate.{key} ({e[key]}) into whole bins",
                            round(e[key] / max(1, bins), 6))]
    return []


CROSS_CHECKS: tuple[Callable[[dict], list[Problem]], ...] = (
    _savgol("generate"), _savgol("baseline_bt"), _bt_stride, _chunks_fit, _whole_bins)
