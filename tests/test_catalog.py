"""The catalog (WRITES in g2v/pipeline.py): the engine holds every stage to it, README's table is printed from
it, and the code names no artifact file the catalog does not declare."""
from __future__ import annotations

import ast
import re
from dataclasses import replace

import pandas as pd
import pytest

from g2v import pipeline
from g2v.cli import main
from g2v.engine.runner import execute
from g2v.engine.session import open_plan
from g2v.errors import StageError
from conftest import ROOT, TINY


def _rerun_encode_with(monkeypatch, store, run):
    import g2v.stages.encode
    monkeypatch.setattr(g2v.stages.encode, "run", run)
    plan = open_plan(TINY, [], store, until="encode")
    return plan, lambda: execute(plan, "encode", force=True)


def test_a_stage_that_forgets_an_output_fails_naming_it(store_copy, monkeypatch):
    plan, rerun = _rerun_encode_with(monkeypatch, store_copy, lambda ctx: {})
    with pytest.raises(StageError, match=r"did not write latents\.parquet \(output 'latents'\)"):
        rerun()
    # Nothing was committed: the artifact forced out is the old one, still complete.
    assert plan.store.is_complete("encode", plan.key("encode"))


def test_a_stage_that_writes_an_undeclared_file_fails_naming_it(store_copy, monkeypatch):
    import g2v.stages.encode
    real = g2v.stages.encode.run

    def run(ctx):
        metrics = real(ctx)
        (ctx.out / "extra.parquet").write_bytes(b"")
        return metrics

    _, rerun = _rerun_encode_with(monkeypatch, store_copy, run)
    with pytest.raises(StageError, match=r"wrote extra\.parquet, which is not a declared output"):
        rerun()


def test_a_parquet_table_is_held_to_its_declared_columns(store_copy, monkeypatch):
    def run(ctx):
        pd.DataFrame({"clip": ["a"], "frame": [0]}).to_parquet(ctx.output("latents"), index=False)
        return {}

    _, rerun = _rerun_encode_with(monkeypatch, store_copy, run)
    with pytest.raises(StageError, match=r"latents\.parquet: columns \['clip', 'frame'\], declared"):
        rerun()


def test_asking_for_an_undeclared_output_names_what_the_stage_declares():
    with pytest.raises(KeyError, match="stage preprocess declares no output 'frame'.*frames"):
        pipeline.stage("preprocess").output("frame")


def test_readme_table_is_the_catalog():
    readme = (ROOT / "README.md").read_text()
    assert pipeline.writes_table() in readme, "README's 'what each stage writes' table differs from " \
        "g2v/pipeline.py WRITES: paste `g2v dag --markdown` over it"


def test_g2v_dag_prints_every_stage_and_output(capsys):
    assert main(["dag"]) == 0
    out = capsys.readouterr().out
    for s in pipeline.STAGES:
        assert re.search(rf"^{s.name}\s+<- ", out, re.M)
        for o in s.outputs:
            assert o.path in out


# The files g2v/ names outside the catalog, each where it is named once and why it is no artifact's. An f-string
# shows its fields as {}.
NOT_ARTIFACT_FILES = {
    ("g2v/engine/contents.py", "manifest.json"): "the engine's record of an artifact, beside its outputs",
    ("g2v/engine/plan.py", "filehash.json"): "the engine's cache of raw files' hashes (.cache/)",
    ("g2v/engine/plan.py", "imports.json"): "the engine's cache of modules' imports (.cache/)",
    ("g2v/engine/store.py", "{}.json"): "the engine's record of a verified artifact (.cache/verified/)",
    ("g2v/engine/store.py", "{}-{}.json"): "the engine's claim of a run's artifacts against `g2v gc` (.claims/)",
    ("g2v/engine/lease.py", ".claims/{}.json"): "a remote store's claim of a run's artifacts against `g2v gc`",
    ("g2v/engine/remote.py", "{}.json"): "a remote store's local record of hashed or verified objects (.cache/)",
    ("g2v/engine/remote.py", "pointers.json"): "a remote store's local cache of its latest/ pointers (.cache/)",
    ("g2v/serve/motion.py", "{}.bvh"): "a temporary file the service writes and reads back at once",
    ("g2v/engine/store.py", "README.md"): "an entry of a store's root from before its layout changed",
    ("g2v/corpus.py", "relation.json"): "a planted corpus's file in the corpus folder (ingest's input)",
    ("g2v/demo/corpus.py", "{}.bvh"): "a demo corpus's motion files in the corpus folder (ingest's input)",
    ("g2v/experiments/record.py", "experiment.json"): "an experiment's record, not a stage's artifact",
    ("g2v/experiments/record.py", "results.parquet"): "an experiment's record, not a stage's artifact",
    ("g2v/experiments/record.py", "results.md"): "an experiment's record, not a stage's artifact",
    ("g2v/text/vectors.py", "glove_6B_50d_emb.npy"): "word vectors shipped in a package",
    ("g2v/text/vectors.py", "glove_6B_index.parquet"): "word vectors shipped in a package",
}
FILE_NAME = re.compile(r"[\w{}.-]*[\w}]\.(parquet|json|pt|npz|npy|md|bvh|png|mp4|gif)")


def _file_names(tree: ast.AST):
    """(line, text) of every string constant and f-string in the tree that reads as a file name."""
    parts_of_fstrings = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.JoinedStr):
            parts_of_fstrings.update(id(v) for v in node.values)
            text = "".join(v.value if isinstance(v, ast.Constant) else "{}" for v in node.values)
            yield node.lineno, text
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in parts_of_fstrings:
            yield node.lineno, node.value


def test_no_file_name_is_written_outside_the_catalog():
    """g2v/pipeline.py is the one place an artifact's file is named: code opens it by its catalog name
    (ctx.input, ctx.output, pipeline.path), so `grep` of the catalog finds everything a stage writes and
    everything that reads it. The few other files g2v/ names are listed above, with the reason."""
    found, used = [], set()
    for path in sorted((ROOT / "g2v").rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        if rel == "g2v/pipeline.py":
            continue
        for line, text in _file_names(ast.parse(path.read_text())):
            if not FILE_NAME.fullmatch(text.rsplit("/", 1)[-1]):
                continue
            if (rel, text) in NOT_ARTIFACT_FILES:
                used.add((rel, text))
            else:
                found.append(f"{rel}:{line}: {text}")
    assert not found, "file names outside g2v/pipeline.py's catalog (open them by name, or list them in " \
        "NOT_ARTIFACT_FILES with the reason):\n" + "\n".join(found)
    assert used == set(NOT_ARTIFACT_FILES), f"listed but no longer named: {set(NOT_ARTIFACT_FILES) - used}"


def test_every_file_a_clip_unit_or_system_writes_is_in_the_catalog():
    assert pipeline.path("u", "preprocess.clip", "mirror_features").as_posix() == "u/mirror_features.npy"
    assert pipeline.path("g", "system", "bvh", clip="c").as_posix() == "g/bvh/c.bvh"
    with pytest.raises(KeyError, match="unknown stage 'ingest.clips'"):
        pipeline.path("u", "ingest.clips", "motion")


def test_only_the_engine_knows_the_store_layout():
    """Folders under a store's root, manifests and `latest` links are the engine's (g2v/engine/): domain code,
    the CLI and the services ask the Store (path, find, upstream, latest), so a store elsewhere (another
    layout, a remote one) changes g2v/engine/ alone."""
    layout = re.compile(r"store\.root\s*/|\.root\s*/\s*(stage|name)\b|\"manifest\.json\"")
    found = [f"{p.relative_to(ROOT)}:{i}: {line.strip()}"
             for p in sorted((ROOT / "g2v").rglob("*.py")) if "engine" not in p.parts
             for i, line in enumerate(p.read_text().splitlines(), 1) if layout.search(line)]
    assert not found, "\n".join(found)


def test_an_output_renamed_in_the_catalog_rekeys_its_stage_and_what_reads_it(store_copy, monkeypatch):
    """The catalog enters a stage's key as the stage's own outputs, not as g2v/pipeline.py's bytes (which
    every stage imports for pipeline.path): one stage's line edited re-keys that stage and its descendants."""
    before = open_plan(TINY, [], store_copy)
    assert not [n for n, sp in before.stages.items() if "g2v/pipeline.py" in sp.code_files]
    renamed = tuple(replace(o, path="frames2.parquet") if o.name == "frames" else o
                    for o in pipeline.WRITES["preprocess"])
    monkeypatch.setitem(pipeline.WRITES, "preprocess", renamed)
    monkeypatch.setitem(pipeline.CATALOG, "preprocess", renamed)
    after = open_plan(TINY, [], store_copy)
    assert {n for n in before.stages if before.key(n) != after.key(n)} == \
        {"preprocess", *pipeline.descendants("preprocess")}


def test_a_stage_reads_no_other_stages_params():
    """A fact of an upstream artifact (preprocess's fps, the VQ-VAE's chunk length) is read from the artifact:
    a param of another stage in a stage's key would re-key it for a change it never sees."""
    for s in pipeline.STAGES:
        own = "data" if s.name == "ingest" else s.name
        assert all(p.split(".")[0] == own for p in s.params), f"{s.name} reads {s.params}"
