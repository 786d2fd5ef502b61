"""The models learn the demo corpus: what the pipeline must show on data with a known answer.

The demo corpus plants six gestures, each started by its trigger word at the word's onset, anywhere in time
(relation.json); a gesture lasts 1.2 s, so with 20-frame chunks at 20 fps it spans two or three chunks. On a
demo corpus of 12 clips of 30 s (8 training, 2 validation, the last two the test clips) with the default method
(sizes chosen from the data: 64 codes for 240 training chunks) and narrower networks, one store built once for
the module (about three minutes on one core):

- the DAE reconstructs validation frames far better than the mean frame;
- decoding a token alone (what generation does) reproduces what its chunks have in common: far below the mean
  chunk, about as well as KMeans with as many centres; the codebook rule's choice is in the manifest;
- the translator beats always predicting the most frequent token;
- the template detector finds the planted gestures at the test clips' trigger words in the proposed system's
  motion far more often than in random training chunks';
- every quantiser variant and the "without DAE" ablation train and tokenise; a codebook change reuses the
  upstream artifacts; every generated BVH reads back with the clip's duration (and Blender's importer, when
  `bpy` is installed, agrees with our FK on it); the BT baseline is trained.

Figures are printed (pytest -s); the thresholds sit well inside what was measured (see the comments).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from importlib.util import find_spec
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from g2v.engine.runner import run_stages
from g2v.engine.session import open_plan
from g2v.engine.store import read_manifest
from g2v.motion.bvh.read import read_bvh
from g2v.motion.kinematics import forward_kinematics

from blender import AXES, blender_positions, require_bpy

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "tests" / "tiny_params.yaml"

# On top of tiny_params.yaml: the default method at narrower widths, with enough data for the relation.
LEARN = [
    "data.demo.n_clips=12", "data.demo.clip_seconds=30.0", "data.val=2",
    "dae.epochs=30", "dae.batch_size=128", "dae.patience=5",
    "vqvae.hidden=64", "vqvae.latent_dim=64", "vqvae.codebook_size=auto", "vqvae.stride=auto",
    "vqvae.epochs=auto", "vqvae.batch_size=auto", "vqvae.patience=10",
    "chunk.min_words=2",
    "translator.hidden=64", "translator.token_embed=64", "translator.dropout=0.3",
    "translator.epochs=40", "translator.batch_size=32", "translator.patience=40",
]
FAST_VQ = ["vqvae.epochs=3", "vqvae.codebook_size=16", "vqvae.patience=3"]


def _run(store: Path, overrides: list[str], until: str):
    return {r.stage: r for r in run_stages(open_plan(TINY, LEARN + overrides, store, until=until))}


@dataclass
class Built:
    root: Path
    artifacts: dict[str, Path]   # stage -> its artifact directory


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Built:
    root = tmp_path_factory.mktemp("learning") / "artifacts"
    return Built(root, {s: r.path for s, r in _run(root, [], "generate").items()})


def _artifact(store: Built, stage: str) -> Path:
    return store.artifacts[stage]


def _metrics(store: Built, stage: str) -> dict:
    return read_manifest(_artifact(store, stage))["metrics"]


def _relation(store: Built) -> dict:
    return json.loads((_artifact(store, "ingest") / "relation.json").read_text())


# --- the frame and chunk autoencoders -------------------------------------------------------------------

def test_dae_beats_the_mean_frame(store):
    m = _metrics(store, "dae")
    print(f"\nDAE val MSE {m['val_mse']:.5f}, mean frame {m['mean_frame_val_mse']:.5f}, ratio {m['ratio']:.3f}")
    assert m["ratio"] < 0.3


def _kmeans_ratio(store: Built, k: int, stride: int) -> float:
    """Val MSE of the nearest of k KMeans centres of the training chunks / val MSE of the mean chunk: what a
    direct quantiser of the chunks reaches with as many codes."""
    from sklearn.cluster import KMeans

    from g2v.stages.vqvae import clip_chunks
    from g2v.tables import read_vectors

    meta, z = read_vectors(_artifact(store, "encode") / "latents.parquet", "latent")
    train = clip_chunks(meta, z, "train", 20, stride).reshape(-1, 20 * z.shape[1])
    val = clip_chunks(meta, z, "val", 20, stride).reshape(-1, 20 * z.shape[1])
    km = KMeans(n_clusters=k, n_init=3, random_state=0).fit(train)
    nearest = km.cluster_centers_[km.predict(val)]
    return float(((val - nearest) ** 2).mean() / ((val - train.mean(axis=0)) ** 2).mean())


def test_a_token_alone_decodes_to_its_gesture_not_the_mean_chunk(store):
    manifest = read_manifest(_artifact(store, "vqvae"))
    m, chosen = manifest["metrics"], manifest["chosen"]
    km = _kmeans_ratio(store, int(m["codebook_size"]), int(chosen["vqvae.stride"]["value"]))
    print(f"\nVQ-VAE: decoding the token alone / mean chunk {m['token_ratio']:.3f} (KMeans with as many "
          f"centres {km:.3f}); PPL_VQ {m['ppl_vq']:.1f}, {m['codes_used']:.0f} of {m['codebook_size']:.0f} "
          f"codes used; codebook rule: {chosen['vqvae.codebook_size']['rule']}")
    # The rule: 512 * sqrt(240 / 14640) = 65.6 -> 64 codes for the 240 non-overlapping training chunks.
    assert m["codebook_size"] == chosen["vqvae.codebook_size"]["value"] == 64
    # A token that decodes to the mean chunk scores about 1.0 here (the paper's soft mixture decoding measured
    # 0.997 on a held-out corpus). Measured 0.543 (KMeans 0.527 on the same chunks).
    assert m["token_ratio"] < 0.8 and m["token_ratio"] < 1.15 * km
    assert m["codes_used"] >= 0.75 * m["codebook_size"]


# --- the translator and generation ----------------------------------------------------------------------

def test_translator_beats_the_majority_token(store):
    m = _metrics(store, "translator")
    print(f"\ntranslator val token accuracy {m['val_token_acc']:.3f}, majority token {m['majority_acc']:.3f}, "
          f"BLEU-4 {m['val_bleu4']:.3f}")
    # Measured 0.300 against 0.036: most chunks are idle, on tokens no word predicts.
    assert m["val_token_acc"] > m["majority_acc"] + 0.05


def test_proposed_shows_the_planted_gestures_far_more_often_than_random_chunks(store):
    """On the motion itself, with the detector evaluate uses: proposed vs baseline_random."""
    from g2v.demo.relation import planted_rate
    from g2v.systems import read_system

    random_dir = _run(store.root, [], "baseline_random")["baseline_random"].path
    proposed = read_system(_artifact(store, "generate"))
    clips = sorted(proposed)
    ours = planted_rate(proposed, _relation(store), 20.0, clips)
    theirs = planted_rate(read_system(random_dir), _relation(store), 20.0, clips)
    print(f"planted-gesture rate on {ours['n_events']} trigger words: proposed {ours['rate']:.2f} "
          f"{ours['per_gesture']}, random training chunks {theirs['rate']:.2f}")
    # Measured 0.77 (17 of 22; the nod, neck and head only, 0 of 4) against 0.00.
    assert ours["n_events"] >= 15
    assert ours["rate"] >= 0.45 and ours["rate"] >= theirs["rate"] + 0.3


def test_generated_bvh_reads_back_with_the_clip_duration(store):
    clips = pd.read_parquet(_artifact(store, "ingest") / "clips.parquet").set_index("clip")
    files = sorted((_artifact(store, "generate") / "bvh").glob("*.bvh"))
    assert [f.stem for f in files] == sorted(clips.index[clips["split"] == "test"])
    for f in files:
        motion = read_bvh(f)
        assert motion.fps == pytest.approx(20.0)
        assert abs(motion.duration - float(clips.loc[f.stem, "duration"])) <= 1.0 / 20.0 + 1e-9, f.name
        assert np.isfinite(motion.values).all()


def test_generated_bvh_imports_in_blender(store):
    require_bpy()
    path = sorted((_artifact(store, "generate") / "bvh").glob("*.bvh"))[0]
    motion = read_bvh(path)
    # Blender's own importer reads the whole file and places every joint where our FK does, frame by frame.
    theirs = blender_positions(path, motion.skeleton.names, motion.n_frames)
    ours = forward_kinematics(motion.skeleton, motion.values) @ AXES.T
    np.testing.assert_allclose(theirs, ours, atol=0.1, err_msg=f"{path.name}: Blender and our FK disagree (cm)")


# --- variants and caching -------------------------------------------------------------------------------

@pytest.mark.parametrize("variant", [["vqvae.quantizer=soft"], ["vqvae.quantizer=hard"],
                                     ["vqvae.quantizer=none"], ["dae.enabled=false"]],
                         ids=["soft", "hard", "none", "no-dae"])
def test_variants_train_and_tokenise(store, variant):
    results = _run(store.root, FAST_VQ + variant, "chunk")
    assert results["vqvae"].status == "ran" and results["chunk"].status == "ran"
    upstream = ["ingest", "preprocess"] + ([] if "dae.enabled=false" in variant else ["dae", "encode"])
    assert all(results[s].status == "cached" for s in upstream), {s: results[s].status for s in upstream}
    chunks = pd.read_parquet(results["chunk"].path / "chunks.parquet")
    windows = pd.read_parquet(results["chunk"].path / "windows.parquet")
    assert len(chunks) and len(windows)
    assert chunks["token"].between(0, 15).all()
    assert all(len(t) == 6 and all(0 <= x < 16 for x in t) for t in windows["tokens"])
    assert chunks["token"].nunique() >= 3
    curve = pd.DataFrame(read_manifest(results["vqvae"].path)["tables"]["curve"])
    assert len(curve) == 3 and curve["train_recon"].iloc[-1] < curve["train_recon"].iloc[0]


def test_codebook_size_change_keeps_the_upstream_cached(store):
    before = open_plan(TINY, LEARN, store.root)
    after = open_plan(TINY, LEARN + ["vqvae.codebook_size=24"], store.root)
    for s in ("ingest", "preprocess", "dae", "encode"):
        assert after.key(s) == before.key(s) and after.store.is_complete(s, after.key(s)), s
    for s in ("vqvae", "chunk", "translator", "generate"):
        assert after.key(s) != before.key(s), s


# --- the BT baseline ------------------------------------------------------------------------------------

def test_baseline_bt_is_trained(store):
    if find_spec("g2v.stages.baseline_bt") is None:
        pytest.skip("the baseline_bt stage is not implemented yet")
    result = _run(store.root, ["baseline_bt.epochs=6", "baseline_bt.patience=6"], "baseline_bt")["baseline_bt"]
    manifest = read_manifest(result.path)
    curve = pd.DataFrame(manifest["tables"].get("curve") or pd.read_parquet(result.path / "curve.parquet"))
    m = manifest["metrics"]
    print(f"\nBT train loss {curve['train_loss'].iloc[0]:.4f} -> {curve['train_loss'].iloc[-1]:.4f} over "
          f"{len(curve)} epochs; val L1 {m['val_l1']:.4f}, mean pose {m['mean_pose_l1']:.4f}")
    assert len(curve) >= 2
    assert curve["train_loss"].iloc[-1] < 0.9 * curve["train_loss"].iloc[0]
    assert m["val_l1"] < m["mean_pose_l1"]


# --- the translator's model selection (what the translator stage relies on) ----------------------------

def _keyword_windows(n: int, seed: int) -> list:
    """Windows of 6 one-second chunks: a chunk holding "alpha" has token 1, any other a random token 2..5."""
    from g2v.models.translation import TranslatorWindow

    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        words, starts, tokens = [], [], []
        for c in range(6):
            ws = [f"w{i}" for i in rng.integers(0, 8, 2)]
            if rng.random() < 0.3:
                ws[int(rng.integers(2))] = "alpha"
            words += ws
            starts += [c + 0.2, c + 0.6]
            tokens.append(1 if "alpha" in ws else int(rng.integers(2, 6)))
        out.append(TranslatorWindow(words, starts, tokens))
    return out


@pytest.mark.parametrize("monitor", ["val_loss", "val_token_acc", "last"])
def test_translator_keeps_the_epoch_its_monitor_picks(monitor):
    from g2v.models.translator import TranslatorConfig
    from g2v.text.vocab import Vocab
    from g2v.train.translator import train_translator

    # Few windows and a high learning rate, so that the criteria pick different epochs.
    train, val = _keyword_windows(24, 0), _keyword_windows(12, 1)
    vocab = Vocab.build(w.words for w in train)
    config = TranslatorConfig(vocab_size=len(vocab), embed_dim=8, hidden=16, encoder_layers=1, n_tokens=6,
                              token_embed=8, decoder_layers=1, dropout=0.0, first_token="predict",
                              timing="relative", n_chunks=6, chunk_seconds=1.0)
    _, curve, m = train_translator(train, val, vocab, None, config, epochs=10, batch_size=4, lr=0.02,
                                   patience=None, seed=0, monitor=monitor)
    best = {"val_loss": int(curve["val_loss"].idxmin()), "val_token_acc": int(curve["val_token_acc"].idxmax()),
            "last": len(curve) - 1}[monitor]
    assert len(curve) == 10 and m["best_epoch"] == best
    # The returned model is that epoch's: it scores what the curve recorded for it.
    assert m["val_token_acc"] == pytest.approx(curve["val_token_acc"].iloc[best])
    with pytest.raises(ValueError, match="monitor"):
        train_translator(train, val, vocab, None, config, epochs=1, batch_size=8, monitor="bleu")
