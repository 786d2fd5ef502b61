"""Per-clip units of ingest and preprocess: one clip added or one transcript edited computes that clip only,
`g2v status` names the clips, and the merged artifacts are what the stages wrote before the units."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from g2v.engine.plan import status
from g2v.engine.runner import run_stages
from g2v.engine.session import open_plan

from conftest import TINY


@pytest.fixture(scope="module")
def corpus_source(tmp_path_factory) -> Path:
    """Five short clips in the Trinity layout (no relation.json: clips come and go in these tests)."""
    from g2v.demo import generate_demo_corpus
    root = tmp_path_factory.mktemp("corpus5")
    generate_demo_corpus(root, n_clips=5, clip_seconds=6.0, seed=3)
    (root / "relation.json").unlink()
    return root


def _corpus(src: Path, dst: Path, clips: list[str]) -> Path:
    for sub in ("Motion", "Transcripts"):
        (dst / sub).mkdir(parents=True)
        for f in (src / sub).iterdir():
            if f.stem in clips:
                shutil.copy2(f, dst / sub / f.name)
    return dst


def _clips(src: Path) -> list[str]:
    return sorted(p.stem for p in (src / "Motion").glob("*.bvh"))


def _run(corpus: Path, store: Path):
    plan = open_plan(TINY, [f"data.corpus={corpus}", "data.test=1"], store, until="preprocess")
    before = {r["stage"]: r for r in status(plan)}
    results = {r.stage: r for r in run_stages(plan)}
    computed = {s: json.loads((results[s].path / "manifest.json").read_text())["clip_units"]["computed"]
                for s in ("ingest", "preprocess") if results[s].status == "ran"}
    return before, computed, results


def test_adding_a_clip_computes_that_clip_only(corpus_source, tmp_path):
    names = _clips(corpus_source)
    corpus = _corpus(corpus_source, tmp_path / "corpus", names[:4])
    store = tmp_path / "artifacts"
    _, computed, _ = _run(corpus, store)
    assert computed == {"ingest": names[:4], "preprocess": names[:4]}
    for f in (corpus_source / "Motion").glob(f"{names[4]}.*"):
        shutil.copy2(f, corpus / "Motion" / f.name)
    for f in (corpus_source / "Transcripts").glob(f"{names[4]}.*"):
        shutil.copy2(f, corpus / "Transcripts" / f.name)
    before, computed, _ = _run(corpus, store)
    assert computed == {"ingest": [names[4]], "preprocess": [names[4]]}
    assert f"clips to compute: 1 of 5: {names[4]}" in before["ingest"]["reasons"]
    assert f"clips to compute: 1 of 5: {names[4]}" in before["preprocess"]["reasons"]


def test_editing_a_transcript_reingests_that_clip_only(corpus_source, tmp_path):
    names = _clips(corpus_source)
    corpus = _corpus(corpus_source, tmp_path / "corpus", names)
    store = tmp_path / "artifacts"
    _run(corpus, store)
    transcript = next((corpus / "Transcripts").glob(f"{names[2]}.*"))
    doc = json.loads(transcript.read_text())
    text = json.dumps(doc).replace('"word": "', '"word": "x', 1)
    assert text != json.dumps(doc)
    transcript.write_text(text)
    before, computed, results = _run(corpus, store)
    # The transcript is not the motion: preprocess's units all stay, only its merge runs again.
    assert computed == {"ingest": [names[2]], "preprocess": []}
    assert f"clips to compute: 1 of 5: {names[2]}" in before["ingest"]["reasons"]
    assert "clips: all 5 cached; only the merge runs" in before["preprocess"]["reasons"]


def test_a_preprocess_param_of_the_merge_reuses_every_unit(corpus_source, tmp_path):
    corpus = _corpus(corpus_source, tmp_path / "corpus", _clips(corpus_source))
    store = tmp_path / "artifacts"
    _run(corpus, store)
    plan = open_plan(TINY, [f"data.corpus={corpus}", "data.test=1", "preprocess.normalisation=released"], store,
                     until="preprocess")
    rows = {r["stage"]: r for r in status(plan)}
    assert "clips: all 5 cached; only the merge runs" in rows["preprocess"]["reasons"]
    r = {x.stage: x for x in run_stages(plan)}["preprocess"]
    assert json.loads((r.path / "manifest.json").read_text())["clip_units"]["computed"] == []


def test_merged_artifacts_equal_the_units_concatenated(corpus_source, tmp_path):
    """The units hold what one clip contributes; the merge adds splits and the standardiser only."""
    import numpy as np
    from g2v.tables import read_vectors
    corpus = _corpus(corpus_source, tmp_path / "corpus", _clips(corpus_source))
    _, _, results = _run(corpus, tmp_path / "artifacts")
    meta, pos = read_vectors(results["preprocess"].path / "positions.parquet", "positions")
    units = json.loads((results["ingest"].path / "units.json").read_text())
    assert sorted(units) == _clips(corpus_source)
    manifest = json.loads((results["preprocess"].path / "manifest.json").read_text())
    assert manifest["clip_units"]["total"] == 5
    store_units = sorted((tmp_path / "artifacts" / "preprocess.clip").iterdir())
    assert len([p for p in store_units if not p.name.startswith(".")]) == 5
    first = meta["clip"].iloc[0]
    n = int((meta["clip"] == first).sum())
    unit = next(p for p in store_units if json.loads((p / "info.json").read_text())["clip"] == first)
    np.testing.assert_array_equal(pos[:n], np.load(unit / "positions.npy").astype(np.float32))
