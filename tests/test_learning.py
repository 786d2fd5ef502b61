"""The models learn the demo corpus: what the pipeline must show on data with a known answer.

The demo corpus plants six gestures, each started by its trigger word at the word's onset, anywhere in time
(relation.json); a gesture lasts 1.2 s, so with 20-frame chunks at 20 fps it spans two or three chunks, and the
chunk holding most of it stands for it in the token checks below (`_event_chunk`). On a demo
corpus of 12 clips of 30 s (8 training, 2 validation, the last two the test clips) with small models and a
16-code book, one store built once for the module (about a minute on one core):

- the DAE and the VQ-VAE reconstruct validation data better than the mean frame / mean chunk (the VQ-VAE
  about as well as KMeans with as many centres), and the VQ-VAE uses its whole codebook;
- the chunks of each planted gesture fall mostly on one token, a different one per gesture (purity);
- the translator beats always predicting the most frequent token, and on the test clips' trigger words it
  generates the planted gestures' tokens far more often than chance, and the template detector finds the
  gestures in the generated motion;
- every quantiser variant and the "without DAE" ablation train and tokenise; a codebook change reuses the
  upstream artifacts; every generated BVH reads back with the clip's duration (and Blender's importer, when
  `bpy` is installed, agrees with our FK on it); the BT baseline is trained.

The settings that make the relation learnable at this size (a small codebook, non-overlapping training chunks,
word chunk ids, free-running training, dropout) are the test's own overrides. Figures are printed (pytest -s);
the thresholds sit inside what three seeds gave (corpus seed and model seeds varied; see the comments).
"""
from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass
from importlib.util import find_spec
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from g2v.engine.runner import run_stages
from g2v.engine.session import open_plan
from g2v.engine.store import read_manifest
from g2v.motion.bvh import read_bvh
from g2v.motion.kinematics import forward_kinematics

from blender import AXES, blender_positions, require_bpy

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "tests" / "tiny_params.yaml"

# On top of tiny_params.yaml: enough data and epochs for the relation to be learnable, still about a minute.
LEARN = [
    "data.demo.n_clips=12", "data.demo.clip_seconds=30.0", "data.val=2",
    "dae.epochs=30", "dae.batch_size=128", "dae.patience=5",
    "vqvae.hidden=32", "vqvae.latent_dim=64", "vqvae.codebook_size=16", "vqvae.stride=20",
    "vqvae.epochs=60", "vqvae.batch_size=16", "vqvae.patience=15", "vqvae.lr=0.003",
    "chunk.min_words=2",
    "translator.hidden=32", "translator.token_embed=32", "translator.dropout=0.5",
    "translator.word_chunk_index=true", "translator.teacher_forcing=0.0",
    "translator.epochs=80", "translator.batch_size=16", "translator.patience=40", "translator.lr=0.002",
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


def _event_chunk(start: float, end: float, fps: float, n: int) -> int:
    """The n-frame chunk that holds most of the planted gesture over [start, end) s (the earlier one on a tie).

    Onsets fall anywhere in time, so a gesture starts inside a chunk and runs into the next one or two; the
    chunk with the largest share of it is where its token should show.
    """
    seconds = n / fps
    first, last = int(np.floor(start / seconds)), int(np.floor((end - 1e-9) / seconds))
    overlap = [min(end, (k + 1) * seconds) - max(start, k * seconds) for k in range(first, last + 1)]
    return first + int(np.argmax(overlap))


def _gesture_tokens(store: Built) -> tuple[dict[str, list[int]], dict[str, int]]:
    """gesture -> tokens of the training chunks holding most of its planted events, and its majority token."""
    relation = _relation(store)
    chunks = pd.read_parquet(_artifact(store, "chunk") / "chunks.parquet")
    train = chunks[(chunks["split"] == "train") & ~chunks["mirrored"].astype(bool)]
    token_at = {(r.clip, int(r.chunk)): int(r.token) for r in train.itertuples(index=False)}
    by_gesture: dict[str, list[int]] = {}
    for e in relation["events"]:
        key = (e["clip"], _event_chunk(e["start"], e["end"], 20.0, 20))
        if key in token_at:
            by_gesture.setdefault(e["gesture"], []).append(token_at[key])
    majority = {g: Counter(t).most_common(1)[0][0] for g, t in by_gesture.items()}
    return by_gesture, majority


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


def test_vqvae_beats_the_mean_chunk_and_uses_many_codes(store):
    m = _metrics(store, "vqvae")
    km = _kmeans_ratio(store, int(m["codebook_size"]), 20)
    print(f"\nVQ-VAE val MSE / mean chunk {m['ratio']:.3f} (decoding the token alone {m['token_ratio']:.3f}; "
          f"KMeans with as many centres {km:.3f}); PPL_VQ {m['ppl_vq']:.1f}, {m['codes_used']:.0f} of "
          f"{m['codebook_size']:.0f} codes used, {m['train_chunks']} training chunks")
    # Idle sway with random phases is not clusterable: no quantiser with 16 codes gets far below ~0.7.
    assert m["ratio"] < 0.8 and m["ratio"] < 1.1 * km
    # Decoding a token's code vector alone (what generation does) is worse: the soft-VQ decoder is trained
    # on mixtures of codes. Measured 0.73-0.95 over three seeds (0.64-0.65 through the mixture).
    assert m["token_ratio"] < 1.1
    assert m["codebook_size"] == 16
    assert m["codes_used"] == 16 and m["ppl_vq"] > 0.6 * m["codebook_size"]


def test_planted_gestures_fall_on_their_own_tokens(store):
    by_gesture, majority = _gesture_tokens(store)
    assert len(by_gesture) == 6, by_gesture
    purity = {g: t.count(majority[g]) / len(t) for g, t in by_gesture.items()}
    print("\npurity " + ", ".join(f"{g} {p:.2f} (n={len(by_gesture[g])}, token {majority[g]})"
                                  for g, p in sorted(purity.items())))
    print(f"mean purity {np.mean(list(purity.values())):.2f}")
    assert len(set(majority.values())) == len(majority), f"gestures share a majority token: {majority}"
    assert np.mean(list(purity.values())) >= 0.6
    # The nod (neck and head only) is the faintest in the DAE codes and splits most: 0.43-0.86 measured.
    assert sum(p >= 0.6 for p in purity.values()) >= 4


# --- the translator and generation ----------------------------------------------------------------------

def test_translator_beats_the_majority_token(store):
    m = _metrics(store, "translator")
    print(f"\ntranslator val token accuracy {m['val_token_acc']:.3f}, majority token {m['majority_acc']:.3f}, "
          f"BLEU-4 {m['val_bleu4']:.3f}")
    # Measured 0.24-0.29 against 0.00-0.19 over three seeds: most chunks are idle, on tokens no word predicts.
    assert m["val_token_acc"] > m["majority_acc"] + 0.03


def _generated_sequences(store: Built) -> dict[str, dict[int, int]]:
    """clip -> chunk index -> generated token, from generate's tokens.parquet."""
    rows = pd.read_parquet(_artifact(store, "generate") / "tokens.parquet")
    out: dict[str, dict[int, int]] = {}
    for r in rows.itertuples(index=False):
        seq = out.setdefault(r.clip, {})
        for i, t in enumerate(r.tokens):
            # Consecutive windows share one chunk (the carried token): it must agree.
            assert seq.setdefault(int(r.start_chunk) + i, int(t)) == int(t)
    return out


def test_trigger_words_generate_the_planted_tokens(store):
    _, majority = _gesture_tokens(store)
    generated = _generated_sequences(store)
    events = [e for e in _relation(store)["events"] if e["clip"] in generated]
    assert len(events) >= 8, "too few planted events in the test clips to measure anything"
    counts = Counter(t for seq in generated.values() for t in seq.values())
    total = sum(counts.values())
    hits, chance = [], []
    for e in events:
        want = majority[e["gesture"]]
        hits.append(generated[e["clip"]].get(_event_chunk(e["start"], e["end"], 20.0, 20)) == want)
        chance.append(counts[want] / total)
    rate, base = float(np.mean(hits)), float(np.mean(chance))
    print(f"\nplanted-token rate on the test clips' trigger words {rate:.2f} ({sum(hits)}/{len(hits)}), "
          f"chance {base:.3f}")
    # Measured 0.44-0.60 against chance 0.07-0.09 over three seeds (18-20 events).
    assert rate >= 0.3
    assert rate >= 4 * base


def test_generated_motion_shows_the_planted_gestures(store):
    """The same question asked of the motion, with the demo's template detector (evaluate's planted_rate)."""
    from g2v.demo.relation import planted_rate
    from g2v.systems import read_system

    motions = read_system(_artifact(store, "generate"))
    found = planted_rate(motions, _relation(store), 20.0, sorted(motions))
    print(f"\ndetector: planted gesture found at {found['n_planted']} of {found['n_events']} trigger words "
          f"(rate {found['rate']:.2f}); per gesture {found['per_gesture']}")
    # Measured 0.39-0.55 over three seeds (the ground truth scores 1.0, the baselines 0.0-0.05).
    assert found["n_events"] >= 8
    assert found["rate"] >= 0.2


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
    from g2v.train.translator import TranslatorWindow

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

    # Few windows and a high learning rate, so that the three criteria pick three different epochs
    # (measured: 0, 6 and 9 of 10).
    train, val = _keyword_windows(24, 0), _keyword_windows(12, 1)
    vocab = Vocab.build(w.words for w in train)
    config = TranslatorConfig(vocab_size=len(vocab), embed_dim=8, hidden=16, encoder_layers=1, n_tokens=6,
                              token_embed=8, decoder_layers=1, dropout=0.0, first_token="predict",
                              word_chunk_index=True, n_chunks=6, chunk_seconds=1.0)
    _, curve, m = train_translator(train, val, vocab, None, config, epochs=10, batch_size=4, lr=0.02,
                                   patience=None, seed=0, monitor=monitor)
    best = {"val_loss": int(curve["val_loss"].idxmin()), "val_token_acc": int(curve["val_token_acc"].idxmax()),
            "last": len(curve) - 1}[monitor]
    assert len(curve) == 10 and m["best_epoch"] == best
    # The returned model is that epoch's: it scores what the curve recorded for it.
    assert m["val_token_acc"] == pytest.approx(curve["val_token_acc"].iloc[best])
    with pytest.raises(ValueError, match="monitor"):
        train_translator(train, val, vocab, None, config, epochs=1, batch_size=8, monitor="bleu")


def test_proposed_shows_the_planted_gestures_far_more_often_than_random_chunks(store):
    """Issue 6's check, on the motion itself: the detector evaluate uses, proposed vs baseline_random."""
    from g2v.demo.relation import planted_rate
    from g2v.systems import read_system

    random_dir = _run(store.root, [], "baseline_random")["baseline_random"].path
    proposed = read_system(_artifact(store, "generate"))
    clips = sorted(proposed)
    ours = planted_rate(proposed, _relation(store), 20.0, clips)["rate"]
    theirs = planted_rate(read_system(random_dir), _relation(store), 20.0, clips)["rate"]
    print(f"planted-gesture rate: proposed {ours:.2f}, random training chunks {theirs:.2f}")
    assert ours >= theirs + 0.15 and ours >= 2.5 * theirs
