"""results.parquet and results.md: one row per point, its varied params, then every metric it produced.

Metrics come from the evaluate stage's metrics.parquet (system, metric, value, std) when the point's plan
reaches evaluate: one column per system and metric, "proposed/fgd", with its spread in "proposed/fgd std"
where evaluate gives one. A plan that stops earlier (`--until`, or a pipeline without evaluate yet) reports the
numeric metrics of its last stage's manifest instead, as "<stage>/<metric>".

Which way is better, per metric (the part after the last "/"):
- evaluate's Table I metrics: as g2v.report.style.METRIC_COLUMNS says (FGD, both Hellinger distances and
  diversity, the Hellinger distance to the ground truth's token histogram, lower; PPL_MT, BLEU-4 and the
  demo corpus's planted rate higher; raw jerk and acceleration have no better direction: nearer the ground
  truth is better, not smaller);
- any other metric, by the words of its name: fgd, hellinger, diversity, distance, mse, loss, error, ratio
  (reconstruction error relative to a trivial predictor) lower; ppl, perplexity, bleu, planted, acc, accuracy
  higher; a digit suffix is ignored (bleu4). Names starting with "mean_" or "majority_" are the trivial
  predictors a stage reports beside its model, and counts, epochs and sizes match no word: neither is marked.
results.md bolds the best value of each marked column (all of them on a tie). With more than one point done, a
metric that is the same for every point (the ground truth's own metrics, a baseline the varied params do not
reach) leaves the table for a list below it, so the table shows what the experiment changed; results.parquet
keeps every column.
"""
from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import pandas as pd

from g2v import pipeline
from g2v.engine.plan import Plan
from g2v.report.style import METRIC_COLUMNS

STD_SUFFIX = " std"
LOWER_WORDS = frozenset({"fgd", "hellinger", "diversity", "distance", "mse", "loss", "error", "ratio"})
HIGHER_WORDS = frozenset({"ppl", "perplexity", "bleu", "planted", "acc", "accuracy"})
REFERENCE_PREFIXES = ("mean_", "majority_")
ARROWS = {"lower": "↓", "higher": "↑"}


def direction(column: str) -> str | None:
    """"lower", "higher" or None (no better direction) for a metric column such as "proposed/fgd"."""
    metric = column.rsplit("/", 1)[-1].lower()
    if metric in METRIC_COLUMNS:
        return METRIC_COLUMNS[metric][2] or None
    if metric.startswith(REFERENCE_PREFIXES):
        return None
    words = {w.rstrip("0123456789") for w in re.split(r"[^a-z0-9]+", metric) if w}
    if words & LOWER_WORDS:
        return "lower"
    if words & HIGHER_WORDS:
        return "higher"
    return None


def _number(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return float(v)


def point_metrics(plan: Plan) -> dict[str, float]:
    """The metrics of one point's finished artifacts ({} while its last stage is missing)."""
    store = plan.store
    if "evaluate" in plan.stages and store.is_complete("evaluate", plan.key("evaluate")):
        table = pipeline.path(store.local_dir("evaluate", plan.key("evaluate")), "evaluate", "metrics")
        if table.is_file():
            out: dict[str, float] = {}
            for r in pd.read_parquet(table).itertuples(index=False):
                out[f"{r.system}/{r.metric}"] = float(r.value)
                if r.std is not None and not math.isnan(float(r.std)):
                    out[f"{r.system}/{r.metric}{STD_SUFFIX}"] = float(r.std)
            return out
    last = plan.order[-1]
    manifest = store.manifest(last, plan.key(last)) if store.is_complete(last, plan.key(last)) else None
    if manifest is None:
        return {}
    return {f"{last}/{k}": n for k, v in manifest.get("metrics", {}).items() if (n := _number(v)) is not None}


def results_frame(rows: list[dict[str, Any]], varied: list[str]) -> pd.DataFrame:
    """rows: {"point", "status", "values": {key: value}, "metrics": {column: value}} in point order."""
    metric_cols: list[str] = []
    for r in rows:
        metric_cols.extend(c for c in r["metrics"] if c not in metric_cols)
    records = []
    for r in rows:
        rec: dict[str, Any] = {"point": r["point"], "status": r["status"]}
        rec.update({k: r["values"].get(k) for k in varied})
        rec.update({c: r["metrics"].get(c, math.nan) for c in metric_cols})
        records.append(rec)
    return pd.DataFrame.from_records(records, columns=["point", "status", *varied, *metric_cols])


def metric_columns(df: pd.DataFrame, varied: list[str]) -> list[str]:
    return [c for c in df.columns if c not in ("point", "status", *varied) and not c.endswith(STD_SUFFIX)]


def best_rows(df: pd.DataFrame, column: str) -> set[int]:
    """Row positions holding the column's best value; empty without a direction or any variation."""
    better = direction(column)
    values = pd.to_numeric(df[column], errors="coerce")
    finite = values.dropna()
    if better is None or finite.nunique() < 2:
        return set()
    best = finite.min() if better == "lower" else finite.max()
    return {i for i, v in enumerate(values) if v == best}


def format_value(v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v).replace("|", "\\|")


def _cell(rec: dict[str, Any], column: str) -> str:
    text = format_value(rec[column])
    std = rec.get(column + STD_SUFFIX)
    if text != "-" and std is not None and not (isinstance(std, float) and math.isnan(std)):
        text += f" ± {format_value(std)}"
    return text


def constant_columns(df: pd.DataFrame, columns: list[str]) -> list[str]:
    """Metric columns equal (value and spread) across the done points; none while fewer than two are done."""
    done = df[df["status"] == "done"]
    if len(done) < 2:
        return []
    records = [dict(zip(done.columns, row)) for row in done.itertuples(index=False)]
    return [c for c in columns if len({_cell(r, c) for r in records}) == 1 and _cell(records[0], c) != "-"]


def results_markdown(df: pd.DataFrame, varied: list[str], title: str, note: str = "") -> str:
    metrics = metric_columns(df, varied)
    constant = constant_columns(df, metrics)
    metrics = [c for c in metrics if c not in constant]
    header = ["point", *varied]
    for c in metrics:
        arrow = ARROWS.get(direction(c) or "", "")
        header.append(f"{c} {arrow}" if arrow else c)
    if (df["status"] != "done").any():
        header.insert(1, "status")
    bold = {c: best_rows(df, c) for c in metrics}
    lines = [f"# {title}", ""]
    if note:
        lines += [note, ""]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for i, row in enumerate(df.itertuples(index=False)):
        rec = dict(zip(df.columns, row))
        cells = [format_value(rec["point"])]
        if "status" in header:
            cells.append(rec["status"])
        cells += [format_value(rec[k]) for k in varied]
        for c in metrics:
            text = _cell(rec, c)
            cells.append(f"**{text}**" if i in bold[c] else text)
        lines.append("| " + " | ".join(cells) + " |")
    if constant:
        first = dict(zip(df.columns, df[df["status"] == "done"].iloc[0]))
        lines += ["", "The same for every point: " + ", ".join(f"{c} {_cell(first, c)}" for c in constant) + "."]
    done = int((df["status"] == "done").sum())
    lines += ["", f"{done} of {len(df)} points done. Bold: the best value of each column marked ↓ (lower is "
              "better) or ↑ (higher is better); unmarked columns have no better direction (see "
              "g2v/experiments/results.py)."]
    return "\n".join(lines) + "\n"


def write_results(df: pd.DataFrame, varied: list[str], parquet: Path, markdown: Path, title: str,
                  note: str = "") -> None:
    df.to_parquet(parquet, index=False)
    markdown.write_text(results_markdown(df, varied, title, note), encoding="utf-8")
