"""Experiments: grids and presets on the tiny demo corpus, each shared stage computed once by the store.

Every run stops after the VQ-VAE (`--until vqvae`): the grids here vary dae and vqvae params, so later stages
would only add time. One store is shared by the whole file; each test uses its own experiment name.
"""
from __future__ import annotations

import contextlib
import io
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pandas as pd
import pytest

from g2v.engine import runner
from g2v.errors import ParamError
from g2v import cli
from g2v.experiments import results as R
from g2v.experiments.grid import Point, parse_grid, product, resolve, split_values
from g2v.experiments.presets import PRESETS

from conftest import ROOT, TINY

UNTIL = "vqvae"


def experiment(lab, *args: str) -> tuple[int, str]:
    """`g2v experiment ...` in this process on the tiny settings; (exit status, stdout)."""
    buf = io.StringIO()
    argv = ["experiment", *args, "--params", str(TINY), "--until", UNTIL, "--store", str(lab.store),
            "--root", str(lab.root)]
    with contextlib.redirect_stdout(buf):
        rc = cli.main(argv)
    return rc, buf.getvalue()


def artifacts(store: Path, stage: str) -> list[str]:
    d = store / stage
    return sorted(p.name for p in d.iterdir() if not p.name.startswith(".")) if d.is_dir() else []


def record(lab, name: str) -> dict:
    return json.loads((lab.root / name / "experiment.json").read_text())


def point_lines(out: str) -> list[str]:
    return [line for line in out.splitlines() if line.startswith("[")]


def ran_counts(out: str) -> list[int]:
    return [int(line.split(" ran ")[1].split()[0]) for line in point_lines(out)]


def md_table(path: Path) -> tuple[list[str], list[list[str]]]:
    rows = [line.strip("|").split(" | ") for line in path.read_text().splitlines() if line.startswith("| ")]
    return [c.strip() for c in rows[0]], [[c.strip() for c in r] for r in rows[1:]]


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    base = tmp_path_factory.mktemp("lab")
    lab = SimpleNamespace(store=base / "artifacts", root=base / "experiments")
    rc, lab.grid_out = experiment(lab, "seeds", "--grid", "dae.seed=0,1", "--grid", "vqvae.seed=0,1")
    assert rc == 0, lab.grid_out
    return lab


# --- a 2 x 2 grid ---------------------------------------------------------------------------------------------
def test_grid_computes_every_shared_stage_once(lab):
    counts = {s: len(artifacts(lab.store, s)) for s in ("ingest", "preprocess", "dae", "encode", "vqvae")}
    assert counts == {"ingest": 1, "preprocess": 1, "dae": 2, "encode": 2, "vqvae": 4}
    rec = record(lab, "seeds")
    assert [p["status"] for p in rec["points"]] == ["done"] * 4
    ran = {}
    for p in rec["points"]:
        for s in p["stages"]:
            ran[s["stage"]] = ran.get(s["stage"], 0) + (s["status"] == "ran")
    assert ran == counts
    # Point order is the product's, first grid slowest: (0,0) runs all 5 stages, (0,1) only vqvae, ...
    assert ran_counts(lab.grid_out) == [5, 1, 3, 1]
    assert [p["values"] for p in rec["points"]] == [{"dae.seed": d, "vqvae.seed": v} for d in (0, 1)
                                                    for v in (0, 1)]
    for stage in counts:  # the recorded keys are the store's artifacts
        assert {p["keys"][stage][:16] for p in rec["points"]} == set(artifacts(lab.store, stage))
    saving = next(line for line in lab.grid_out.splitlines() if "if nothing were shared" in line)
    unshared = float(saving.split("shared: ")[1].split("s ")[0])
    distinct = float(saving.split("distinct artifacts: ")[1].split("s ")[0])
    assert unshared > distinct > 0


def test_second_invocation_runs_nothing_and_list_shows_all_done(lab):
    finished = {(s, a): json.loads((lab.store / s / a / "manifest.json").read_text())["finished"]
                for s in ("ingest", "preprocess", "dae", "encode", "vqvae") for a in artifacts(lab.store, s)}
    rc, out = experiment(lab, "seeds", "--grid", "dae.seed=0,1", "--grid", "vqvae.seed=0,1")
    assert rc == 0, out
    assert ran_counts(out) == [0, 0, 0, 0] and all("already in the store" in line for line in point_lines(out))
    rc, out = experiment(lab, "seeds")  # by name alone: the stored definition
    assert rc == 0 and ran_counts(out) == [0, 0, 0, 0]
    after = {(s, a): json.loads((lab.store / s / a / "manifest.json").read_text())["finished"]
             for s in ("ingest", "preprocess", "dae", "encode", "vqvae") for a in artifacts(lab.store, s)}
    assert after == finished
    assert record(lab, "seeds")["runs"][-1]["stages_ran"] == 0
    rc, out = experiment(lab, "seeds", "--list")
    lines = point_lines(out)
    assert rc == 0 and len(lines) == 4 and all(" done " in line for line in lines)
    assert "4 of 4 points done" in out


def test_results_parquet_has_a_row_per_point_with_its_params_and_metrics(lab):
    df = pd.read_parquet(lab.root / "seeds" / "results.parquet")
    assert list(df.columns[:4]) == ["point", "status", "dae.seed", "vqvae.seed"]
    assert df[["dae.seed", "vqvae.seed"]].values.tolist() == [[0, 0], [0, 1], [1, 0], [1, 1]]
    rec = record(lab, "seeds")
    for row, p in zip(df.itertuples(index=False), rec["points"]):
        key = p["keys"]["vqvae"][:16]
        metrics = json.loads((lab.store / "vqvae" / key / "manifest.json").read_text())["metrics"]
        assert getattr(row, "status") == "done"
        assert df.loc[df["point"] == row.point, "vqvae/val_recon_mse"].item() == metrics["val_recon_mse"]


def test_results_md_bolds_the_best_value_of_each_marked_column(lab):
    df = pd.read_parquet(lab.root / "seeds" / "results.parquet")
    header, rows = md_table(lab.root / "seeds" / "results.md")
    checked = 0
    for col, better in (("vqvae/val_recon_mse", "lower"), ("vqvae/val_ppl", "higher")):
        i = header.index(f"{col} {'↓' if better == 'lower' else '↑'}")
        bold = [r[i].startswith("**") for r in rows]
        values = df[col]
        best = values.min() if better == "lower" else values.max()
        assert bold == [v == best for v in values] and any(bold)
        checked += 1
    assert checked == 2 and not any("**" in c for c in header)
    # The same chunks for every seed: listed under the table, not a column.
    assert "vqvae/train_chunks" not in header
    # One 12-s training clip at the auto stride of 5 frames (g2v/sizing.py): (240 - 20) / 5 + 1 chunks.
    assert "vqvae/train_chunks 45" in (lab.root / "seeds" / "results.md").read_text()


# --- definitions and errors --------------------------------------------------------------------------------
@pytest.mark.parametrize("grid, message", [
    ("vqvae.codebok_size=8,16", "unknown param 'vqvae.codebok_size'; did you mean 'vqvae.codebook_size'"),
    ("dae.seed=a,b", "dae.seed: 'a' (--set): a string, not an integer"),
    ("dae.seed=1,1", "value '1' is listed twice"),
    ("dae.seed", "expected section.key=v1,v2"),
    ("dae.seed=1,,2", "empty value"),
])
def test_bad_grids_fail_in_one_line_before_anything_runs(grid, message, tmp_path, capsys):
    rc = cli.main(["experiment", "bad", "--grid", grid, "--params", str(TINY), "--store", str(tmp_path / "s"),
                   "--root", str(tmp_path / "e")])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and err.count("\n") == 1
    assert not (tmp_path / "s").exists() and not (tmp_path / "e").exists()


def test_a_key_both_set_and_varied_and_a_name_without_points_are_refused(tmp_path, capsys):
    base = ["--params", str(TINY), "--store", str(tmp_path / "s"), "--root", str(tmp_path / "e")]
    assert cli.main(["experiment", "x", "--grid", "dae.seed=0,1", "--set", "dae.seed=3", *base]) == 2
    assert "dae.seed is varied" in capsys.readouterr().err
    assert cli.main(["experiment", "table3", "--set", "vqvae.quantizer=hard", *base]) == 2
    assert "vqvae.quantizer is varied" in capsys.readouterr().err
    assert cli.main(["experiment", "nothing", *base]) == 2
    assert "no points" in capsys.readouterr().err
    assert cli.main(["experiment", "x", "--grid", "dae.seed=0", "--until", "vqvea", *base]) == 2
    assert "unknown stage 'vqvea'" in capsys.readouterr().err


def test_same_name_with_another_grid_is_an_error_unless_force_new(lab, capsys):
    rc, _ = experiment(lab, "redo", "--grid", "vqvae.seed=0")
    assert rc == 0
    rc, _ = experiment(lab, "redo", "--grid", "vqvae.seed=0,1")
    assert rc == 2 and "exists with another definition" in capsys.readouterr().err
    assert len(record(lab, "redo")["points"]) == 1
    rc, out = experiment(lab, "redo", "--grid", "vqvae.seed=0,1", "--force-new")
    rec = record(lab, "redo")
    assert rc == 0 and [p["name"] for p in rec["points"]] == ["vqvae.seed=0", "vqvae.seed=1"]
    assert len(rec["runs"]) == 1 and ran_counts(out) == [0, 0]  # both points are the seeds grid's


def test_an_interrupted_experiment_resumes_where_it_stopped(lab, monkeypatch):
    real = runner.execute

    def interrupt_second_point(plan, name, **kw):
        if name == "vqvae" and plan.params["vqvae"]["seed"] == 3:
            raise KeyboardInterrupt
        return real(plan, name, **kw)

    monkeypatch.setattr(runner, "execute", interrupt_second_point)
    rc, _ = experiment(lab, "resume", "--grid", "vqvae.seed=2,3")
    assert rc == 130
    assert [p["status"] for p in record(lab, "resume")["points"]] == ["done", "pending"]
    df = pd.read_parquet(lab.root / "resume" / "results.parquet")
    assert df["status"].tolist() == ["done", "pending"] and math.isnan(df["vqvae/val_recon_mse"].iloc[1])
    rc, out = experiment(lab, "resume", "--list")
    assert "1 of 2 points done" in out
    monkeypatch.setattr(runner, "execute", real)
    rc, out = experiment(lab, "resume", "--grid", "vqvae.seed=2,3")
    assert rc == 0 and ran_counts(out) == [0, 1] and "already in the store" in point_lines(out)[0]
    assert [p["status"] for p in record(lab, "resume")["points"]] == ["done", "done"]


# --- presets -----------------------------------------------------------------------------------------------
def test_table3_with_tiny_settings_gives_four_rows(lab):
    rc, out = experiment(lab, "table3")
    assert rc == 0, out
    df = pd.read_parquet(lab.root / "table3" / "results.parquet")
    assert df["point"].tolist() == ["proposed", "no_dae", "hard_vq", "no_vq"]
    assert df["dae.enabled"].tolist() == [True, False, True, True]
    assert df["vqvae.quantizer"].tolist() == ["soft", "soft", "hard", "none"]
    assert df["vqvae/val_recon_mse"].notna().all()
    assert ran_counts(out)[0] == 0  # "proposed" is the seeds grid's first point: every stage shared
    assert "Table III" in (lab.root / "table3" / "results.md").read_text()


def test_table2_lists_five_chunk_sizes_and_only_the_default_is_done(lab):
    rc, out = experiment(lab, "table2", "--list")
    lines = point_lines(out)
    assert rc == 0 and [line.split()[2] for line in lines] == [f"vqvae.chunk_len={n}" for n in (1, 5, 10, 20, 30)]
    # chunk_len 20 with the 120-frame window is the default: the seeds grid already computed it.
    assert [line.split()[1] for line in lines] == ["pending"] * 3 + ["done", "pending"]
    assert not (lab.root / "table2").exists()  # --list writes nothing


def test_presets_are_well_formed():
    resolved = resolve(PRESETS["table2"].points(), TINY, list(PRESETS["table2"].base))
    assert [p["vqvae"]["chunk_len"] for p in resolved] == [1, 5, 10, 20, 30]
    assert all(p["chunk"]["window_frames"] % p["vqvae"]["chunk_len"] == 0 for p in resolved)
    assert all(2 * p["generate"]["boundary_frames"] < p["vqvae"]["chunk_len"] for p in resolved)
    assert [p.name for p in PRESETS["table3"].points()] == ["proposed", "no_dae", "hard_vq", "no_vq"]


# --- grid parsing and the results table (no runs) ---------------------------------------------------------
def test_values_split_at_top_level_commas_and_the_product_varies_the_last_axis_fastest():
    assert split_values("1, [a, b],'x,y',{k: 1, j: 2}") == ["1", "[a, b]", "'x,y'", "{k: 1, j: 2}"]
    axes = [parse_grid("dae.seed=0,1"), parse_grid("vqvae.quantizer=soft,hard")]
    assert [p.overrides for p in product(axes)] == [
        ("dae.seed=0", "vqvae.quantizer=soft"), ("dae.seed=0", "vqvae.quantizer=hard"),
        ("dae.seed=1", "vqvae.quantizer=soft"), ("dae.seed=1", "vqvae.quantizer=hard")]
    with pytest.raises(ParamError, match="given twice"):
        product([parse_grid("dae.seed=0"), parse_grid("dae.seed=1")])
    params = resolve([Point("p", ("data.test=[a, b]",))], None, [])[0]
    assert params["data"]["test"] == ["a", "b"]


@pytest.mark.parametrize("column, better", [
    ("proposed/fgd", "lower"), ("baseline_bt/hellinger_velocity", "lower"), ("proposed/diversity", "lower"),
    ("proposed/ppl_mt", "higher"), ("proposed/bleu4", "higher"), ("proposed/planted_rate", "higher"),
    ("proposed/jerk", None), ("proposed/acceleration", None), ("vqvae/val_recon_mse", "lower"),
    ("vqvae/ratio", "lower"), ("vqvae/val_ppl", "higher"), ("translator/val_token_acc", "higher"),
    ("vqvae/mean_chunk_val_mse", None), ("translator/majority_acc", None), ("dae/epochs_run", None),
    ("proposed/velocity_beyond_bins", None), ("x/acceleration_hellinger", "lower"),
])
def test_metric_directions(column, better):
    assert R.direction(column) == better


def test_markdown_bolds_known_best_cells_ties_included_and_shows_spread():
    rows = [
        {"point": "a", "status": "done", "values": {"k": 1},
         "metrics": {"proposed/fgd": 3.0, "proposed/bleu4": 0.5, "proposed/jerk": 10.0, "proposed/jerk std": 1.0,
                     "ground_truth/fgd": 0.0}},
        {"point": "b", "status": "done", "values": {"k": 2},
         "metrics": {"proposed/fgd": 2.0, "proposed/bleu4": 0.5, "proposed/jerk": 20.0, "ground_truth/fgd": 0.0}},
        {"point": "c", "status": "pending", "values": {"k": 3}, "metrics": {}},
        {"point": "d", "status": "done", "values": {"k": 4},
         "metrics": {"proposed/fgd": 4.0, "proposed/bleu4": 0.25, "proposed/jerk": 15.0, "ground_truth/fgd": 0.0}},
    ]
    df = R.results_frame(rows, ["k"])
    assert list(df.columns) == ["point", "status", "k", "proposed/fgd", "proposed/bleu4", "proposed/jerk",
                                "proposed/jerk std", "ground_truth/fgd"]
    md = R.results_markdown(df, ["k"], "T")
    table = [line for line in md.splitlines() if line.startswith("| ")]
    assert table == [
        "| point | status | k | proposed/fgd ↓ | proposed/bleu4 ↑ | proposed/jerk |",
        "| a | done | 1 | 3 | **0.5** | 10 ± 1 |",
        "| b | done | 2 | **2** | **0.5** | 20 |",
        "| c | pending | 3 | - | - | - |",
        "| d | done | 4 | 4 | 0.25 | 15 |",
    ]
    assert "The same for every point: ground_truth/fgd 0." in md and "3 of 4 points done" in md
    one = R.results_markdown(df.iloc[:1], ["k"], "T")  # a single point: nothing to compare, every column shown
    assert "| point | k | proposed/fgd ↓ | proposed/bleu4 ↑ | proposed/jerk | ground_truth/fgd ↓ |" in one


# --- parallel points through Prefect ----------------------------------------------------------------------
@pytest.mark.slow
def test_workers_give_the_same_results_as_sequential_and_share_a_stage_once(lab, prefect_env, tmp_path):
    store = tmp_path / "artifacts"
    for stage in ("ingest", "preprocess"):  # upstream of the grid: copied so the children start at the DAE
        shutil.copytree(lab.store / stage, store / stage)
    proc = subprocess.run(
        [sys.executable, "-m", "g2v.cli", "experiment", "par", "--grid", "vqvae.seed=0,1",
         "--params", str(TINY), "--until", UNTIL, "--store", str(store), "--root", str(tmp_path / "e"),
         "--workers", "2"], cwd=ROOT, env=prefect_env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "2 at a time through Prefect" in proc.stdout
    # Both points need the same DAE: one child trains it, the other waits on its lock and finds it done.
    assert len(artifacts(store, "dae")) == 1 and len(artifacts(store, "vqvae")) == 2
    rec = json.loads((tmp_path / "e" / "par" / "experiment.json").read_text())
    dae = [s["status"] for p in rec["points"] for s in p["stages"] if s["stage"] == "dae"]
    assert sorted(dae) == ["cached", "ran"]
    # The same points one after another in this process (the seeds grid already computed them in lab's store).
    rc, _ = experiment(lab, "par-seq", "--grid", "vqvae.seed=0,1")
    seq_rec = record(lab, "par-seq")
    assert rc == 0 and [p["keys"] for p in rec["points"]] == [p["keys"] for p in seq_rec["points"]]
    par = pd.read_parquet(tmp_path / "e" / "par" / "results.parquet")
    seq = pd.read_parquet(lab.root / "par-seq" / "results.parquet")
    assert list(par.columns) == list(seq.columns) and par["vqvae.seed"].tolist() == [0, 1]
    for c in [c for c in seq.columns if c.startswith("vqvae/")]:
        assert par[c].tolist() == pytest.approx(seq[c].tolist(), rel=1e-6), c
