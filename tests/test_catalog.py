"""The catalog (WRITES in g2v/pipeline.py): the engine holds every stage to it, README's table is printed from
it, and the code names no artifact file the catalog does not declare."""
from __future__ import annotations

import ast
import re
from pathlib import Path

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


# Files that are not a stage's outputs: the clip units' own files (g2v/perclip.py), the engine's (manifests,
# its caches, a remote store's cache of its latest/ pointers), the experiments' results, the word vectors
# shipped in a package.
NOT_STAGE_FILES = {"manifest.json", "filehash.json", "imports.json", "pointers.json", "info.json",
                   "motion.parquet", "features.npy", "positions.npy", "experiment.json", "results.md",
                   "results.parquet", "glove_6B_50d_emb.npy", "glove_6B_index.parquet", "README.md"}


def test_every_file_name_in_the_code_is_in_the_catalog():
    """A file name written as a literal anywhere in g2v/ is a declared output (or one of the few files that
    are no stage's): `grep` of the catalog then finds everything a stage writes and everything that reads it."""
    declared = {Path(o.path).name for outs in pipeline.WRITES.values() for o in outs}
    unknown = []
    for path in sorted((ROOT / "g2v").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) \
                    and re.fullmatch(r"[\w.-]+\.(parquet|json|pt|npz|npy|md|bvh)", node.value) \
                    and node.value not in declared | NOT_STAGE_FILES:
                unknown.append(f"{path.relative_to(ROOT)}:{node.lineno}: {node.value}")
    assert not unknown, "files no stage declares in g2v/pipeline.py WRITES:\n" + "\n".join(unknown)


def test_only_the_engine_knows_the_store_layout():
    """Folders under a store's root, manifests and `latest` links are the engine's (g2v/engine/): domain code,
    the CLI and the services ask the Store (path, find, upstream, latest), so a store elsewhere (another
    layout, a remote one) changes g2v/engine/ alone."""
    layout = re.compile(r"store\.root\s*/|\.root\s*/\s*(stage|name)\b|\"manifest\.json\"")
    found = [f"{p.relative_to(ROOT)}:{i}: {line.strip()}"
             for p in sorted((ROOT / "g2v").rglob("*.py")) if "engine" not in p.parts
             for i, line in enumerate(p.read_text().splitlines(), 1) if layout.search(line)]
    assert not found, "\n".join(found)
